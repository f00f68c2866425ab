"""Components: controllers and fault kinds as modules, found through two registries.

A component is one module. Its parameter dataclass is the single description of what a
user can set: every field is declared with :func:`param` (its TOML key, unit, bounds, and
whether it holds one value per joint), and from those declarations come the TOML schema
and its validation (:func:`read_params`), the written ``scenario.toml``
(:func:`params_toml`), the sweepable parameters (:func:`numeric_fields`) and the docs
(``ftcarm controller list``, ``ftcarm fault list``).

Each component module declares itself once as a frozen ``SPEC`` (:mod:`ftcarm.components.specs`),
which
:func:`controller_spec` and :func:`fault_spec` return, checked when the module loads
(:func:`registry` checks every spec, and what they must agree on together).

A **controller**'s :class:`~ftcarm.components.specs.ControllerSpec` holds its name, summary,
equations, ``params``, ``terms`` (what it needs of the nominal arm each sample: ``"MCG"`` for M(q),
the Christoffel C(q, q̇) and G(q); ``"G"`` for G alone), ``signals`` (the per-joint signals
it logs each sample, with their units and roles), ``default_params(n)``, ``layout`` (the
fields of its parameter, state and scratch vectors,
:class:`~ftcarm.components.specs.ControllerLayout`), ``pack(params, ctx)`` (the parameters' values
by field name; ``SPEC.packed`` gives the flat vector, ``SPEC.initial_state`` the zero state its
layout sizes), and the compiled ``step``::

    step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w)

whose ``p``, ``x``, ``x_next`` and ``w`` are named views (``p.lam``, ``x.W``) of the
parameters, state and scratch that its ``layout`` declares (:mod:`ftcarm.components.layout`).

A **fault**'s :class:`~ftcarm.components.specs.FaultSpec` holds its ``params`` (a
:class:`FaultParams`: every fault has ``onset``, ``end`` and ``joints``), its order of application,
and its ``effect`` and compiled ``law``, per joint, where it acts:

- ``"force"``: a generalized force in the plant, ``law(*levels, q, dq) -> (f, df/dq̇)``;
- ``"actuator"``: what the actuator delivers for the drive's torque, ``law(*levels, tau) ->
  tau`` (plant side);
- ``"command"``: what the drive receives for the controller's command, once per sample,
  ``law(*levels, tau) -> tau``;
- ``"sensor"``: what the controller measures, once per sample, ``law(*levels, q, dq, k) ->
  (q, dq)`` (``k`` the sample index); the plant and the metrics keep the true state.

A ``"plant"`` kind (a payload) has no compiled law: while it acts, the plant integrates
a second arm the simulator builds for it (:func:`ftcarm.sim.run_inputs.plant_arms`).

A kind with memory sets ``state`` (floats per instance and joint); its law then takes
``active`` and ``st`` (its memory) last, and runs at every sample (``actuator``: every
hold segment, so it must give the same within a sample) whether active or not. A kind
that evolves while it acts sets ``timed``: its law then takes the instance's age
``t - onset`` (s) right after its inputs (before ``active`` and ``st``; not for
``"force"``). The spec also holds ``levels`` (the per-joint level fields, which are the
compiled law's first parameters, by name and in order: ``force(viscous, coulomb, psi, q,
dq)``; checked when the spec loads), and ``scaled`` (the fields that
``faults.<kind>.scale`` multiplies in a sweep).

The code generator, the Python plants and the rest of the package read a component through
its ``SPEC`` only. The simulator writes the compiled pieces of the components a run uses
into one generated module (:mod:`ftcarm.codegen`).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ftcarm.components import specs
from ftcarm.components.specs import ControllerSpec, FaultSpec, Signal, SpecError  # noqa: F401 - for

# components
from ftcarm.model.toml import Reader, toml_value

CONTROLLERS: dict[str, str] = {
    "smc": "ftcarm.components.controllers.smc",
    "smc_rbf": "ftcarm.components.controllers.smc_rbf",
    "pd_g": "ftcarm.components.controllers.pd_g",
    "ctc": "ftcarm.components.controllers.ctc",
    "smc_bl": "ftcarm.components.controllers.smc_bl",
    "sta": "ftcarm.components.controllers.sta",
    "eso": "ftcarm.components.controllers.eso",
    "tde": "ftcarm.components.controllers.tde",
    "pid": "ftcarm.components.controllers.pid",
}
"""Controller components by name: the module that defines each."""

FAULTS: dict[str, str] = {
    "friction": "ftcarm.components.faults.friction",
    "efficiency": "ftcarm.components.faults.efficiency",
    "torque_bias": "ftcarm.components.faults.torque_bias",
    "dead_actuator": "ftcarm.components.faults.dead_actuator",
    "torque_limit_drop": "ftcarm.components.faults.torque_limit_drop",
    "stuck_actuator": "ftcarm.components.faults.stuck_actuator",
    "gear_wear": "ftcarm.components.faults.gear_wear",
    "command_delay": "ftcarm.components.faults.command_delay",
    "encoder_offset": "ftcarm.components.faults.encoder_offset",
    "encoder_noise": "ftcarm.components.faults.encoder_noise",
    "sensor_freeze": "ftcarm.components.faults.sensor_freeze",
    "payload": "ftcarm.components.faults.payload",
}
"""Fault components by kind; the generated loop applies them in this order."""


def controller(name: str) -> types.ModuleType:
    """The module of controller ``name``, its spec checked; KeyError naming the known ones."""
    if name not in CONTROLLERS:
        raise KeyError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return _loaded(CONTROLLERS[name], name)


def fault(kind: str) -> types.ModuleType:
    """The module of fault kind ``kind``, its spec checked; KeyError naming the known ones."""
    if kind not in FAULTS:
        raise KeyError(f"unknown fault kind {kind!r}; known: {', '.join(FAULTS)}")
    return _loaded(FAULTS[kind], kind)


def controller_spec(name: str) -> specs.ControllerSpec:
    """Controller ``name``'s spec (:class:`ftcarm.components.specs.ControllerSpec`)."""
    return controller(name).SPEC


