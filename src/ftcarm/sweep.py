"""Robustness sweeps: Monte Carlo over faults and parameters, locally or on a Dask cluster.

``load_sweep("paper-robustness" | path) -> SweepSpec`` reads and validates a
sweep spec (TOML, docs/sweeps.md); ``run_sweep(spec, out_dir) -> pyarrow.Table``
runs what ``out_dir`` does not hold yet and returns one row per
``(run, controller)``.

- A run is identified by ``(spec hash, run index)``. Its parameters come from
  :func:`run_parameters`: a random parameter is drawn from its own stream
  ``numpy.random.default_rng([seed, index, crc32(name)])``; grid parameters
  take combination ``index mod (grid size)`` of their Cartesian product. So a
  run's result depends neither on the worker count nor on the order in which
  runs finish, and growing ``runs`` keeps the runs already done.
- Work goes out in chunks of runs; a chunk runs every controller through
  :func:`ftcarm.simulator.simulate_batch` (numba threads set to 1, so that
  workers x threads = cores) and comes back as a table that the calling
  process writes as one part file, atomically (temporary name, then
  ``os.replace``). Running again completes only the missing runs.
- The spec hash covers everything that changes a result (the base scenario
  as loaded, controllers, seed, parameters, the ftcarm version) and nothing
  that does not (``name``, ``description``, ``runs``, ``chunk``). Part files
  carry it in their names, ``manifest.json`` records it, and a folder that
  holds another hash's results is refused (``fresh=True`` discards them).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import re
import sys
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import components, feedback, limits, outdir, paths
from ._toml import Reader, builtin_names, expect_kind, is_file, parse, resolve
from .errors import ConfigError, SimulationError
from .faults import kinds_present
from .feedback import Progress
from .metrics import METRICS, Phase, after_onsets, window_metrics
from .metrics import column_name as metric_column
from .reference import joint_reference
from .result import SimResult, sample_count
from .scenario import Scenario, check_name, load_scenario
from .simulator import DEFAULT_LANES, announce_kernels, simulate_batch

FORMAT = 3  # of the spec hash and the part files; bump when either changes meaning
# (3: per-joint columns end in _j<k>, rmse_deg_j1 for rmse_deg_1; a [draw]'s two phases)
MANIFEST = "manifest.json"
RESULTS = "results.parquet"
PART_PREFIX = "part-"
PART_NAME = re.compile(r"part-(?P<hash>[0-9a-f]{16})-\d{6}-\d{6}\.parquet")
"""A part file's name: ``part-<spec hash>-<first run>-<last run>.parquet``."""
SPEC_FILES = ("sweep.toml", "scenario.toml", "arm.toml")  # the resolved spec, re-runnable
REPORT = "report.html"  # `ftcarm report` / `--report` (ftcarm.webreport), when asked for
_TMP_MARK = ".tmp-"

# --------------------------------------------------------------------------- distributions


@dataclass(frozen=True)
class Fixed:
    """Always ``value``."""

    value: float

    def describe(self) -> str:
        return f"{self.value:g}"


@dataclass(frozen=True)
class Uniform:
    """``U(low, high)``."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def describe(self) -> str:
        return f"U({self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class LogUniform:
    """``exp(U(log low, log high))``: uniform in the logarithm, ``0 < low``."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))

    def describe(self) -> str:
        return f"logU({self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class Grid:
    """One of ``values``: grids combine as a Cartesian product, cycled over the runs."""

    values: tuple[float, ...]

    def describe(self) -> str:
        return "grid [" + ", ".join(f"{v:g}" for v in self.values) + "]"


Distribution = Fixed | Uniform | LogUniform | Grid
DISTRIBUTIONS = ("fixed", "uniform", "loguniform", "grid")


# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: a base scenario and how each run departs from it."""

    name: str
    base: Scenario
    controllers: tuple[str, ...]
    parameters: tuple[tuple[str, Distribution], ...]  # in file order (grids: slowest first)
    runs: int
    seed: int
    chunk: int | None = None  # runs per task; None: chosen from the work and the workers
    description: str = ""
    source: str = "<memory>"
    draw: Any = None  # ftcarm.fault_draw.FaultDraw: one fault drawn per run ([draw])
    # per controller, the diagnosis thresholds calibrated before the runs (not hashed:
    # derived from the rest; ftcarm.fault_draw)
    thresholds: Any = None

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.parameters)

    @property
    def grid_size(self) -> int:
        return math.prod(len(d.values) for _, d in self.parameters if isinstance(d, Grid))

    @property
    def n_joints(self) -> int:
        return self.base.arm.n

    @property
    def one_fault(self) -> bool:
        """Whether each run's phases are "before" and "after" its one fault (a ``[draw]``,
        whose runs have one acting fault at most, unless the base scenario fixes its
        ``[metrics] phases``): :func:`phase_edges`."""
        return self.draw is not None and self.base.phase_bounds is None

    @property
    def n_phases(self) -> int:
        """Metric phases in every run (:func:`phase_edges`): columns ``phase1`` .. ``phaseP``."""
        return 2 if self.one_fault else len(phase_edges(self.base)) - 1

    @functools.cached_property
    def hash(self) -> str:
        """16 hex digits of SHA-256 over what determines the results (:func:`spec_identity`)."""
        text = json.dumps(spec_identity(self), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> SweepSpec:
        return dataclasses.replace(self, **changes)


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
        from .fault_draw import read_draw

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
    from .compare import comparison_scenario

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
    value = top.raw("controllers", list(base.controllers))
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise top.error("controllers", "expected a non-empty list of controller names")
    for i, c in enumerate(value):
        if c not in base.controllers:
            known = ", ".join(base.controllers)
            msg = (f"{c!r} is neither in scenario {base.name!r} ({known}) nor a registered "
                   f"controller ({', '.join(components.CONTROLLERS)})")  # fmt: skip
            raise top.error(f"controllers[{i + 1}]", msg)
    if len(set(value)) != len(value):
        raise top.error("controllers", "names a controller twice")
    return tuple(value)


def target(spec: SweepSpec, key: str) -> paths.Target:
    """Where parameter ``key`` of ``spec`` acts (:mod:`ftcarm.paths`)."""
    return paths.resolve(spec.source, key, spec.base, spec.controllers)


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
                paths.apply(spec.base, t, v, spec.controllers)
            except ConfigError as exc:
                msg = f"{v:g} makes the plant arm invalid ({exc.key}: {exc.message})"
                raise ConfigError(spec.source, f"parameters.{name}", msg) from None


# --------------------------------------------------------------------------- runs


def run_parameters(spec: SweepSpec, index: int) -> dict[str, float]:
    """Parameter values of run ``index``; depends only on the spec and ``index``.

    Grids: the Cartesian product of every grid's values, in file order with the
    last grid varying fastest (like :func:`itertools.product`), cycled:
    run ``index`` takes combination ``index mod grid_size``. Random parameters:
    one draw from ``default_rng([seed, index, crc32(name)])``, so adding or
    reordering parameters leaves the other parameters' draws unchanged.
    """
    grids = [(n, d) for n, d in spec.parameters if isinstance(d, Grid)]
    combo: dict[str, float] = {}
    rest = index % spec.grid_size
    for name, d in reversed(grids):
        rest, pos = divmod(rest, len(d.values))
        combo[name] = d.values[pos]
    out: dict[str, float] = {}
    for name, d in spec.parameters:
        if isinstance(d, Fixed):
            out[name] = d.value
        elif isinstance(d, Grid):
            out[name] = combo[name]
        else:
            rng = np.random.default_rng([spec.seed, index, zlib.crc32(name.encode())])
            out[name] = d.draw(rng)
    return out


def run_scenario(spec: SweepSpec, index: int, params: dict[str, float] | None = None) -> Scenario:
    """The base scenario with run ``index``'s parameters applied (in file order), for the
    spec's controllers."""
    p = run_parameters(spec, index) if params is None else params
    sc = dataclasses.replace(
        spec.base, controllers={c: spec.base.controllers[c] for c in spec.controllers}
    )
    for key, value in p.items():
        sc = paths.apply(sc, target(spec, key), value, spec.controllers)
    if spec.draw is not None:
        from .fault_draw import draw, faults_of

        drawn = draw(spec.draw, spec.seed, index, sc.arm.n)
        sc = dataclasses.replace(sc, faults=faults_of(spec.draw, drawn, sc.simulation.duration))
    return dataclasses.replace(sc, name=f"{spec.name}#{index}")


def phase_edges(sc: Scenario, one_fault: bool = False) -> list[float]:
    """Edges of the metric phases ``[0, t1), [t1, t2), ..., [t_last, T]`` (:func:`windows`).

    Like :meth:`Scenario.phases` but with a fixed count, so that every run has
    the same columns: one inner edge per fault kind present (in registry order), at its
    first instance's onset clipped to ``[0, T]``, in time order. Where the
    onsets are distinct and inside ``(0, T)`` the phases are exactly
    ``sc.phases()``; otherwise a window can be empty (its RMSE is NaN).
    ``one_fault`` (:attr:`SweepSpec.one_fault`, a ``[draw]``'s runs): one inner edge, at
    the onset of the run's acting fault (T in a fault-free run: its templates all start
    after the end), so phase 1 is before the fault and phase 2 after it.
    Fixed ``[metrics] phases`` in the base scenario are used as they are.
    """
    T = sc.simulation.duration
    if sc.phase_bounds is not None:
        return [0.0, *(b for b in sc.phase_bounds if 0.0 < b < T), T]
    if one_fault:
        return [0.0, min(max(min((f.onset for f in sc.faults), default=T), 0.0), T), T]
    inner = []
    for kind in kinds_present(sc.faults):
        onsets = [f.onset for f in sc.faults if f.kind == kind]
        if onsets:
            inner.append(min(max(onsets[0], 0.0), T))
    return [0.0, *sorted(inner), T]


def windows(edges: Sequence[float]) -> list[Phase | None]:
    """The phases between ``edges`` (:func:`phase_edges`, ending at T): ``[e_p, e_p+1)``, the
    one that ends at T with its last sample, ``[e_p, T]``; None for an empty one
    (``e_p = e_p+1``: onsets that coincide, an onset at 0 or at T, a fault that does not
    act in the run)."""
    T = edges[-1]
    return [Phase(a, b, closed=b >= T) if b > a else None for a, b in itertools.pairwise(edges)]


def status_of(result: SimResult) -> str:
    """``"ok"``, ``"diverged"`` or ``"non-finite state"``."""
    return result.status


SWEEP_METRICS = tuple(m.key for m in METRICS if m.key != "rmse_deg")
"""The per-joint metrics of a whole run in a sweep's table, besides its RMSE (which has
columns of its own, per phase too; :data:`ftcarm.metrics.METRICS`; ``saturated`` is 0
without torque limits)."""


def columns(spec: SweepSpec) -> list[tuple[str, str]]:
    """``(name, type)`` of every result column, in order (docs/sweeps.md)."""
    n, P = spec.n_joints, spec.n_phases
    from .fault_draw import diagnosis_columns, draw_columns

    cols = [("run", "int64"), ("controller", "string")]
    cols += [(name, "float64") for name in spec.param_names]
    if spec.draw is not None:
        cols += draw_columns()
    cols += [("status", "string")]
    cols += [(f"rmse_deg_j{j + 1}", "float64") for j in range(n)]
    cols += [(f"rmse_deg_phase{p + 1}_j{j + 1}", "float64") for p in range(P) for j in range(n)]
    cols += [(f"phase{p + 1}_t0", "float64") for p in range(P)]
    cols += [(f"{metric_column(key)}_j{j + 1}", "float64") for key in SWEEP_METRICS
             for j in range(n)]  # fmt: skip
    cols += [(f"{key}_fault{p + 1}_j{j + 1}", "float64") for key in ("peak_error_deg", "recovery_s")
             for p in range(P - 1) for j in range(n)]  # fmt: skip
    if spec.draw is not None and spec.draw.diagnose:
        cols += diagnosis_columns()
    cols += [("message", "string")]
    return cols


def schema(spec: SweepSpec) -> Any:
    import pyarrow as pa

    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}
    meta = {"ftcarm.sweep": spec.name, "ftcarm.spec_hash": spec.hash}
    return pa.schema([(name, types[t]) for name, t in columns(spec)], metadata=meta)


