"""Reading a sweep spec: ``load_sweep("paper-robustness" | path) -> SweepSpec``, from TOML
(docs/sweeps.md), validated at load time: every error names the file and the key, and
whatever would fail in every run (run 0's scenario) fails here."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components, limits
from ftcarm.analysis.sweep_spec import (
    DISTRIBUTIONS,
    Distribution,
    Fixed,
    Grid,
    LogUniform,
    SweepSpec,
    Uniform,
    named_controllers,
    run_scenario,
    target,
)
from ftcarm.components.reference import joint_reference
from ftcarm.config import paths
from ftcarm.config.scenario import Scenario, check_name, load_scenario
from ftcarm.errors import ConfigError
from ftcarm.model.toml import Reader, builtin_names, expect_kind, is_file, parse, resolve
from ftcarm.sim.controller import is_own, load_own
from ftcarm.sim.result import sample_count


def list_sweeps() -> list[str]:
    return builtin_names("sweeps")


def load_sweep(name_or_path: str | Path, controllers: Sequence[str] | None = None) -> SweepSpec:
    """Load a sweep spec by built-in name or from a TOML path; validated. ``controllers``
    replaces the spec's list (``ftcarm sweep --controllers``; errors name that option)."""
    source, text = resolve(name_or_path, "sweeps")
    builtin = source.endswith("(built-in)")
    base_dir = None if builtin else Path(name_or_path).parent
    stem = str(name_or_path) if builtin else Path(name_or_path).stem
    data = parse(source, text)
    if controllers is not None:
        if not controllers:
            raise ConfigError("--controllers", "", "names no controller")
        data = {**data, "controllers": list(controllers)}
        try:
            return sweep_from_dict(data, source, base_dir, default_name=stem)
        except ConfigError as exc:
            if exc.key.startswith("controllers"):
                raise ConfigError("--controllers", "", exc.message) from None
            raise
    return sweep_from_dict(data, source, base_dir, default_name=stem)


def sweep_from_dict(
    data: dict[str, Any], source: str, base_dir: Path | None = None, default_name: str = "sweep"
) -> SweepSpec:
    expect_kind(source, data, "sweep")
    top = Reader(source, data)
    name = top.string("name", default_name)
    check_name(top, "name", name)
    description = top.string("description", "")
    scenario = top.string("scenario")
    base = _load_base(scenario, base_dir, top)
    extra = _registered_extras(top, base)
    if extra:  # registered controllers the scenario lacks: their defaults or rule's gains
        base = _load_base(scenario, base_dir, top, [*base.controllers, *extra])
    controllers = _controllers(top, base)
    runs = top.number("runs", integer=True, min=1)
    seed = top.number("seed", 0, integer=True, min=0)
    chunk = top.number("chunk", integer=True, min=1) if top.has("chunk") else None  # None: auto
    params = top.sub("parameters")
    parameters = tuple((key, _parameter(params, key, base, controllers)) for key in params.table)
    params.done()
    fault_draw = None
    if top.has("draw"):
        from ftcarm.analysis.fault_draw import read_draw

        size = _run_size(base, base.simulation.sample_time)
        fault_draw = read_draw(top.sub("draw"), base.arm.n, base.simulation.duration, size)
        for key, _ in parameters:
            if paths.resolve(source, key, base, controllers).section == "faults":
                msg = (
                    "a sweep with [draw] draws its faults: the base scenario's are replaced, "
                    "so their parameters cannot vary"
                )
                raise params.error(key, msg)
    top.done()
    spec = SweepSpec(
        name=name, base=base, controllers=controllers, parameters=parameters, runs=runs,
        seed=seed, chunk=chunk, description=description, source=source, draw=fault_draw,
    )  # fmt: skip
    limits.check_rows(source, "runs", runs, len(controllers))
    if chunk is not None:
        check_chunk(spec, source, "chunk", chunk)
    _check_runs_buildable(spec)
    return spec


def check_chunk(spec: SweepSpec, source: str, key: str, chunk: int) -> None:
    """A chunk of runs is simulated at once: its logs must fit the memory budget."""
    ts = min([spec.base.simulation.sample_time, *_sample_times(spec)])
    limits.check_run(source, key, chunk, _run_size(spec.base, ts), runs_held=chunk)


def _run_size(base: Scenario, ts: float) -> limits.RunSize:
    """The largest run of ``base`` at sample time ``ts``: its controller with most neurons."""
    sim = base.simulation
    neurons = max((components.controller_spec(p.kind).neurons(p)
                   for p in base.controllers.values()), default=0)  # fmt: skip
    return limits.RunSize(sample_count(sim.duration, ts), base.arm.n, sim.substeps, neurons)


def _sample_times(spec: SweepSpec) -> list[float]:
    for name, d in spec.parameters:
        if target(spec, name).section == "simulation":
            return list(d.values) if isinstance(d, Grid) else [d.value]  # type: ignore[union-attr]
    return []


def _load_base(
    name: str, base_dir: Path | None, top: Reader, controllers: list[str] | None = None
) -> Scenario:
    """The base scenario; with ``controllers``, with exactly those (the scenario's own
    tables, or registered controllers at their defaults: :func:`comparison_scenario`)."""
    from ftcarm.analysis.compare import comparison_scenario

    def load(target: str | Path) -> Scenario:
        return load_scenario(target) if controllers is None else comparison_scenario(
            target, controllers)  # fmt: skip

    try:
        if base_dir is not None and not Path(name).is_absolute() and is_file(base_dir / name):
            return load(base_dir / name)
        return load(name)
    except ConfigError as exc:
        if exc.key:  # an error inside the scenario file names that file and its key
            raise
        raise top.error("scenario", f"{name!r}: {exc.message}") from None