def fault_spec(kind: str) -> specs.FaultSpec:
    """Fault kind ``kind``'s spec (:class:`ftcarm.components.specs.FaultSpec`)."""
    return fault(kind).SPEC


@functools.cache
def _loaded(module: str, name: str) -> types.ModuleType:
    """Import ``module`` and check its ``SPEC``: what every engine reads of the component."""
    mod = importlib.import_module(module)
    spec = getattr(mod, "SPEC", None)
    if module in CONTROLLERS.values():
        specs.check_controller(module, name, spec)
    else:
        specs.check_fault(module, name, spec)
    return mod


@functools.cache
def registry() -> tuple[tuple[specs.ControllerSpec, ...], tuple[specs.FaultSpec, ...]]:
    """Every controller's and fault kind's spec, in registry order, each checked and the
    lot checked together (:func:`ftcarm.components.specs.check_registry`)."""
    ctrl = tuple(controller_spec(n) for n in CONTROLLERS)
    flt = tuple(fault_spec(k) for k in FAULTS)
    specs.check_registry(ctrl, flt)
    return ctrl, flt


def role_signal(role: str) -> str:
    """The name every controller logs its signal of ``role`` under (``"estimate"`` ->
    ``"d_hat"``; :data:`ftcarm.components.specs.ROLES`), checked across the registry."""
    for c in registry()[0]:
        name = c.role(role)
        if name is not None:
            return name
    raise KeyError(f"no controller logs a signal with role {role!r}")


def signal_units() -> dict[str, str]:
    """The unit (as column names write it) of every signal a registered controller logs."""
    return {s.name: s.unit for c in registry()[0] for s in c.signals}


def controller_of(params: Any) -> types.ModuleType:
    """The controller module whose ``Params`` ``params`` is (its ``kind``)."""
    return controller(params.kind)


@dataclass(frozen=True)
class Context:
    """What a controller's ``pack`` and ``initial_state`` may depend on besides its
    parameters: the joints, the reference's joint range (for spread RBF centres), the
    scenario's seed and the sample time."""

    n: int
    q_range: tuple[np.ndarray, np.ndarray] | None = None
    seed: int = 0
    sample_time: float = 0.01


# --------------------------------------------------------------------------- parameters


def param(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    *,
    unit: str = "",
    key: str | None = None,
    per_joint: bool = False,
    min: float | None = None,
    max: float | None = None,
    positive: bool = False,
    integer: bool = False,
    choices: tuple[str, ...] | None = None,
    sweep: bool = True,
    joint_list: bool = False,
    tune: bool = True,
) -> Any:
    """A parameter field: ``default``, a one-line ``doc``, and what the TOML reader checks.

    ``key``: its TOML name when the field name cannot be (``lambda``). ``per_joint``:
    a tuple with one value per joint (a scalar in TOML is broadcast). A field whose
    default is a dataclass instance is a sub-table; ``None`` there means "absent".
    ``sweep=False``: not a sweep parameter (e.g. a count that changes array sizes).
    ``joint_list``: a list of joint numbers from 1 (``None``: every joint). ``tune=False``:
    not a gain ``ftcarm tune`` scales (:func:`ftcarm.analysis.tune.tunable`).
    """
    meta = dict(doc=doc, unit=unit, key=key, per_joint=per_joint, min=min, max=max,
                positive=positive, integer=integer, choices=choices, sweep=sweep,
                joint_list=joint_list, tune=tune)  # fmt: skip
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def toml_key(f: dataclasses.Field) -> str:
    return f.metadata.get("key") or f.name