_KERNEL_LOCK = threading.Lock()  # numba's workqueue layer forbids concurrent parallel calls


def run_chunk(spec: SweepSpec, runs: Sequence[int], threads: int | None = 1) -> Any:
    """Simulate ``runs`` under every controller of ``spec``: a table of ``len(runs) x controllers``.

    ``threads`` sets numba's thread count for this thread first (1 in worker
    processes, so that workers x threads = cores; None leaves it as it is).
    Rows come run by run, controllers in spec order.
    """
    import numba
    import pyarrow as pa

    if threads is not None:
        numba.set_num_threads(threads)
    runs = [int(i) for i in runs]
    params = [run_parameters(spec, i) for i in runs]
    scenarios = [run_scenario(spec, i, p) for i, p in zip(runs, params, strict=True)]
    with _KERNEL_LOCK:
        results = {c: simulate_batch(scenarios, c) for c in spec.controllers}
    rows: dict[str, list[Any]] = {name: [] for name, _ in columns(spec)}
    n, P = spec.n_joints, spec.n_phases
    if spec.draw is not None:
        from .fault_draw import diagnosis_row, draw, true_kind
    for k, (index, sc) in enumerate(zip(runs, scenarios, strict=True)):
        edges = phase_edges(sc, spec.one_fault)
        drawn = None if spec.draw is None else draw(spec.draw, spec.seed, index, n)
        phases = windows(edges)
        for c in spec.controllers:
            res = results[c][k]
            rows["run"].append(index)
            rows["controller"].append(c)
            for name in spec.param_names:
                rows[name].append(params[k][name])
            if drawn is not None:
                rows["fault_kind"].append(true_kind(spec.draw, drawn))
                rows["fault_joint"].append(drawn.joint)
                rows["fault_onset"].append(drawn.onset)
                rows["fault_scale"].append(drawn.scale)
            status = status_of(res)
            rows["status"].append(status)
            overall, per_phase = _rmse(res, phases, ok=status == "ok", n=n)
            for j in range(n):
                rows[f"rmse_deg_j{j + 1}"].append(overall[j])
                for p in range(P):
                    rows[f"rmse_deg_phase{p + 1}_j{j + 1}"].append(per_phase[p][j])
            for p in range(P):
                rows[f"phase{p + 1}_t0"].append(edges[p])
            for key, values in _run_metrics(res, phases, ok=status == "ok", n=n).items():
                for j in range(n):
                    rows[f"{key}{j + 1}"].append(values[j])
            if spec.draw is not None and spec.draw.diagnose:
                from .fault_draw import diagnose_logged

                diag = diagnose_logged(res, sc, spec.thresholds[c])
                for key, value in diagnosis_row(diag, diag is not None).items():
                    rows[key].append(value)
            rows["message"].append(res.message)
    return pa.table(rows, schema=schema(spec))


