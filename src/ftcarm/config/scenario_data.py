"""A scenario as the data of its file: what :func:`ftcarm.config.scenario.scenario_from_dict` reads
back to an equal scenario. :meth:`ftcarm.config.scenario.Scenario.replace` checks a changed
scenario by reading this data back; :mod:`ftcarm.analysis.resolved` writes it as ``scenario.toml``.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from ftcarm import components
from ftcarm.components.reference import CosineLine, JointSine, Waypoints

if TYPE_CHECKING:
    from ftcarm.config.scenario import Scenario


def scenario_table(sc: Scenario, arm: str) -> dict[str, Any]:
    """``sc`` as the data of a scenario file (what :func:`scenario_from_dict` reads back
    to an equal scenario), every setting spelled out, with ``arm`` as its ``arm`` key (a
    built-in name or a file name; :mod:`ftcarm.analysis.resolved` writes it as TOML)."""
    sim = sc.simulation
    plant: dict[str, Any] = {"mass_scale": float(sc.mass_scale)}
    if sc.engine != "builtin":
        plant["engine"] = sc.engine
    if sc.torque_limit is not None:
        plant["torque_limit"] = [float(x) for x in sc.torque_limit]
    table: dict[str, Any] = {
        "name": sc.name,
        "description": sc.description,
        "seed": sc.seed,
        "arm": arm,
        "simulation": {f.name: getattr(sim, f.name) for f in dataclasses.fields(sim)},
        "plant": plant,
        "reference": reference_table(sc.reference),
    }
    initial = {k: [float(x) for x in v] for k, v in dataclasses.asdict(sc.initial).items() if v}
    if initial:
        table["initial"] = initial
    if sc.faults:
        table["faults"] = [{"kind": f.kind, **components.params_dict(f)} for f in sc.faults]
    if sc.phase_bounds is not None:
        table["metrics"] = {"phases": [float(b) for b in sc.phase_bounds]}
    table["controllers"] = {
        name: {"type": p.kind, **components.params_dict(p)} for name, p in sc.controllers.items()
    }
    for name, path in sc.own_controllers.items():
        table["controllers"][name] = {"object": path}
    return table


def reference_table(ref: Any) -> dict[str, Any]:
    """The ``[reference]`` table of any reference kind (the keys its reader takes)."""
    if isinstance(ref, CosineLine):
        out: dict[str, Any] = {"kind": "cosine_line", "center": list(ref.center),
                               "amplitude": list(ref.amplitude), "frequency": ref.frequency,
                               "phase": ref.phase, "pitch": ref.pitch}  # fmt: skip
        # the resolved-rate keys (any arm but the paper's closed form), where set: the
        # paper arm's reader refuses them
        out.update({k: list(getattr(ref, k)) for k in ("posture", "q0") if getattr(ref, k)})
        if ref.posture_gain != CosineLine.posture_gain:
            out["posture_gain"] = ref.posture_gain
        return out
    if isinstance(ref, JointSine):
        return {"kind": "joint_sine", "center": list(ref.center),
                "amplitude": list(ref.amplitude), "frequency": list(ref.frequency),
                "phase": list(ref.phase)}  # fmt: skip
    if isinstance(ref, Waypoints):
        return {"kind": "waypoints", "times": list(ref.times), "q": [list(r) for r in ref.q]}
    raise TypeError(f"cannot write a {type(ref).__name__} reference")