def _sub_type(cls: type, f: dataclasses.Field) -> type | None:
    """The dataclass type of a sub-table field (``RBFParams | None`` -> RBFParams)."""
    return _sub_types(cls)[f.name]


@functools.cache
def _sub_types(cls: type) -> dict[str, type | None]:
    """Per field of ``cls``, its sub-table's dataclass type or None. Cached: evaluating
    the type hints took ~4 ms per table read, a third of reading a scenario."""
    out: dict[str, type | None] = {}
    for name, hint in typing.get_type_hints(cls).items():
        out[name] = next(
            (t for t in (hint, *typing.get_args(hint)) if dataclasses.is_dataclass(t)), None
        )  # type: ignore[misc]
    return out


def read_params(cls: type, r: Reader, n: int, default: Any) -> Any:
    """Read ``cls`` (a component's parameter dataclass) from table ``r``: every key is
    checked against the field declarations, unset keys keep ``default``'s values, and an
    unknown key is an error naming the file and the key."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init or "doc" not in f.metadata:
            continue
        m, key, cur = f.metadata, toml_key(f), getattr(default, f.name)
        sub = _sub_type(cls, f)
        if sub is not None:
            if r.has(key):
                if cur is None:
                    raise r.error(key, f"{default.kind!r} has no {key!r} table")
                values[f.name] = read_params(sub, r.sub(key), n, cur)
            else:
                values[f.name] = cur
            continue
        if not r.has(key) and (cur is not None or f.default is None):
            values[f.name] = cur  # unset: the default (None for an optional one, e.g. joints)
            continue
        bounds = dict(min=m["min"], max=m["max"], positive=m["positive"])
        if m["choices"] is not None:
            values[f.name] = r.string(key, cur, choices=m["choices"])
        elif m["per_joint"]:
            if cur is not None:  # a tuple, or one number for every joint (a scalar default)
                cur = list(cur) if isinstance(cur, (tuple, list)) else [cur] * n
            vec = r.vector(key, n, cur, **bounds)
            values[f.name] = tuple(vec)
        elif m["joint_list"]:
            values[f.name] = _joint_list(r, key, n, cur)
        else:
            values[f.name] = r.number(key, cur, integer=m["integer"], **bounds)
    r.done()
    out = cls(**values)
    check = getattr(out, "check", None)
    if check is not None:
        check(r)
    return out


def _joint_list(r: Reader, key: str, n: int, default: Any) -> tuple[int, ...]:
    raw = r.raw(key, default)
    if not isinstance(raw, (list, tuple)) or not raw:
        raise r.error(key, f"expected a non-empty list of joint numbers 1..{n}")
    out = []
    for i, v in enumerate(raw):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n:
            raise r.error(f"{key}[{i + 1}]", f"expected a joint number 1..{n}, got {v!r}")
        out.append(int(v))
    if len(set(out)) != len(out):
        raise r.error(key, "a joint is listed twice")
    return tuple(sorted(out))


def params_toml(params: Any, table: str) -> list[str]:
    """TOML lines of ``params`` under ``[table]`` (sub-tables after it), every field
    written, defaults included; reads back with :func:`read_params` to the same value."""
    lines: list[str] = []
    subs: list[str] = []
    for f in dataclasses.fields(params):
        if "doc" not in f.metadata or not f.init:
            continue
        v = getattr(params, f.name)
        if v is None:
            continue
        if dataclasses.is_dataclass(v):
            subs += ["", f"[{table}.{toml_key(f)}]", *params_toml(v, f"{table}.{toml_key(f)}")]
            continue
        if isinstance(v, float) and math.isinf(v):
            continue  # the default "never" of an end time; TOML has inf but users rarely read it
        lines.append(f"{toml_key(f)} = {toml_value(v)}")
    return lines + subs


def params_dict(params: Any) -> dict[str, Any]:
    """``params`` as plain data by TOML key (sub-tables as dicts), as :func:`params_toml`
    writes them: for JSON reports."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        if "doc" not in f.metadata or not f.init:
            continue
        v = getattr(params, f.name)
        if dataclasses.is_dataclass(v):
            out[toml_key(f)] = params_dict(v)
        elif isinstance(v, tuple):
            out[toml_key(f)] = list(v)
        elif not (v is None or (isinstance(v, float) and math.isinf(v))):
            out[toml_key(f)] = v
    return out