def _run_metrics(res: SimResult, phases: list[Phase | None], ok: bool, n: int) -> dict[str, Any]:
    """A run's :data:`SWEEP_METRICS` and, in each phase after the first (from a fault kind's
    onset to the next one's), its peak error and recovery time, by column prefix (the joint
    number follows); NaN for a failed run or an empty window, and for a recovery that did
    not happen."""
    after_keys = ("peak_error_deg", "recovery_s")
    stems = [f"{metric_column(k)}_j" for k in SWEEP_METRICS]
    stems += [f"{k}_fault{p + 1}_j" for k in after_keys for p in range(len(phases) - 1)]
    if not ok:
        return {s: [np.nan] * n for s in stems}
    lim = res.torque_limit
    w = window_metrics(res.t, res.error, res.tau, np.full(n, np.inf) if lim is None else lim)
    out: dict[str, Any] = {f"{metric_column(k)}_j": w[k] for k in SWEEP_METRICS}
    for p, ph in enumerate(phases[1:]):
        m = None if ph is None else ph.mask(res.t)
        if m is None or not m.any():
            out[f"peak_error_deg_fault{p + 1}_j"] = out[f"recovery_s_fault{p + 1}_j"] = [np.nan] * n
            continue
        (after,) = after_onsets(res.t[m], res.error[m], [float(res.t[m][0])])
        out[f"peak_error_deg_fault{p + 1}_j"] = after["peak_error_deg"]
        rec = after["recovery_s"]
        out[f"recovery_s_fault{p + 1}_j"] = [np.nan if r is None else r for r in rec]
    return out


def _rmse(res: SimResult, phases: list[Phase | None], ok: bool, n: int) -> tuple[Any, list[Any]]:
    nan = np.full(n, np.nan)
    if not ok:
        return nan, [nan] * len(phases)
    per_phase = []
    for ph in phases:
        if ph is not None and ph.mask(res.t).any():
            per_phase.append(res.rmse(t0=ph.t0, t1=None if ph.closed else ph.t1))
        else:  # an empty window (:func:`windows`), or one between two samples
            per_phase.append(nan)
    return res.rmse(), per_phase


# --------------------------------------------------------------------------- identity


def spec_identity(spec: SweepSpec) -> dict[str, Any]:
    """What the spec hash covers: everything that changes a run's result, nothing else."""
    from . import __version__

    return {
        "format": FORMAT,
        "ftcarm": __version__,
        "scenario": _canonical(spec.base),
        "controllers": list(spec.controllers),
        "metrics": list(SWEEP_METRICS),  # a new metric is a new column: not resumed into
        "seed": spec.seed,
        "parameters": [[name, type(d).__name__, _canonical(d)] for name, d in spec.parameters],
        **({"draw": _canonical(spec.draw)} if spec.draw is not None else {}),
    }


_NOT_HASHED = {"name", "description", "source"}


