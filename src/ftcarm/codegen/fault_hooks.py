"""The fault hooks of a kernel module: the fault components present, unrolled over their
kinds at generation (docs/components.md), so that the loop dispatches on nothing per step.

- ``fault_instances(faults)``, ``fault_activity(plant, b, t, act, ln)``;
- ``fault_force(faults, b, act, ln, r, q, dq) -> (f, slope)``: the sum of the force kinds;
- ``fault_actuator(faults, b, act, ln, r, t, tau, fst)``: the actuator kinds in order, on
  what the drive delivers (called at every hold segment: a stateful one must be
  idempotent within a sample);
- ``fault_command(faults, b, act, ln, r, t, tau, fst)``: the command kinds, once per
  sample, on the controller's output before the drive;
- ``fault_sensor(faults, b, act, ln, r, t, q, dq, k, fst) -> (q, dq)``: the sensor kinds,
  once per sample, on what the controller measures;
- ``fault_loaded(faults, act, ln)``: whether a plant kind (a payload) acts, so that
  the plant integrates its loaded arm (``PlantModel.arm`` rows ``B ..``).

A stateless kind's law runs only while an instance is active; a stateful one
(``STATE > 0`` floats per joint in ``fst[ln, g, r]``) runs at every sample on its
joints, with ``active`` as an argument, so that it can keep its memory. A timed kind
(``FaultSpec.timed``) also gets the instance's age ``t - onset`` after its inputs (``t``:
the sample's time, or the start of the piece of the hold interval the actuator holds).
"""

from __future__ import annotations

import dataclasses
import types
from typing import Any

from ftcarm import components


def fault_law(comp: types.ModuleType) -> Any:
    """A fault component's compiled law (its spec's ``law``); None for a ``"plant"`` fault,
    which switches the plant's arm instead."""
    return comp.SPEC.law


def fault_state_size(kinds: tuple[str, ...]) -> int:
    """Floats of state per fault instance and joint: the largest ``state`` of the kinds'
    specs (at least 1, so that the state array is never empty)."""
    return max([1, *(components.fault_spec(k).state for k in kinds)])


def law_name(kind: str) -> str:
    """The name a kernel module gives fault ``kind``'s compiled law (:func:`law_imports`)."""
    return f"{kind}_{components.fault_spec(kind).effect}"


def law_imports(kinds: tuple[str, ...]) -> list[str]:
    """The import lines of the compiled laws of ``kinds``, each as :func:`law_name`."""
    out = []
    for k in kinds:
        fn = fault_law(components.fault(k))
        if fn is not None:
            out.append(f"from {fn.__module__} import {fn.__name__} as {law_name(k)}")
    return out


@dataclasses.dataclass(frozen=True)
class _Hook:
    """One hook over the kinds of one effect: ``result = LAW(levels, inputs)`` per joint."""

    effect: str
    signature: str
    doc: str
    init: tuple[str, ...]
    result: str  # what the law's call assigns
    inputs: str  # the law's arguments after the levels
    ret: str
    then: tuple[str, ...] = ()  # after each call

    def call(self, law: str, levels: int, stateful: bool, timed: bool) -> list[str]:
        """One instance's lines: a stateless law while the instance acts, a stateful one
        at every sample with ``active`` and its memory; a timed one gets its age. The law's
        first ``levels`` arguments are the instance's levels on the joint, in its spec's
        order (the names of the law's parameters, :func:`ftcarm.components.specs.check_fault`)."""
        if stateful:
            guard = "if fs.mask[b, j, r]:"
            memory = ", act[ln, g + j], fst[ln, g + j, r]"
        else:
            guard = "if act[ln, g + j] and fs.mask[b, j, r]:"
            memory = ""
        args = "".join(f"fs.levels[b, j, r, {i}], " for i in range(levels))
        age = ", t - fs.onset[b, j]" if timed else ""
        body = [f"{self.result} = {law}({args}{self.inputs}{age}{memory})", *self.then]
        return [guard, *("    " + line for line in body)]