def numeric_fields(obj: Any, prefix: str = "") -> dict[str, dataclasses.Field]:
    """The sweepable numeric fields of a parameter dataclass (a class, or an instance:
    then its absent sub-tables, e.g. plain SMC's ``rbf``, are left out) by dotted TOML
    path (``rbf.gain``)."""
    cls = obj if isinstance(obj, type) else type(obj)
    out: dict[str, dataclasses.Field] = {}
    for f in dataclasses.fields(cls):
        if "doc" not in f.metadata or not f.metadata["sweep"]:
            continue
        sub = _sub_type(cls, f)
        if sub is not None:
            value = sub if isinstance(obj, type) else getattr(obj, f.name)
            if value is not None:
                out.update(numeric_fields(value, f"{prefix}{toml_key(f)}."))
        elif f.metadata["choices"] is None:
            out[prefix + toml_key(f)] = f
    return out


def field_doc(f: dataclasses.Field) -> str:
    m = f.metadata
    unit = f" [{m['unit']}]" if m["unit"] else ""
    joint = ", per joint" if m["per_joint"] else ""
    return f"{m['doc']}{unit}{joint}"


# --------------------------------------------------------------------------- faults


NEVER = float("inf")


@dataclass(frozen=True, kw_only=True)
class FaultParams:
    """What every fault has: when it acts (``onset <= t < end``) and on which joints."""

    onset: float = param(0.0, "time the fault starts acting", unit="s", min=0.0)
    end: float = param(NEVER, "time it stops acting (default: never)", unit="s", min=0.0)
    joints: tuple[int, ...] | None = param(
        None, "joints it acts on, numbered from 1 (default: all)", sweep=False, joint_list=True
    )

    def mask(self, n: int) -> np.ndarray:
        if self.joints is None:
            return np.ones(n, dtype=bool)
        m = np.zeros(n, dtype=bool)
        m[[j - 1 for j in self.joints]] = True
        return m

    def check(self, r: Reader) -> None:
        if not self.end > self.onset:
            raise r.error("end", f"must be after the onset ({self.onset:g} s), got {self.end:g}")


# --------------------------------------------------------------------------- docs


def listing(kind: str) -> list[str]:
    """One line per registered controller (``kind = "controller"``) or fault kind:
    name, one-line summary, where its equations are."""
    names, get = (CONTROLLERS, controller_spec) if kind == "controller" else (FAULTS, fault_spec)
    width = max(len(n) for n in names)
    return [f"{n:<{width}}  {get(n).summary}  [{get(n).equations}]" for n in names]


def describe(kind: str, name: str) -> list[str]:
    """The parameters of controller or fault ``name`` as TOML to paste into a scenario: a
    ``[controllers.NAME]`` table or a ``[[faults]]`` entry, every key with its default (the
    paper arm's, for a controller), unit and meaning in a comment; a key with no default
    (required, or optional: ``end``, ``joints``) is a comment line saying so."""
    spec: Any = controller_spec(name) if kind == "controller" else fault_spec(name)
    lines = [f"# {name}: {spec.summary}", f"# equations: {spec.equations}"]
    if kind == "controller":
        try:
            default: Any = spec.default_params(4)
        except ValueError:
            default = None
        lines.append(f"# needs of the nominal arm: {spec.terms}; logs: "
                     f"{', '.join(spec.signal_names) or 'nothing of its own'}")  # fmt: skip
        lines.append("# defaults of the paper arm; on other arms the default-gain rule derives "
                     "the gains (docs/controllers.md)")  # fmt: skip
        lines += ["", f"[controllers.{name}]"]
        table = f"controllers.{name}"
    else:
        default = None
        lines.append(f"# effect: {spec.effect}; faults.{name}.scale multiplies "
                     f"{', '.join(spec.scaled)}")  # fmt: skip
        lines += ["", "[[faults]]", f"kind = {toml_value(name)}"]
        table = "faults"
    lines += _field_lines(spec.params, default, table)
    return lines


def _field_lines(cls: type, default: Any, table: str) -> list[str]:
    out, subs = [], []
    for f in dataclasses.fields(cls):
        if "doc" not in f.metadata or not f.init:
            continue
        sub = _sub_type(cls, f)
        value = getattr(default, f.name) if default is not None else f.default
        key = toml_key(f)
        if sub is not None:
            if value is None:  # absent by default (plain SMC's rbf): nothing to paste
                continue
            subs += ["", f"[{table}.{key}]  # {f.metadata['doc']}"]
            subs += _field_lines(sub, value if dataclasses.is_dataclass(value) else None,
                                 f"{table}.{key}")  # fmt: skip
            continue
        if value is dataclasses.MISSING:
            out.append(f"# {key} (required): {field_doc(f)}")
        elif value is None:
            out.append(f"# {key}: {field_doc(f)}"
                       + ("" if f.metadata["joint_list"] else " (default: none)"))  # fmt: skip
        elif isinstance(value, float) and math.isinf(value):
            out.append(f"# {key}: {field_doc(f)}")  # "never", said by its doc
        else:
            out.append(f"{key} = {toml_value(value)}  # {field_doc(f)}")
    return out + subs