def _canonical(obj: Any) -> Any:
    """Plain JSON data for a scenario (dataclasses, tuples, arrays), labels left out."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"__type__": type(obj).__name__}
        for f in dataclasses.fields(obj):
            if f.init and f.name not in _NOT_HASHED:
                out[f.name] = _canonical(getattr(obj, f.name))
        return out
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _canonical(obj.tolist())
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    if isinstance(obj, (float, np.floating)):
        return repr(float(obj))  # exact, and inf/nan as text
    raise TypeError(f"cannot hash a {type(obj).__name__}")  # pragma: no cover


# --------------------------------------------------------------------------- the folder


class Store:
    """A results folder: manifest, part files of one spec hash, the consolidated table."""

    def __init__(self, spec: SweepSpec, out_dir: Path) -> None:
        self.spec = spec
        self.dir = Path(out_dir)
        self.hash = spec.hash

    # parts ----------------------------------------------------------------
    def part_name(self, runs: Sequence[int]) -> str:
        return f"{PART_PREFIX}{self.hash}-{min(runs):06d}-{max(runs):06d}.parquet"

    def parts(self) -> list[Path]:
        """The part files of this spec hash, by name."""
        return sorted(p for p in self.dir.glob(f"{PART_PREFIX}{self.hash}-*.parquet")
                      if PART_NAME.fullmatch(p.name))  # fmt: skip

    def other_parts(self) -> list[Path]:
        """Part files that a sweep of another spec hash wrote here (:func:`written_part`)."""
        ours = f"{PART_PREFIX}{self.hash}-"
        return [p for p in sorted(self.dir.glob(f"{PART_PREFIX}*.parquet"))
                if not p.name.startswith(ours) and written_part(p)]  # fmt: skip

    def write_part(self, table: Any, runs: Sequence[int]) -> Path:
        path = self.dir / self.part_name(runs)
        _atomic_parquet(table, path)
        return path

    def done_runs(self) -> set[int]:
        """Runs with a row for every controller in the part files (unreadable parts ignored)."""
        import pyarrow.parquet as pq

        seen: dict[int, set[str]] = {}
        for path in self.parts():
            try:
                t = pq.read_table(path, columns=["run", "controller"])
            except Exception as exc:  # a damaged part counts as missing; it gets rewritten
                print(f"ftcarm sweep: ignoring unreadable {path.name}: {exc}", file=sys.stderr)
                continue
            for r, c in zip(t["run"].to_pylist(), t["controller"].to_pylist(), strict=True):
                seen.setdefault(r, set()).add(c)
        want = set(self.spec.controllers)
        return {r for r, cs in seen.items() if want <= cs}

    def read(self, runs: int) -> Any:
        """Every row of runs ``0..runs-1`` from the parts: sorted, one per (run, controller)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        sch = schema(self.spec)
        tables = []
        for path in self.parts():
            try:
                tables.append(pq.read_table(path, schema=sch))
            except Exception:  # reported by done_runs
                continue
        if not tables:
            return sch.empty_table()
        t = pa.concat_tables(tables)
        t = t.filter(pc.less(t["run"], runs))
        ctrl = pc.index_in(t["controller"], value_set=pa.array(self.spec.controllers))
        key = t["run"].to_numpy() * len(self.spec.controllers) + ctrl.to_numpy()
        _, first = np.unique(key, return_index=True)  # sorted keys, first occurrence
        return t.take(pa.array(first)).replace_schema_metadata(sch.metadata)

    # manifest -------------------------------------------------------------
    def open(self, fresh: bool) -> None:
        """Create the folder; refuse (or with ``fresh`` clear) results of another spec hash.

        A folder that no sweep wrote (no sweep manifest) is written into as long as none of
        its files has the name of a sweep output (:mod:`ftcarm.outdir`); its files stay.
        """
        outdir.prepare(self.dir, "sweep", self.outputs(), self.owned())
        path = self.dir / MANIFEST
        old = None
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8")).get("spec_hash")
            except (OSError, ValueError, AttributeError):
                old = "<unreadable>"
        stale = (old is not None and old != self.hash) or bool(self.other_parts())
        if stale and not fresh:
            raise ConfigError(self.spec.source, "", self._stale_message(old))
        if fresh:
            self.clear()
        self._clean_temporaries()
        if old != self.hash or fresh:
            manifest = {
                "sweep": self.spec.name, "spec_hash": self.hash, "source": self.spec.source,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "identity": spec_identity(self.spec),
            }  # fmt: skip
            _atomic_text(json.dumps(manifest, indent=2) + "\n", path)

    def _stale_message(self, old: str | None) -> str:
        """Why this folder's results are not this spec's: another spec, or an older ftcarm
        whose files mean something else (:data:`FORMAT`)."""
        fix = "pass --fresh (fresh=True) to discard them, or choose another --out"
        manifest = outdir.read_manifest(self.dir) or {}
        identity = manifest.get("identity")
        found = identity.get("format") if isinstance(identity, dict) else None
        if isinstance(found, int) and found != FORMAT:
            return (f"{self.dir} holds sweep results of an older ftcarm (results format "
                    f"{found}; this one writes format {FORMAT}, with other column names, "
                    f"docs/sweeps.md); {fix}")  # fmt: skip
        return (f"{self.dir} holds results of a different spec (hash {old or 'in part names'}, "
                f"this spec {self.hash}); {fix}")  # fmt: skip

    def outputs(self) -> list[str]:
        """Names a sweep writes here (this spec's part files found here, since theirs vary)."""
        from .sweep_report import OUTPUTS

        parts = [p.name for p in self.parts()] if self.dir.is_dir() else []
        return [RESULTS, *OUTPUTS, REPORT, *SPEC_FILES, *parts]

    def owned(self) -> list[str]:
        """Everything :meth:`outputs` names, if a sweep's manifest marks the folder as ours."""
        ours = self.dir.is_dir() and outdir.manifest_kind(outdir.read_manifest(self.dir)) == "sweep"
        return self.outputs() if ours else []

    def clear(self) -> None:
        """Remove what sweeps wrote here: the part files of any spec hash that a sweep wrote
        (:func:`written_part`: a file that merely has such a name stays), results, summary,
        figures, report, resolved spec, manifest (:meth:`open` has checked that the folder
        is a sweep's, or that none of these names is someone else's)."""
        from .sweep_report import OUTPUTS

        for p in sorted(self.dir.glob(f"{PART_PREFIX}*.parquet")):
            if written_part(p):
                p.unlink()
        for name in (MANIFEST, RESULTS, *OUTPUTS, REPORT, *SPEC_FILES):
            (self.dir / name).unlink(missing_ok=True)

    def _clean_temporaries(self) -> None:
        """Remove temporary files of this folder's outputs (:func:`_tmp_path`, and
        summary.md's and the figures' in :mod:`ftcarm.sweep_report`) left by a killed process
        (whose pid is no longer alive); nothing else."""
        from .sweep_report import OUTPUTS

        names = {MANIFEST, RESULTS, *OUTPUTS, REPORT, *SPEC_FILES}
        for p in self.dir.glob(f".*{_TMP_MARK}*"):
            m = _TMP_NAME.fullmatch(p.name)
            if m is None or not (m["name"] in names or PART_NAME.fullmatch(m["name"])):
                continue
            if not outdir.alive(int(m["pid"])):
                p.unlink(missing_ok=True)