_HOOKS = (
    _Hook("force", "fault_force(faults, b, act, ln, r, q, dq)",
          "The active fault forces on joint r and their slope in dq.",
          ("f = 0.0", "s = 0.0"), "fj, sj", "q, dq", "f, s", ("f += fj", "s += sj")),
    _Hook("actuator", "fault_actuator(faults, b, act, ln, r, t, tau, fst)",
          "The torque joint r's actuator applies for the tau its drive delivers.",
          ("u = tau",), "u", "u", "u"),
    _Hook("command", "fault_command(faults, b, act, ln, r, t, tau, fst)",
          "The command joint r's drive receives for the controller's tau.",
          ("u = tau",), "u", "u", "u"),
    _Hook("sensor", "fault_sensor(faults, b, act, ln, r, t, q, dq, k, fst)",
          "What the controller measures of joint r at sample k for its true q, dq.",
          ("qm = q", "dqm = dq"), "qm, dqm", "qm, dqm, k", "qm, dqm"),
)  # fmt: skip

_IND = "\n    "


def _function(signature: str, doc: str, init: tuple[str, ...], body: list[str], ret: str) -> str:
    return ("\n\n@njit(cache=True, inline='always')\n"
            f"def {signature}:\n    \"\"\"{doc}\"\"\"\n    " + _IND.join(init) + _IND
            + _IND.join(body) + f"\n    return {ret}\n")  # fmt: skip


def faults_source(kinds: tuple[str, ...]) -> str:
    """The fault hooks for the kinds present (this module's docstring)."""
    spec = {k: components.fault_spec(k) for k in kinds}
    effect = {k: spec[k].effect for k in kinds}
    state = {k: spec[k].state for k in kinds}
    timed = {k: spec[k].timed for k in kinds}
    for k in kinds:
        if effect[k] == "force" and state[k]:
            raise ValueError(f"fault kind {k!r}: a force law has no state (STATE = 0)")

    def over(hook: _Hook) -> list[str]:
        out = ["g = 0"]
        for c, k in enumerate(kinds):
            out.append(f"fs = faults[{c}]")
            if effect[k] == hook.effect:
                out.append("for j in range(fs.onset.shape[1]):")
                lines = hook.call(law_name(k), len(spec[k].levels), bool(state[k]), timed[k])
                out += ["    " + line for line in lines]
            out.append("g += fs.onset.shape[1]")
        return out

    count = " + ".join(f"faults[{c}].onset.shape[1]" for c in range(len(kinds))) or "0"
    act = ["g = 0"]
    for c in range(len(kinds)):
        act += [f"fs = plant.faults[{c}]", "for j in range(fs.onset.shape[1]):",
                "    act[ln, g] = fs.onset[b, j] <= t < fs.end[b, j]", "    g += 1"]  # fmt: skip
    loaded = ["g = 0"]
    for c, k in enumerate(kinds):
        loaded.append(f"fs = faults[{c}]")
        if effect[k] == "plant":
            loaded += ["for j in range(fs.onset.shape[1]):", "    if act[ln, g + j]:",
                       "        return True"]  # fmt: skip
        loaded.append("g += fs.onset.shape[1]")
    return (
        _function("fault_loaded(faults, act, ln)",
                  "Whether a plant fault (a payload) acts: the plant runs its loaded arm.",
                  (), loaded, "False")
        + "\n\n@njit(cache=True, inline='always')\n"
        "def fault_instances(faults):\n"
        f"    return {count}\n"
        f"\n\nFAULT_STATE = {fault_state_size(kinds)}\n"
        "\n\n@njit(cache=True, inline='always')\n"
        "def fault_activity(plant, b, t, act, ln):\n"
        '    """act[ln, g] = onset_g <= t < end_g for every fault instance g of run b."""'
        + _IND + _IND.join(act) + "\n"
        + "".join(_function(h.signature, h.doc, h.init, over(h), h.ret) for h in _HOOKS)
    )  # fmt: skip
