"""Running a chunk of a sweep's runs: ``run_chunk(spec, runs) -> pyarrow.Table``, one row
per ``(run, controller)``, every run of the chunk simulated at once per controller
(:func:`ftcarm.sim.simulator.simulate_batch`), and the table's columns (docs/sweeps.md)."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

from ftcarm.analysis.sweep_spec import SweepSpec, phase_edges, run_parameters, run_scenario, windows
from ftcarm.components.metrics import METRICS, Phase, after_onsets, window_metrics
from ftcarm.components.metrics import column_name as metric_column
from ftcarm.sim.result import SimResult
from ftcarm.sim.simulator import simulate_batch


def status_of(result: SimResult) -> str:
    """``"ok"``, ``"diverged"`` or ``"non-finite state"``."""
    return result.status


SWEEP_METRICS = tuple(m.key for m in METRICS if m.key != "rmse_deg")
"""The per-joint metrics of a whole run in a sweep's table, besides its RMSE (which has
columns of its own, per phase too; :data:`ftcarm.components.metrics.METRICS`; ``saturated`` is 0
without torque limits)."""

AFTER_FAULT = ("peak_error_deg", "recovery_s")
"""The metrics of each phase after the first (from a fault kind's onset to the next's)."""


def rmse_stems(n_phases: int) -> list[str]:
    """The stems of the RMSE columns (the joint number follows): the whole run's, then each
    phase's."""
    return ["rmse_deg_j", *(f"rmse_deg_phase{p + 1}_j" for p in range(n_phases))]


def metric_stems(n_phases: int) -> list[str]:
    """The stems of the other per-joint metric columns: :data:`SWEEP_METRICS`, then
    :data:`AFTER_FAULT` of each phase after the first. :func:`columns` and the rows
    (:func:`run_chunk`) both name their columns from these, so they cannot differ."""
    stems = [f"{metric_column(k)}_j" for k in SWEEP_METRICS]
    return stems + [after_stem(k, p) for k in AFTER_FAULT for p in range(n_phases - 1)]


def after_stem(key: str, p: int) -> str:
    """The stem of metric ``key`` (:data:`AFTER_FAULT`) after the fault at phase ``p + 1``."""
    return f"{key}_fault{p + 1}_j"


def columns(spec: SweepSpec) -> list[tuple[str, str]]:
    """``(name, type)`` of every result column, in order (docs/sweeps.md)."""
    n, P = spec.n_joints, spec.n_phases
    from ftcarm.analysis.fault_draw import diagnosis_columns, draw_columns

    cols = [("run", "int64"), ("controller", "string")]
    cols += [(name, "float64") for name in spec.param_names]
    if spec.draw is not None:
        cols += draw_columns()
    cols += [("status", "string")]
    cols += [(f"{stem}{j + 1}", "float64") for stem in rmse_stems(P) for j in range(n)]
    cols += [(f"phase{p + 1}_t0", "float64") for p in range(P)]
    cols += [(f"{stem}{j + 1}", "float64") for stem in metric_stems(P) for j in range(n)]
    if spec.draw is not None and spec.draw.diagnose:
        cols += diagnosis_columns()
    cols += [("message", "string")]
    return cols


def schema(spec: SweepSpec) -> Any:
    import pyarrow as pa

    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string()}
    meta = {"ftcarm.sweep": spec.name, "ftcarm.spec_hash": spec.hash}
    return pa.schema([(name, types[t]) for name, t in columns(spec)], metadata=meta)


KERNEL_LOCK = threading.Lock()  # numba's workqueue layer forbids concurrent parallel calls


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
    with KERNEL_LOCK:
        results = {c: simulate_batch(scenarios, c) for c in spec.controllers}
    rows: dict[str, list[Any]] = {name: [] for name, _ in columns(spec)}
    n, P = spec.n_joints, spec.n_phases
    if spec.draw is not None:
        from ftcarm.analysis.fault_draw import diagnosis_row, draw, true_kind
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
            rmse = dict(zip(rmse_stems(P), [overall, *per_phase], strict=True))
            for p in range(P):
                rows[f"phase{p + 1}_t0"].append(edges[p])
            metrics = _run_metrics(res, phases, ok=status == "ok", n=n)
            for stem, values in [*rmse.items(), *metrics.items()]:
                for j in range(n):
                    rows[f"{stem}{j + 1}"].append(values[j])
            if spec.draw is not None and spec.draw.diagnose:
                from ftcarm.analysis.fault_draw import diagnose_logged

                diag = diagnose_logged(res, sc, spec.thresholds[c])
                for key, value in diagnosis_row(diag, diag is not None).items():
                    rows[key].append(value)
            rows["message"].append(res.message)
    return pa.table(rows, schema=schema(spec))


def _run_metrics(res: SimResult, phases: list[Phase | None], ok: bool, n: int) -> dict[str, Any]:
    """A run's :data:`SWEEP_METRICS` and, in each phase after the first (from a fault kind's
    onset to the next one's), its peak error and recovery time, by column stem
    (:func:`metric_stems`, in its order; the joint number follows); NaN for a failed run or
    an empty window, and for a recovery that did not happen."""
    stems = metric_stems(len(phases))
    if not ok:
        return {s: [np.nan] * n for s in stems}
    lim = res.torque_limit
    w = window_metrics(res.t, res.error, res.tau, np.full(n, np.inf) if lim is None else lim)
    out: dict[str, Any] = dict.fromkeys(stems)
    out.update({f"{metric_column(k)}_j": w[k] for k in SWEEP_METRICS})
    for p, ph in enumerate(phases[1:]):
        m = None if ph is None else ph.mask(res.t)
        if m is None or not m.any():
            out.update({after_stem(k, p): [np.nan] * n for k in AFTER_FAULT})
            continue
        (after,) = after_onsets(res.t[m], res.error[m], [float(res.t[m][0])])
        out[after_stem("peak_error_deg", p)] = after["peak_error_deg"]
        rec = after["recovery_s"]
        out[after_stem("recovery_s", p)] = [np.nan if r is None else r for r in rec]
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