def written_part(path: Path) -> bool:
    """Whether ``path`` is a part file that a sweep wrote: its name is :data:`PART_NAME`'s
    and its Parquet schema records the same spec hash (``ftcarm.spec_hash``, which
    :func:`schema` writes). A file that only looks like one, or that cannot be read, is not."""
    import pyarrow.parquet as pq

    m = PART_NAME.fullmatch(path.name)
    if m is None:
        return False
    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception:  # not Parquet, unreadable: not one we can tell is ours
        return False
    return meta.get(b"ftcarm.spec_hash") == m["hash"].encode()


_TMP_NAME = re.compile(r"\.(?P<name>.+)\.tmp-(?P<pid>\d+)(?:\.\d+|\.png)?")
"""A temporary file of an output ``name``, by process ``pid`` (:func:`_tmp_path`;
:func:`ftcarm.sweep_report.write_summary`'s ``.{name}.tmp-{pid}.png`` and ``…tmp-{pid}``)."""


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}{_TMP_MARK}{os.getpid()}.{threading.get_ident()}")


def _atomic_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    tmp = _tmp_path(path)
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _atomic_text(text: str, path: Path) -> None:
    tmp = _tmp_path(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------- execution


def chunks(runs: Sequence[int], size: int) -> list[list[int]]:
    """Consecutive groups of ``size`` runs (the last may be shorter)."""
    runs = list(runs)
    return [runs[i : i + size] for i in range(0, len(runs), size)]


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _chunk_size(spec: SweepSpec, n_missing: int, parallel: int) -> int:
    if spec.chunk:
        return spec.chunk
    # About four chunks per worker (load balance), at most 25 runs (progress, resume granularity).
    return max(1, min(25, math.ceil(n_missing / (4 * max(parallel, 1)))))


def _init_worker() -> None:  # pragma: no cover - runs in the worker processes
    """One numba thread per worker process; end the process when its parent is gone.

    A pool worker blocks on a queue whose write end it holds itself, so a parent
    killed with SIGKILL would leave it waiting forever: a watchdog thread ends it
    once it is re-parented (within a second, or when the chunk in hand returns).
    """
    import signal

    import numba

    # Ctrl-C reaches the whole process group; the parent alone handles it and ends the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    feedback.set_quiet(True)  # the parent says what compiles, once (_run_local)
    numba.set_num_threads(1)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="ftcarm-parent-watch", daemon=True).start()


Done = Callable[[list[int], Any], None]

REIMPORT_EXIT = 3
"""Exit status of a worker process whose start-up import of the calling script reached
:func:`run_sweep` (a script without ``if __name__ == "__main__":``): the parent, which
watches its workers, turns it into one :class:`ConfigError`."""

WATCH_S = 0.2
"""s: how often the calling process checks that its worker processes are alive."""


def _importing_main_in_child() -> bool:
    """Whether this process is a ``spawn`` child still importing its parent's main script
    as ``__mp_main__``: a :func:`run_sweep` reached then is the script's unguarded call,
    run again. The flag is the one :mod:`multiprocessing` itself checks to refuse starting
    processes in that state; were it gone, that refusal (a traceback in the child) and
    :func:`_check_workers` in the parent would still end the sweep at once."""
    import multiprocessing

    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


def _main_script() -> str:
    main = sys.modules.get("__main__")
    return str(getattr(main, "__file__", None) or "run_sweep")


def _check_workers(workers: Sequence[Any]) -> None:
    """Raise if one of the pool's first worker processes has ended: a pool worker does not
    end while there is work, and :class:`multiprocessing.pool.Pool` would replace it and
    wait for ever for the chunk it held (or, for a worker that could not start, start one
    after another)."""
    for p in workers:
        code = p.exitcode
        if code is None:
            continue
        if code == REIMPORT_EXIT:
            raise ConfigError(
                _main_script(), "",
                "run_sweep with workers > 1 starts worker processes that import this script "
                "again, and this script calls run_sweep when imported: put the call under "
                '`if __name__ == "__main__":` (docs/sweeps.md), or pass workers=1',
            )  # fmt: skip
        how = f"killed by signal {-code}" if code < 0 else f"exit status {code}"
        raise SimulationError(
            f"a sweep worker process ended ({how}; out of memory?) with a chunk of runs in "
            "hand; the finished parts are kept: the same command runs the rest"
        )


