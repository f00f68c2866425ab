"""The detectors of a fault diagnosis (:mod:`ftcarm.analysis.diagnosis`) and their calibration.

**Detectors** on a residual ``x = r - μ`` (``μ``: its fault-free mean): a threshold with a
dwell (alarm at ``k`` when ``|x_i| > h_i`` at the ``m`` samples ``k-m+1 .. k``) and Page's
two-sided CUSUM on ``z = x / σ``. :func:`calibrate` sets ``μ, σ, h`` from fault-free runs at
a stated false-alarm rate (docs/diagnosis.md §Calibration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ftcarm.analysis.diagnosis_residuals import Array, Settings, residuals, sample_time

DETECTORS = ("threshold", "cusum")
SECONDS_PER_HOUR = 3600.0


def dwell_alarm(x: Array, h: Array, dwell: int) -> NDArray[np.bool_]:
    """(N, n): True at k when ``|x_i| > h_i`` at each of the samples ``k-m+1 .. k``."""
    over = np.abs(np.asarray(x, dtype=float)) > np.asarray(h, dtype=float)
    c = np.cumsum(over, axis=0)
    window = c.copy()
    window[dwell:] -= c[:-dwell]
    return window >= dwell


@njit(cache=True)
def _cusum_kernel(z, drift, h, reset, gp, gn, alarm):  # pragma: no cover - compiled
    N, n = z.shape
    for j in range(n):
        p = 0.0
        m = 0.0
        for k in range(N):
            p = max(0.0, p + z[k, j] - drift)
            m = max(0.0, m - z[k, j] - drift)
            gp[k, j] = p
            gn[k, j] = m
            if p > h[j] or m > h[j]:
                alarm[k, j] = True
                if reset:
                    p = 0.0
                    m = 0.0


def cusum(
    z: Array, drift: float, h: Array | float = np.inf, reset: bool = False
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Page's two-sided CUSUM on ``z`` (N, n), per column, from ``g_{-1} = 0``::

        g⁺_k = max(0, g⁺_{k-1} + z_k - κ),   g⁻_k = max(0, g⁻_{k-1} - z_k - κ)

    alarm at k when ``g⁺_k > h`` or ``g⁻_k > h``; ``reset``: both restart from 0 after an
    alarm (for counting alarms; the logged ``g_k`` is the value that crossed, the next one
    starts from 0). Returns ``(g⁺, g⁻, alarm)``.
    """
    z = np.ascontiguousarray(z, dtype=float)
    if z.ndim == 1:
        z = z[:, None]
    N, n = z.shape
    hh = np.broadcast_to(np.asarray(h, dtype=float), (n,)).copy()
    gp, gn = np.zeros((N, n)), np.zeros((N, n))
    alarm = np.zeros((N, n), dtype=np.bool_)
    _cusum_kernel(z, float(drift), hh, bool(reset), gp, gn, alarm)
    return gp, gn, alarm


