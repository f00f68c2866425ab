"""Scenario parameters by path: what a sweep may vary, found from the components.

A path names one number of a scenario, or a family of them::

    controllers.smc_rbf.rbf.gain     a field of one controller (sub-tables dotted)
    controllers.*.lambda             ... of every controller the sweep runs
    controllers.smc.eta.scale        multiplies the field instead of setting it
    faults.friction.onset            a field of every fault of that kind
    faults.2.onset                   ... of the scenario's second [[faults]] entry (from 1)
    faults.friction.scale            multiplies the kind's level fields (friction: b and c)
    plant.mass_scale                 the plant's masses and inertias relative to the arm
    simulation.sample_time           the controller period (grids and fixed values only)

A per-joint field is set to the same value on every joint. Which fields exist, their
units and bounds come from the components' parameter dataclasses
(:func:`ftcarm.components.numeric_fields`), never from a list kept here; the few short
names of earlier sweep files (``alpha``, ``friction_scale``, ...) are aliases of paths
(:data:`ALIASES`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ftcarm import components
from ftcarm.errors import ConfigError

ALIASES: dict[str, str] = {
    "alpha": "faults.efficiency.alpha",
    "friction_scale": "faults.friction.scale",
    "friction_onset": "faults.friction.onset",
    "efficiency_onset": "faults.efficiency.onset",
    "mass_scale": "plant.mass_scale.scale",
    "lambda_scale": "controllers.*.lambda.scale",
    "eta_scale": "controllers.*.eta.scale",
    "k_scale": "controllers.*.k.scale",
    "sample_time": "simulation.sample_time",
}
"""Short names kept from the first sweep files, each the path it stands for."""


@dataclass(frozen=True)
class Target:
    """A resolved path: where it acts, how (``set`` or ``scale``), and its bounds."""

    path: str
    section: str  # "controllers", "faults", "plant", "simulation"
    selector: str  # a controller name or "*"; a fault kind, "*", or a 1-based index
    field: str  # dotted field path inside the component's parameters ("" for faults.X.scale)
    mode: str  # "set" or "scale"
    doc: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    positive: bool = False
    random: bool = True  # False: fixed values or grids only


def describe_all(base: Any, controllers: tuple[str, ...]) -> list[tuple[str, str]]:
    """Every path a sweep on ``base`` could vary, with its doc (``ftcarm sweep --params``)."""
    out = [(a, f"alias of {p}") for a, p in ALIASES.items()]
    for name in controllers:
        for path, f in components.numeric_fields(base.controllers[name]).items():
            out.append((f"controllers.{name}.{path}", components.field_doc(f)))
    for i, f in enumerate(base.faults):
        for path, fl in components.numeric_fields(f).items():
            out.append((f"faults.{i + 1}.{path}", f"{f.kind}: {components.field_doc(fl)}"))
    out.append(("plant.mass_scale", "plant masses and inertias relative to the nominal arm"))
    out.append(("simulation.sample_time", "controller period Ts (must divide the duration)"))
    return out


def resolve(
    source: str, key: str, base: Any, controllers: tuple[str, ...], where: str | None = None
) -> Target:
    """The :class:`Target` of sweep parameter ``key`` (a path or an alias) on scenario
    ``base``; a ConfigError naming ``where`` (default ``parameters.<key>``) if it names
    nothing there."""
    where = where or f"parameters.{key}"

    def fail(msg: str) -> ConfigError:
        return ConfigError(source, where, msg)

    path = ALIASES.get(key, key)
    parts = path.split(".")
    mode = "set"
    if len(parts) > 2 and parts[-1] == "scale":
        mode, parts = "scale", parts[:-1]
    section = parts[0]
    T = base.simulation.duration
    if section == "simulation" and parts[1:] == ["sample_time"] and mode == "set":
        return Target(path, section, "", "sample_time", mode,
                      "controller period Ts (must divide the duration)", "s", positive=True,
                      random=False)  # fmt: skip
    if section == "plant" and parts[1:] == ["mass_scale"]:
        doc = "plant masses and inertias relative to the nominal arm"
        return Target(path, section, "", "mass_scale", mode, doc, positive=True)
    if section == "controllers" and len(parts) >= 3:
        sel, fpath = parts[1], ".".join(parts[2:])
        names = list(controllers) if sel == "*" else [sel]
        if sel != "*" and sel not in controllers:
            raise fail(f"the sweep runs no controller {sel!r} (it runs {', '.join(controllers)})")
        fields = [components.numeric_fields(base.controllers[c]) for c in names]
        if not all(fpath in f for f in fields):
            known = ", ".join(sorted(set().union(*fields)))
            raise fail(f"no numeric parameter {fpath!r} in controller(s) {', '.join(names)} "
                       f"(known: {known})")  # fmt: skip
        return _target(path, section, sel, fpath, mode, fields[0][fpath], T)
    if section == "faults" and len(parts) >= 2:
        sel = parts[1]
        chosen = _faults_of(base, sel, fail)
        if mode == "scale" and len(parts) == 2:
            return Target(path, section, sel, "", mode, "multiplies the level fields "
                          + ", ".join(_scaled(chosen[0])), positive=True)  # fmt: skip
        if len(parts) == 2:
            raise fail("a fault path needs a field (e.g. faults.friction.onset) or .scale")
        fpath = ".".join(parts[2:])
        fields = [components.numeric_fields(f) for f in chosen]
        if not all(fpath in f for f in fields):
            known = ", ".join(sorted(set().union(*fields)))
            raise fail(f"no numeric parameter {fpath!r} in fault {sel!r} (known: {known})")
        return _target(path, section, sel, fpath, mode, fields[0][fpath], T)
    raise fail(
        "unknown sweep parameter: expected a path such as controllers.smc.lambda, "
        "faults.friction.onset, faults.2.scale, plant.mass_scale or simulation.sample_time, "
        f"or one of {', '.join(ALIASES)}"
    )


def _faults_of(base: Any, sel: str, fail: Any) -> list[Any]:
    if sel.isdigit():
        i = int(sel)
        if not 1 <= i <= len(base.faults):
            n = len(base.faults)
            raise fail(f"scenario {base.name!r} has {n} fault(s), faults.1 .. faults.{n} "
                       f"(counted from 1, in file order); got {sel}")  # fmt: skip
        return [base.faults[i - 1]]
    if sel == "*":
        chosen = list(base.faults)
    else:
        if sel not in components.FAULTS:
            raise fail(f"unknown fault kind {sel!r} (known: {', '.join(components.FAULTS)})")
        chosen = [f for f in base.faults if f.kind == sel]
    if not chosen:
        raise fail(f"scenario {base.name!r} has no {sel} fault to vary")
    return chosen


def _scaled(f: Any) -> tuple[str, ...]:
    return components.fault_spec(f.kind).scaled


def _target(path: str, section: str, sel: str, fpath: str, mode: str,
            f: dataclasses.Field, duration: float) -> Target:  # fmt: skip
    m = f.metadata
    doc = ("multiplies " if mode == "scale" else "") + components.field_doc(f)
    if mode == "scale":
        return Target(path, section, sel, fpath, mode, doc, positive=True)
    high = m["max"]
    if m["unit"] == "s":  # a time: inside the run
        high = duration if high is None else min(high, duration)
    return Target(path, section, sel, fpath, mode, doc, m["unit"], m["min"], high, m["positive"])


# --------------------------------------------------------------------------- applying


def _get(obj: Any, fpath: str) -> Any:
    for name in fpath.split("."):
        obj = getattr(obj, _attr(obj, name))
    return obj


def _attr(obj: Any, key: str) -> str:
    """The field name of TOML key ``key`` in dataclass ``obj`` (``lambda`` -> ``lam``)."""
    for f in dataclasses.fields(obj):
        if components.toml_key(f) == key:
            return f.name
    raise KeyError(key)


def _with(obj: Any, fpath: str, fn: Any) -> Any:
    """``obj`` with the field at ``fpath`` replaced by ``fn(old value)``."""
    head, _, rest = fpath.partition(".")
    name = _attr(obj, head)
    old = getattr(obj, name)
    new = _with(old, rest, fn) if rest else fn(old)
    return dataclasses.replace(obj, **{name: new})


def _value_fn(mode: str, v: float) -> Any:
    def fn(old: Any) -> Any:
        if isinstance(old, tuple):
            return tuple(x * v for x in old) if mode == "scale" else (v,) * len(old)
        return old * v if mode == "scale" else v

    return fn


def apply(sc: Any, t: Target, v: float, controllers: tuple[str, ...]) -> Any:
    """Scenario ``sc`` with target ``t`` at value ``v``."""
    if t.section == "simulation":
        return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, sample_time=v))
    if t.section == "plant":
        return dataclasses.replace(sc, mass_scale=sc.mass_scale * v if t.mode == "scale" else v)
    if t.section == "controllers":
        names = controllers if t.selector == "*" else (t.selector,)
        ctrl = dict(sc.controllers)
        for c in names:
            ctrl[c] = _with(ctrl[c], t.field, _value_fn(t.mode, v))
        return dataclasses.replace(sc, controllers=ctrl)
    out = []
    for i, f in enumerate(sc.faults):
        sel = t.selector
        if sel == "*" or sel == f.kind or (sel.isdigit() and int(sel) == i + 1):
            if t.field:
                f = _with(f, t.field, _value_fn(t.mode, v))
            else:  # faults.X.scale: every level field the kind scales
                for name in _scaled(f):
                    f = _with(f, name, _value_fn("scale", v))
        out.append(f)
    return dataclasses.replace(sc, faults=tuple(out))


def bounds_text(t: Target) -> str:
    lo = "" if t.low is None else f">= {t.low:g}"
    hi = "" if t.high is None or math.isinf(t.high) else f"<= {t.high:g}"
    return " and ".join(x for x in (lo, hi, "> 0" if t.positive else "") if x)