def _run_local(spec: SweepSpec, work: list[list[int]], workers: int, done: Done) -> None:
    """Run the chunks in this process (1 worker) or in a pool of ``workers`` processes,
    checking every :data:`WATCH_S` that none of them has died."""
    if workers == 1:
        import numba

        before = numba.get_num_threads()
        try:
            for runs in work:
                done(runs, run_chunk(spec, runs, threads=1))
        finally:
            numba.set_num_threads(before)
        return
    import multiprocessing

    # The workers compile quietly, at once: one line, for the modules of the first chunk.
    first = work[0]
    announce_kernels(run_scenario(spec, first[0]), list(spec.controllers),
                     DEFAULT_LANES if len(first) > 1 else 1)  # fmt: skip
    # spawn, not fork: a forked child of a process whose OpenMP/TBB threads are running can hang.
    # A Pool, not a ProcessPoolExecutor: terminate() ends the workers at once on Ctrl-C.
    ctx = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    pool = ctx.Pool(processes=workers, initializer=_init_worker)
    try:
        started = [p for p in multiprocessing.active_children() if p not in before]
        tasks = pool.imap_unordered(_chunk_task, [(spec, runs) for runs in work])
        for _ in work:
            while (got := _next_result(tasks)) is None:
                _check_workers(started)
            done(*got)
        pool.close()
    except BaseException:
        pool.terminate()  # SIGTERM: a worker inside a compiled kernel ends too
        raise
    finally:
        pool.join()


def _next_result(tasks: Any) -> tuple[list[int], Any] | None:
    """The next finished chunk of ``tasks`` (a pool's ``imap_unordered``), or None if none
    finished within :data:`WATCH_S`."""
    import multiprocessing

    try:
        return tasks.next(timeout=WATCH_S)
    except multiprocessing.TimeoutError:
        return None


def _chunk_task(job: tuple[SweepSpec, list[int]]) -> tuple[list[int], Any]:
    spec, runs = job
    return runs, run_chunk(spec, runs, 1)


SCHEDULER_PATTERN = re.compile(r"(tcp|tls|ucx|ws|wss|inproc)://[^\s/:]+(:\d{1,5})?/?")


def check_scheduler(address: str) -> None:
    """A scheduler address must look like ``tcp://host:8786``: refused at once otherwise,
    instead of dask's connect timeout and its noise at exit."""
    if not SCHEDULER_PATTERN.fullmatch(address):
        raise ConfigError(
            "--scheduler", "", f"{address!r} is not a scheduler address such as tcp://host:8786"
        )