def first_alarms(alarm: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per column, the index of the first True; -1 where there is none."""
    alarm = np.asarray(alarm, dtype=bool)
    idx = np.argmax(alarm, axis=0).astype(np.int64)
    idx[~alarm.any(axis=0)] = -1
    return idx


def isolate(first: NDArray[np.int64], window: int) -> tuple[int, ...]:
    """The isolated joints (0-based): those whose first alarm (``first``, -1: none) comes
    at most ``window`` samples after the earliest one; () if none alarms."""
    first = np.asarray(first)
    if not np.any(first >= 0):
        return ()
    k = int(first[first >= 0].min())
    return tuple(int(j) for j in np.flatnonzero((first >= 0) & (first <= k + window)))


def episodes(alarm: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per column, the number of alarm episodes (rising edges; a True first sample counts)."""
    a = np.asarray(alarm, dtype=bool)
    if a.ndim == 1:
        a = a[:, None]
    rising = a.copy()
    rising[1:] &= ~a[:-1]
    return rising.sum(axis=0)


# ----------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class ResidualThresholds:
    """What :func:`calibrate` sets for one residual, per joint (tuples of n).

    ``offset`` μ and ``scale`` σ (N·m, σ ≥ ``sigma_floor``); ``threshold`` h (N·m) of the
    dwell detector on ``|r - μ|``; ``cusum_threshold`` (in σ) of the CUSUM on
    ``(r - μ) / σ``. ``alarms``: each detector's alarm count per joint on the calibration
    runs at these thresholds; ``allowed``: the count the target rate allows there
    (``floor(rate / n × hours)``); ``resolved``: whether that is at least 1 (else the
    thresholds are ``margin`` × the smallest with no alarm: the runs cannot show the rate).
    """

    offset: tuple[float, ...]
    scale: tuple[float, ...]
    threshold: tuple[float, ...]
    cusum_threshold: tuple[float, ...]
    alarms: dict[str, tuple[int, ...]]
    allowed: int
    resolved: bool

    def as_dict(self) -> dict[str, Any]:
        return {
            "offset": list(self.offset),
            "scale": list(self.scale),
            "threshold": list(self.threshold),
            "cusum_threshold": list(self.cusum_threshold),
            "alarms_on_calibration": {k: list(v) for k, v in self.alarms.items()},
            "alarms_allowed_per_joint": self.allowed,
            "rate_resolved": self.resolved,
        }


@dataclass(frozen=True)
class Thresholds:
    """Per residual name, its :class:`ResidualThresholds`; how they were set."""

    residuals: dict[str, ResidualThresholds]
    false_alarms_per_hour: float  # the target for a whole run (any joint); λ/n per joint
    calibration_hours: float  # armed time of the calibration runs
    runs: int
    settings: Settings = field(default_factory=Settings)

    def as_dict(self) -> dict[str, Any]:
        return {"false_alarms_per_hour": self.false_alarms_per_hour,
                "calibration_hours": self.calibration_hours, "calibration_runs": self.runs,
                "residuals": {k: v.as_dict() for k, v in self.residuals.items()}}  # fmt: skip


def dwell_statistic(x: Array, dwell: int) -> Array:
    """min of |x| over the samples ``k-m+1 .. k``, for k ≥ m - 1 (the dwell detector's
    statistic: it alarms where this exceeds h)."""
    a = np.abs(np.asarray(x, dtype=float))
    if a.shape[0] < dwell:
        return np.empty(0)
    return np.lib.stride_tricks.sliding_window_view(a, dwell, axis=0).min(axis=-1)


def _count_above(stats: Sequence[Array], h: float) -> int:
    return int(sum(episodes(s > h)[0] for s in stats if s.size))


def _smallest_threshold(stats: Sequence[Array], allowed: int) -> tuple[float, bool]:
    """The smallest h with at most ``allowed`` episodes of ``stat > h`` over the runs
    (binary search over the statistic's values), and whether ``allowed`` was at least 1."""
    values = np.concatenate([s for s in stats if s.size]) if stats else np.empty(0)
    if values.size == 0:
        return 0.0, False
    top = float(values.max())
    if allowed < 1:
        return top, False
    cand = np.unique(values)
    lo, hi = 0, cand.size - 1  # count(cand[hi]) = 0 <= allowed
    while lo < hi:
        mid = (lo + hi) // 2
        if _count_above(stats, float(cand[mid])) <= allowed:
            hi = mid
        else:
            lo = mid + 1
    return float(cand[lo]), True


def _smallest_cusum(z_runs: Sequence[Array], drift: float, allowed: int) -> tuple[float, bool]:
    """As :func:`_smallest_threshold` for the CUSUM (restarted after each alarm): bisection
    on h between 0 and the largest statistic of the runs (no alarm there)."""
    tops = []
    for z in z_runs:
        if z.size:
            gp, gn, _ = cusum(z, drift)
            tops.append(max(gp.max(), gn.max()))
    top = float(max(tops, default=0.0))
    if allowed < 1 or top == 0.0:
        return top, False

    def count(h: float) -> int:
        return int(sum(cusum(z, drift, h, reset=True)[2].sum() for z in z_runs if z.size))

    lo, hi = 0.0, top
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if count(mid) <= allowed:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-6 * top:
            break
    return hi, True


def calibrate_residual(
    runs: Sequence[Array], ts: float, false_alarms_per_hour: float,
    settings: Settings | None = None,
) -> ResidualThresholds:  # fmt: skip
    """Thresholds for one residual from its fault-free runs (each (N, n), the warm-up
    already dropped): the rule of docs/diagnosis.md §Calibration.

    Per joint: ``μ`` the mean and ``σ`` the standard deviation over every sample (σ at
    least ``sigma_floor``). The target λ per hour for a run (any joint) is λ/n per joint
    (so n joints together stay within λ); over the runs' ``H`` hours that allows
    ``A = floor(λ H / n)`` alarms per joint. If ``A ≥ 1``: ``h`` is the smallest threshold
    with at most A alarm episodes on the runs (the dwell detector), and the CUSUM's the
    smallest with at most A alarms (restarting after each). If ``A = 0`` (the runs are too
    short to show the rate, e.g. one 30 s run at 1/h): ``margin`` × the smallest threshold
    with no alarm. Then the floors (``threshold_floor``, ``cusum_floor``).
    """
    s = settings or Settings()
    runs = [np.asarray(r, dtype=float) for r in runs if np.asarray(r).shape[0]]
    if not runs:
        raise ValueError("calibration needs at least one fault-free run with samples")
    n = runs[0].shape[1]
    allx = np.concatenate(runs, axis=0)
    mu = allx.mean(axis=0)
    sigma = np.maximum(allx.std(axis=0), s.sigma_floor)
    hours = allx.shape[0] * ts / SECONDS_PER_HOUR
    allowed = math.floor(false_alarms_per_hour / n * hours + 1e-9)
    h = np.empty(n)
    hc = np.empty(n)
    resolved = True
    for j in range(n):
        stats = [dwell_statistic(r[:, j] - mu[j], s.dwell) for r in runs]
        hj, ok = _smallest_threshold(stats, allowed)
        h[j] = max(hj if ok else s.margin * hj, s.threshold_floor)
        z_runs = [((r[:, j] - mu[j]) / sigma[j])[:, None] for r in runs]
        cj, ok2 = _smallest_cusum(z_runs, s.cusum_drift, allowed)
        hc[j] = max(cj if ok2 else s.margin * cj, s.cusum_floor)
        resolved &= ok and ok2
    thr_count = sum(episodes(dwell_alarm(r - mu, h, s.dwell)) for r in runs)
    cus_count = sum(cusum((r - mu) / sigma, s.cusum_drift, hc, reset=True)[2].sum(axis=0)
                    for r in runs)  # fmt: skip
    alarms = {"threshold": tuple(int(c) for c in thr_count),
              "cusum": tuple(int(c) for c in cus_count)}  # fmt: skip
    return ResidualThresholds(as_floats(mu), as_floats(sigma), as_floats(h), as_floats(hc), alarms,
                              allowed, bool(resolved))  # fmt: skip


def as_floats(a: Any) -> tuple[float, ...]:
    """``a`` as a tuple of Python floats (the frozen records, JSON)."""
    return tuple(float(x) for x in np.asarray(a, dtype=float))


def first_armed(t: Array, settings: Settings) -> int:
    """The first sample at which the detectors are armed: ``settings.warmup`` in (or
    ``len(t)``, never)."""
    ts = sample_time(t)
    return min(math.ceil(settings.warmup / ts - 1e-9), len(t))


def calibrate(
    results: Sequence[Any], arm: Any, false_alarms_per_hour: float = 1.0,
    settings: Settings | None = None,
) -> Thresholds:  # fmt: skip
    """Thresholds per residual from fault-free runs (:class:`~ftcarm.sim.result.SimResult`
    or anything with ``t, q, dq, tau, signals``) on the nominal ``arm``.

    ``false_alarms_per_hour``: the target rate λ for one run (any joint, one detector).
    The samples before ``settings.warmup`` are left out, as the detectors are not armed
    there. A residual is calibrated if every run has it (``"d_hat"``: a D̂ not all zero).
    The rule: :func:`calibrate_residual`.
    """
    s = settings or Settings()
    if false_alarms_per_hour <= 0:
        raise ValueError(f"false_alarms_per_hour must be > 0, got {false_alarms_per_hour}")
    results = list(results)
    if not results:
        raise ValueError("calibration needs at least one fault-free run")
    per: dict[str, list[Array]] = {}
    counts: dict[str, int] = {}
    ts = sample_time(results[0].t)
    armed_samples = 0
    for res in results:
        if abs(sample_time(res.t) - ts) > 1e-12 * max(1.0, ts):
            raise ValueError("calibration runs must share one sample time")
        k0 = first_armed(res.t, s)
        armed_samples += len(res.t) - k0
        found = residuals(arm, res.t, res.q, res.dq, res.tau, res.d_hat, s)
        for name, r in found.items():
            per.setdefault(name, []).append(r.values[k0:])
            counts[name] = counts.get(name, 0) + 1
    out = {
        name: calibrate_residual(runs, ts, false_alarms_per_hour, s)
        for name, runs in per.items()
        if counts[name] == len(results)
    }
    hours = armed_samples * ts / SECONDS_PER_HOUR
    return Thresholds(out, float(false_alarms_per_hour), hours, len(results), s)