def _registered_extras(top: Reader, base: Scenario) -> list[str]:
    """The names of ``controllers`` that the base scenario lacks but the registry has."""
    value = top.table.get("controllers")
    if not isinstance(value, list):
        return []
    names = [v for v in value if isinstance(v, str)]
    return [c for c in dict.fromkeys(names) if c not in base.controllers
            and c in components.CONTROLLERS]  # fmt: skip


def _controllers(top: Reader, base: Scenario) -> tuple[str, ...]:
    value = top.raw("controllers", [*base.controllers, *base.own_controllers])
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise top.error("controllers", "expected a non-empty list of controller names")
    for i, c in enumerate(value):
        if is_own(c):  # module:attribute: it must load now, not in a worker
            try:
                load_own(c, base, "controllers")
            except ConfigError as exc:
                raise top.error(f"controllers[{i + 1}]", f"{c!r}: {exc.message}") from None
            continue
        if c in base.own_controllers:  # [controllers.NAME] object = ...: loaded now too
            try:
                load_own(base.own_controllers[c], base, "controllers")
            except ConfigError as exc:
                raise top.error(f"controllers[{i + 1}]", f"{c!r}: {exc.message}") from None
            continue
        if c not in base.controllers:
            known = ", ".join(base.controllers)
            msg = (f"{c!r} is neither in scenario {base.name!r} ({known}) nor a registered "
                   f"controller ({', '.join(components.CONTROLLERS)})")  # fmt: skip
            raise top.error(f"controllers[{i + 1}]", msg)
    if len(set(value)) != len(value):
        raise top.error("controllers", "names a controller twice")
    return tuple(value)


def _parameter(
    params: Reader, key: str, base: Scenario, controllers: tuple[str, ...]
) -> Distribution:
    info = paths.resolve(params.source, key, base, controllers, params.key(key))
    hi = info.high

    def number(r: Reader, name: str, value: Any = None) -> float:
        """``r[name]``, or ``value`` reported as ``r[name]`` (a bare number, a grid entry)."""
        one = r if value is None else Reader(r.source, {name: value}, r.prefix)
        return one.number(name, min=info.low, max=hi, positive=info.positive)

    raw = params.raw(key)
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        out: Distribution = Fixed(number(params, key, raw))
        if info.section == "simulation":
            _check_sample_time(params, key, out.value, base)
        return out
    if not isinstance(raw, dict):
        raise params.error(key, "expected a number or a table such as { dist = 'uniform', ... }")
    r = params.sub(key)
    allowed = DISTRIBUTIONS if info.random else ("fixed", "grid")
    dist = r.string("dist", choices=allowed)
    if dist == "fixed":
        out = Fixed(number(r, "value"))
        if info.section == "simulation":
            _check_sample_time(r, "value", out.value, base)
    elif dist == "grid":
        values = r.raw("values")
        if not isinstance(values, list) or not values:
            raise r.error("values", "expected a non-empty list of numbers")
        names = [f"values[{i + 1}]" for i in range(len(values))]
        out = Grid(tuple(number(r, k, v) for k, v in zip(names, values, strict=True)))
        if info.section == "simulation":
            for k, v in zip(names, out.values, strict=True):
                _check_sample_time(r, k, v, base)
    else:
        low, high = number(r, "low"), number(r, "high")
        if low > high:
            raise r.error("high", f"must be >= low ({low:g}), got {high:g}")
        if dist == "loguniform" and not low > 0:
            raise r.error("low", f"must be > 0 for a log-uniform distribution, got {low:g}")
        out = Uniform(low, high) if dist == "uniform" else LogUniform(low, high)
    r.done()
    return out


def _check_sample_time(r: Reader, key: str, ts: float, base: Scenario) -> None:
    """``ts`` must divide the duration, and the reference must be feasible at its samples."""
    T = base.simulation.duration
    steps = T / ts
    if not steps < 1e15:
        raise r.error(key, f"{ts:g} s makes {steps:.3g} samples, far too many")
    limits.check_run(r.source, r.key(key), ts, _run_size(base, ts))
    if ts > T or abs(steps - round(steps)) > 1e-9 * steps:
        raise r.error(key, f"{ts:g} s does not divide the duration {T:g} s into whole samples")
    t = np.arange(sample_count(T, ts)) * ts
    try:
        joint_reference(base.arm, base.reference, t)
    except (ValueError, ConfigError) as exc:
        msg = exc.message if isinstance(exc, ConfigError) else str(exc)
        raise r.error(key, f"trajectory not feasible: {msg}") from None


def _check_runs_buildable(spec: SweepSpec) -> None:
    """Build run 0's scenario: whatever would fail in every run fails here, at load time."""
    _check_mass_scale(spec)
    run_scenario(spec, 0)


def _check_mass_scale(spec: SweepSpec) -> None:
    """The plant arm at both ends of a ``mass_scale`` range must be valid (named as the cause)."""
    for name, d in spec.parameters:
        t = target(spec, name)
        if t.section != "plant":
            continue
        if isinstance(d, Fixed):
            ends: tuple[float, ...] = (d.value,)
        elif isinstance(d, Grid):
            ends = d.values
        else:
            ends = (d.low, d.high)
        for v in ends:
            try:
                paths.apply(spec.base, t, v, named_controllers(spec))
            except ConfigError as exc:
                msg = f"{v:g} makes the plant arm invalid ({exc.key}: {exc.message})"
                raise ConfigError(spec.source, f"parameters.{name}", msg) from None