def _connect(scheduler: str) -> Any:
    """A dask.distributed client of ``scheduler``, or one line saying why not (before the
    results folder is touched)."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--scheduler", scheduler, "needs dask.distributed: pip install 'ftcarm[cluster]'"
        ) from None
    check_scheduler(scheduler)
    try:
        # The connect timeout is dask's (distributed.comm.timeouts.connect, 30 s by default).
        return Client(scheduler, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError("--scheduler", scheduler, f"cannot connect: {exc}") from None


def _run_dask(spec: SweepSpec, work: list[list[int]], client: Any, done: Done) -> None:
    """Run the chunks on an existing dask.distributed cluster; this process writes the parts."""
    from distributed import as_completed

    futures = []
    try:
        [spec_f] = client.scatter([spec], broadcast=True, hash=False)
        for runs in work:
            key = f"ftcarm-sweep-{spec.hash}-{runs[0]}-{runs[-1]}"
            futures.append(client.submit(run_chunk, spec_f, runs, 1, key=key, pure=False))
        runs_of = {f.key: runs for f, runs in zip(futures, work, strict=True)}
        for fut in as_completed(futures, loop=client.loop):
            done(runs_of[fut.key], fut.result())
            fut.release()
    finally:
        if futures:
            client.cancel(futures)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    fresh: bool = False,
    summary: bool = True,
) -> Any:
    """Run the runs ``0..runs-1`` of ``spec`` that ``out_dir`` lacks; return all as a table.

    ``workers``: processes on this machine (default: every core); ``scheduler``:
    the address of a dask.distributed scheduler (``tcp://host:8786``) to run on
    instead. ``progress``: a tqdm bar on stderr (shown only when stderr is a
    terminal). ``fresh``: discard the results of another spec in ``out_dir``
    instead of refusing. ``summary``: write summary.md and the box plots.
    Returns a :class:`pyarrow.Table`, one row per (run, controller), sorted;
    also written to ``out_dir/results.parquet``.

    In a script, call it under ``if __name__ == "__main__":``: with ``workers > 1`` the
    worker processes import the script again, and a worker whose import reaches this
    function ends at once while the caller's call raises :class:`ConfigError` saying so.
    """
    if _importing_main_in_child():  # the unguarded call of a script, in a starting worker
        raise SystemExit(REIMPORT_EXIT)  # quietly: the parent reports it (_check_workers)
    n_runs = spec.runs if runs is None else runs
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ConfigError("--runs", "", f"must be a whole number >= 1, got {n_runs!r}")
    limits.check_rows("--runs", "", n_runs, len(spec.controllers))
    if scheduler is not None and workers is not None:
        msg = "is for this machine; with --scheduler the cluster decides"
        raise ConfigError("--workers", "", msg)
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError("--workers", "", f"must be >= 1, got {workers!r}")
    cores = default_workers()
    if workers is not None and workers > cores:
        feedback.note(f"--workers {workers} is more than the {cores} cores here: using {cores}")
        workers = cores
    client = _connect(scheduler) if scheduler is not None else None
    try:
        return _sweep_into(spec, Path(out_dir), n_runs, workers or cores, client, scheduler,
                           progress, fresh, summary)  # fmt: skip
    finally:
        if client is not None:
            client.close()


def calibrated(spec: SweepSpec, progress: bool = False) -> SweepSpec:
    """``spec`` with the diagnosis thresholds of each controller, calibrated on the
    ``[draw]``'s fault-free calibration runs (:mod:`ftcarm.fault_draw`)."""
    from .diagnosis import calibrate
    from .fault_draw import CALIBRATION_OFFSET

    d = spec.draw
    cal = spec.replace(seed=spec.seed + CALIBRATION_OFFSET,
                       draw=dataclasses.replace(d, fault_free=1.0))  # fmt: skip
    scenarios = [run_scenario(cal, i) for i in range(d.calibration_runs)]
    if progress:
        feedback.note(f"sweep {spec.name!r}: calibrating the diagnosis on {len(scenarios)} "
                      f"fault-free runs at {d.false_alarms_per_hour:g} false alarm/h")  # fmt: skip
    thresholds = {}
    with _KERNEL_LOCK:
        for c in spec.controllers:
            results = simulate_batch(scenarios, c)
            bad = [r for r in results if not r.success]
            if bad:
                raise ConfigError(spec.source, "draw", f"a fault-free calibration run of {c!r} "
                                  f"failed: {bad[0].message}")  # fmt: skip
            thresholds[c] = calibrate(results, spec.base.arm, d.false_alarms_per_hour)
    return spec.replace(thresholds=thresholds)


def _sweep_into(
    spec: SweepSpec, out_dir: Path, n_runs: int, parallel: int, client: Any,
    scheduler: str | None, progress: bool, fresh: bool, summary: bool,
) -> Any:  # fmt: skip
    """:func:`run_sweep` once its arguments are checked (and the cluster reached)."""
    store = Store(spec, out_dir)
    store.open(fresh)
    if spec.draw is not None and spec.draw.diagnose and spec.thresholds is None:
        spec = calibrated(spec, progress)
    from .resolved import sweep_files

    try:
        for name, text in sweep_files(spec).items():  # the spec as run, re-runnable as is
            _atomic_text(text, store.dir / name)
    except OSError as exc:
        raise outdir.os_error(store.dir, exc) from None
    have = store.done_runs()
    missing = [i for i in range(n_runs) if i not in have]
    work = chunks(missing, _chunk_size(spec, len(missing), parallel))
    if progress:
        where = f"on {scheduler}" if scheduler else f"{min(parallel, max(len(work), 1))} workers"
        already = f", {n_runs - len(missing)} already done" if have and missing else ""
        feedback.note(
            f"sweep {spec.name!r}: {n_runs} runs x {len(spec.controllers)} controllers "
            f"({', '.join(spec.controllers)}){already}; {len(missing)} to run, {where}, "
            f"into {store.dir}"
        )
    if progress and spec.grid_size > n_runs:
        feedback.note(
            f"the grids have {spec.grid_size} combinations and {n_runs} runs take only the "
            "first of them (raise runs to cover them all)"
        )
    if work:
        with Progress(n_runs, f"sweep {spec.name}", unit="run", enabled=progress) as bar:
            bar.set(n_runs - len(missing))

            def done(chunk_runs: list[int], table: Any) -> None:
                store.write_part(table, chunk_runs)
                bar.update(len(chunk_runs))

            if client is not None:
                _run_dask(spec, work, client, done)
            else:
                _run_local(spec, work, min(parallel, len(work)), done)
    table = store.read(n_runs)
    try:
        _atomic_parquet(table, store.dir / RESULTS)
        if summary:
            from .sweep_report import write_summary

            write_summary(spec, table, store.dir)
    except OSError as exc:
        raise outdir.os_error(store.dir, exc) from None
    return table


__all__ = [
    "Fixed",
    "Grid",
    "LogUniform",
    "SweepSpec",
    "Uniform",
    "columns",
    "list_sweeps",
    "load_sweep",
    "phase_edges",
    "run_chunk",
    "run_parameters",
    "run_scenario",
    "run_sweep",
    "windows",
]
