"""Fault diagnosis from a run's logs: residuals, detectors, calibration, isolation, class.

Everything here is computed from what an online monitor at the controller's sample rate
has: the samples ``t_k = k Ts`` of ``q, q̇``, the commanded torque ``τ`` (held over
``[t_k, t_k + Ts)``) and the controller's own estimate ``D̂`` where it has one, on the
nominal arm. Every quantity at ``t_k`` uses samples ``≤ k`` only. The ground truth of a
simulated run (``d``, ``fault_active``) is read by :func:`diagnose` for one thing only:
the evaluation it reports beside the detections (delays, the true joints). The formulas,
rules and measured numbers are in docs/diagnosis.md.

**Residuals** (each estimates the lumped uncertainty ``d`` of eq. (2),
``M q̈ + C q̇ + G = τ - d``, with the sign of the paper's ``D̂``):

- ``"d_hat"``: the controller's ``D̂`` (``signals["d_hat"]``) where it is not all zero;
- ``"momentum"``: a generalized-momentum observer (De Luca & Mattone 2003) on the nominal
  arm, :func:`momentum_residual`.

**Detectors** on a residual ``x = r - μ`` (``μ``: its fault-free mean): a threshold with a
dwell (alarm at ``k`` when ``|x_i| > h_i`` at the ``m`` samples ``k-m+1 .. k``) and Page's
two-sided CUSUM on ``z = x / σ``. :func:`calibrate` sets ``μ, σ, h`` from fault-free runs at
a stated false-alarm rate. A detector has two stages: the first detection, then (re-armed
on the residual's deviation from the signature fitted after it) a change of signature,
such as a second fault.

``monitor(arm, t, q, dq, tau, d_hat, thresholds)`` does all of this from the logs alone;
``diagnose(result, scenario, thresholds)`` calls it and adds the evaluation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .specs import DIAGNOSIS_CLASSES

Array = NDArray[np.float64]

RESIDUALS = ("momentum", "d_hat")
DETECTORS = ("threshold", "cusum")
CLASSES = DIAGNOSIS_CLASSES  # the signatures fitted; a fault kind names its own (ftcarm.specs)
SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class Settings:
    """Every constant of the diagnosis, with its unit (docs/diagnosis.md)."""

    observer_gain: float = 20.0  # K_O, 1/s: the momentum observer's bandwidth (50 ms lag)
    warmup: float = 0.25  # s: detectors armed from here on (5 observer time constants)
    dwell: int = 5  # samples: the threshold detector's dwell m
    cusum_drift: float = 0.5  # κ, in σ: the CUSUM's allowance (optimal for a 1 σ shift)
    isolation_window: float = 0.2  # s: joints alarming this soon after the first one
    fit_window: float = 6.0  # s: the signature fit after a detection, then re-armed
    margin: float = 1.5  # threshold multiplier where the calibration runs cannot show the rate
    sigma_floor: float = 0.02  # N·m: smallest σ of a residual (a noise-free one has ~0)
    threshold_floor: float = 0.1  # N·m: smallest h of the threshold detector
    cusum_floor: float = 5.0  # in σ: smallest CUSUM threshold
    class_min_r2: float = 0.8  # a class is claimed only with an R² at least this
    class_margin: float = 0.02  # a runner-up within this R² makes the guess ambiguous
    model_tolerance: float = 0.15  # stage 2 ignores deviations below this share of the residual
    psi_grid: tuple[float, ...] = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)  # rad/s

    def as_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["psi_grid"] = list(self.psi_grid)
        return out


# ----------------------------------------------------------------------------- residuals


def observer_pole(gain: float, ts: float) -> float:
    """``a = exp(-K_O Ts)``: the discrete pole of the observer (exact for a held input)."""
    return math.exp(-gain * ts)


def lowpass(u: Array, pole: float) -> Array:
    """``y_0 = 0``, ``y_{k+1} = a y_k + (1 - a) u_k``: u (N-1, ...) per interval -> y (N, ...).

    The continuous ``ẏ = K_O (u - y)`` sampled exactly for a ``u`` held over each
    interval (``a = exp(-K_O Ts)``); ``y_{k+1}`` uses ``u_0 .. u_k`` only.
    """
    u = np.asarray(u, dtype=float)
    flat = np.ascontiguousarray(u.reshape(u.shape[0], -1))
    y = np.zeros((u.shape[0] + 1, flat.shape[1]))
    _lowpass_kernel(flat, float(pole), y)
    return y.reshape((u.shape[0] + 1, *u.shape[1:]))


@njit(cache=True)
def _lowpass_kernel(u, a, y):  # pragma: no cover - compiled
    for k in range(u.shape[0]):
        for j in range(u.shape[1]):
            y[k + 1, j] = a * y[k, j] + (1.0 - a) * u[k, j]


def interval_disturbance(arm: Any, q: Array, dq: Array, tau: Array, ts: float) -> Array:
    """``d̄_k``, the mean of d over ``[t_k, t_k+1)`` by the momentum balance, (N-1, n).

    With ``p = M(q) q̇`` and ``Ṁ = C + Cᵀ`` (the Christoffel C), eq. (2) gives
    ``ṗ = τ + Cᵀ q̇ - G - d``; over one interval, with τ held,
    ``p_{k+1} - p_k = Ts τ_k + ∫ β dt - ∫ d dt`` where ``β = Cᵀ(q, q̇) q̇ - G(q)``, so
    ``d̄_k = τ_k + β̄_k - (p_{k+1} - p_k) / Ts``. The one approximation is β's mean ``β̄_k``:
    the trapezoid rule ``(β_k + β_{k+1}) / 2`` less ``Cᵀ(q̄, Δq̇) Δq̇ / 6``
    (``q̄ = (q_k + q_{k+1}) / 2``, ``Δq̇ = q̇_{k+1} - q̇_k``), exact for a quadratic form of a
    velocity linear in time (the held τ keeps q̈ nearly constant over an interval). The
    correction matters under a switching torque: smc's ±80 N·m per sample left 0.36 N·m
    of trapezoid bias on joints 2-3 before a fault, 0.03 N·m with it. Vectorised over the
    samples (batched M, C, G).
    """
    q, dq, tau = (np.asarray(x, dtype=float) for x in (q, dq, tau))
    M = arm.mass_matrix(q)
    C = arm.coriolis_matrix(q, dq)
    p = np.einsum("kij,kj->ki", M, dq)
    beta = np.einsum("kji,kj->ki", C, dq) - arm.gravity(q)
    dv = np.ascontiguousarray(np.diff(dq, axis=0))
    qm = np.ascontiguousarray(0.5 * (q[:-1] + q[1:]))
    curvature = np.einsum("kji,kj->ki", arm.coriolis_matrix(qm, dv), dv) / 6.0
    return tau[:-1] + 0.5 * (beta[:-1] + beta[1:]) - curvature - np.diff(p, axis=0) / ts


def momentum_residual(
    arm: Any, q: Array, dq: Array, tau: Array, ts: float, gain: float = 20.0
) -> Array:
    """The generalized-momentum residual r (N, n), N·m, an estimate of d.

    ``r_0 = 0``, ``r_{k+1} = a r_k + (1 - a) d̄_k`` with ``a = exp(-K_O Ts)`` and ``d̄_k``
    of :func:`interval_disturbance`. This is De Luca's observer
    ``r = K_O (∫ (τ + Cᵀq̇ - G - r) dt - (p - p_0))``, i.e. ``ṙ = K_O (d - r)``, sampled
    exactly for a d held over each interval: a constant d from ``t_0`` gives
    ``r(t_k) = d (1 - exp(-K_O (t_k - t_0)))`` at the samples. Forward Euler
    (``a = 1 - K_O Ts``) is the same with 0.2 for 0.181 at K_O = 20/s, Ts = 0.01 s, and
    unstable beyond K_O Ts = 2. ``r_k`` uses samples ``≤ k``.
    """
    return lowpass(interval_disturbance(arm, q, dq, tau, ts), observer_pole(gain, ts))


@dataclass(frozen=True)
class Residual:
    """One residual of a run: ``values`` (N, n) in N·m, estimating d.

    ``pole``: the momentum observer's discrete pole, with which the signature regressors
    are filtered too (the residual is d̄ low-passed); None for ``D̂``, whose dynamics are the
    controller's own and unknown here (regressors are compared sample by sample).
    """

    name: str
    values: Array
    pole: float | None = None


def residuals(
    arm: Any, t: Array, q: Array, dq: Array, tau: Array, d_hat: Array | None,
    settings: Settings | None = None,
) -> dict[str, Residual]:  # fmt: skip
    """The residuals of one run's logs: ``"momentum"`` always, ``"d_hat"`` when given and
    not all zero (smc and smc_bl log a zero D̂: no residual of their own)."""
    s = settings or Settings()
    ts = _sample_time(t)
    out = {"momentum": Residual("momentum", momentum_residual(arm, q, dq, tau, ts,
                                s.observer_gain), observer_pole(s.observer_gain, ts))}  # fmt: skip
    if d_hat is not None and np.any(np.nan_to_num(np.asarray(d_hat, dtype=float)) != 0.0):
        out["d_hat"] = Residual("d_hat", np.asarray(d_hat, dtype=float), None)
    return out


def _sample_time(t: Array) -> float:
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError("a diagnosis needs at least two samples")
    return float(t[1] - t[0])


# ----------------------------------------------------------------------------- detectors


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


def _runmin(x: Array, dwell: int) -> Array:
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
        stats = [_runmin(r[:, j] - mu[j], s.dwell) for r in runs]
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
    return ResidualThresholds(_floats(mu), _floats(sigma), _floats(h), _floats(hc), alarms,
                              allowed, bool(resolved))  # fmt: skip


def _floats(a: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in np.asarray(a, dtype=float))


def _armed_from(t: Array, settings: Settings) -> int:
    ts = _sample_time(t)
    return min(math.ceil(settings.warmup / ts - 1e-9), len(t))


def calibrate(
    results: Sequence[Any], arm: Any, false_alarms_per_hour: float = 1.0,
    settings: Settings | None = None,
) -> Thresholds:  # fmt: skip
    """Thresholds per residual from fault-free runs (:class:`~ftcarm.result.SimResult`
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
    ts = _sample_time(results[0].t)
    armed_samples = 0
    for res in results:
        if abs(_sample_time(res.t) - ts) > 1e-12 * max(1.0, ts):
            raise ValueError("calibration runs must share one sample time")
        k0 = _armed_from(res.t, s)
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


# ----------------------------------------------------------------------------- signatures


@dataclass(frozen=True)
class SignatureFit:
    """The three signature regressions of one joint over one window (docs/diagnosis.md).

    ``r2``: uncentred R² = 1 - |e - ê|² / |e|² of each class's least-squares fit;
    ``params``: friction ``b, c, psi`` (b, c ≥ 0), efficiency ``kappa`` (≥ 0) and
    ``alpha = 1 / (1 + kappa)``, bias ``bias``; ``guess``: the best class, or the classes
    within ``class_margin`` of the best joined by ``"|"`` (in :data:`CLASSES` order:
    ambiguous), ``"unknown"`` if the best R² is below ``class_min_r2``.
    """

    joint: int
    r2: dict[str, float]
    params: dict[str, float]
    guess: str

    @property
    def best(self) -> str:
        return max(CLASSES, key=lambda c: self.r2[c])

    def as_dict(self) -> dict[str, Any]:
        return {"joint": self.joint + 1, "class": self.guess, "r2": dict(self.r2),
                "params": dict(self.params)}  # fmt: skip


def _regressor(x: Array, pole: float | None, held: bool) -> Array:
    """A signature regressor as the residual sees it: for the momentum residual (a pole),
    its interval mean (the held τ as is, a function of q̇ by the trapezoid rule), low-passed
    like d̄; for D̂ (None) the samples as they are."""
    x = np.asarray(x, dtype=float)
    if pole is None:
        return x
    u = x[:-1] if held else 0.5 * (x[:-1] + x[1:])
    return lowpass(u, pole)


def _nnls2(X: Array, y: Array) -> tuple[Array, float]:
    """min |X θ - y|² over θ ≥ 0 for two columns, by the KKT cases: the unconstrained
    solution if it is ≥ 0, else the better of the one-column fits (each clipped at 0).
    Returns (θ, the residual sum of squares)."""
    G = X.T @ X
    g = X.T @ y
    yy = float(y @ y)
    best = (np.zeros(2), yy)
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    if det > 1e-12 * max(G[0, 0] * G[1, 1], 1e-300):
        th = np.array([G[1, 1] * g[0] - G[0, 1] * g[1], G[0, 0] * g[1] - G[1, 0] * g[0]]) / det
        if np.all(th >= 0):
            return th, max(0.0, yy - float(th @ g))
    for i in range(2):
        if G[i, i] > 0 and g[i] > 0:
            th = np.zeros(2)
            th[i] = g[i] / G[i, i]
            sse = max(0.0, yy - th[i] * g[i])
            if sse < best[1]:
                best = (th, sse)
    return best


def _friction_columns(dq: Array, psi: float, pole: float | None) -> Array:
    return _regressor(np.column_stack([dq, np.tanh(dq / psi)]), pole, held=False)


def fit_signatures(
    e: Array, dq: Array, tau: Array, window: slice, pole: float | None,
    settings: Settings | None = None, joint: int = 0,
) -> SignatureFit:  # fmt: skip
    """Fit the friction, efficiency and bias signatures to ``e`` (N,) over ``window``.

    With ``e`` the residual (or its deviation from an earlier fit), per joint:

    - friction: ``e ≈ b q̇ + c tanh(q̇ / ψ)``, b, c ≥ 0 (non-negative least squares), ψ the
      best of ``psi_grid``;
    - efficiency: ``e ≈ κ (τ - e)``, κ ≥ 0: a loss ``α τ`` gives ``d = (1 - α) τ``, i.e.
      ``κ = (1 - α)/α`` times the torque the motion takes (τ less the residual);
      fitting ``e ≈ β τ`` instead would fit anything the controller compensates
      (then τ ≈ e, β ≈ 1);
    - bias: ``e ≈ constant``.
    """
    s = settings or Settings()
    stop = window.indices(len(e))[
        1
    ]  # the regressors are causal: the samples up to the window's end
    dq = np.asarray(dq, dtype=float)[:stop]
    tau = np.asarray(tau, dtype=float)[:stop]
    y = np.asarray(e, dtype=float)[:stop][window]
    yy = float(y @ y)
    r2: dict[str, float] = {}
    params: dict[str, float] = {}
    if yy == 0.0 or y.size < 3:
        return SignatureFit(joint, dict.fromkeys(CLASSES, 0.0), {}, "unknown")
    best = (-np.inf, 0.0, 0.0, 0.0)
    for psi in s.psi_grid:
        X = _friction_columns(dq, psi, pole)[window]
        th, sse = _nnls2(X, y)
        v = 1.0 - sse / yy
        if v > best[0]:
            best = (v, float(th[0]), float(th[1]), float(psi))
    r2["friction"] = float(best[0])
    params.update(b=best[1], c=best[2], psi=best[3])
    w = _regressor(tau, pole, held=True)[window] - y
    ww = float(w @ w)
    kappa = max(0.0, float(w @ y) / ww) if ww > 0 else 0.0
    res = y - kappa * w
    r2["efficiency"] = float(1.0 - (res @ res) / yy)
    params.update(kappa=kappa, alpha=1.0 / (1.0 + kappa))
    m = float(y.mean())
    r2["bias"] = float(m * m * y.size / yy)  # 1 - |y - m|² / |y|²
    params["bias"] = m
    top = max(r2.values())
    if top < s.class_min_r2:
        guess = "unknown"
    else:  # the best and every class within class_margin of it, in CLASSES order
        guess = "|".join(c for c in CLASSES if r2[c] >= top - s.class_margin)
    return SignatureFit(joint, r2, params, guess)


def predict(
    fit: SignatureFit, dq: Array, tau: Array, pole: float | None, cls: str | None = None
) -> Array:
    """Class ``cls``'s fitted signature (default the best) over the whole run (N,), as the
    residual sees it."""
    p = fit.params
    if not p:
        return np.zeros(len(dq))
    cls = cls or fit.best
    if cls == "friction":
        return _friction_columns(dq, p["psi"], pole) @ np.array([p["b"], p["c"]])
    if cls == "efficiency":  # e = κ (τ - e)  =>  e = κ / (1 + κ) τ
        return p["kappa"] / (1.0 + p["kappa"]) * _regressor(tau, pole, held=True)
    return np.full(len(dq), p["bias"])


def overall_class(fits: Sequence[SignatureFit]) -> str:
    """The guess most of the isolated joints make; a tie: the classes of the tied guesses
    joined by '|' ("unknown" only if every tied guess is)."""
    if not fits:
        return "unknown"
    votes: dict[str, int] = {}
    for f in fits:
        votes[f.guess] = votes.get(f.guess, 0) + 1
    top = max(votes.values())
    tied = {c for g, v in votes.items() if v == top for c in g.split("|")}
    named = [c for c in CLASSES if c in tied]
    return "|".join(named) if named else "unknown"


# ----------------------------------------------------------------------------- monitoring


@dataclass(frozen=True)
class Detection:
    """One stage of one detector on one residual, from the logs alone.

    ``stage`` 1 is the first detection; stage 2 the first alarm of the detector re-armed,
    after stage 1's fit window, on the residual's deviation from the signature fitted
    there. ``k`` and ``time``: the first alarm (any joint; -1 and None if none);
    ``joints``: the isolated joints (0-based), those alarming within
    ``isolation_window`` of it; ``joint_times``: each joint's first alarm in the stage (None:
    none); ``fits``: the signature fits on the isolated joints over ``fit_window``
    (seconds), which starts at the detection; ``fault_class``: their majority guess;
    ``thresholds``: the stage's per joint (N·m for the threshold detector, σ units for the
    CUSUM; inf: not armed); ``armed_joints``: stage 2's re-armed joints (None: all).
    """

    stage: int
    armed_from: float
    k: int = -1
    time: float | None = None
    joints: tuple[int, ...] = ()
    joint_times: tuple[float | None, ...] = ()
    fits: tuple[SignatureFit, ...] = ()
    fault_class: str | None = None
    fit_window: tuple[float, float] | None = None
    thresholds: tuple[float, ...] = ()  # this stage's thresholds per joint (N·m or σ)
    armed_joints: tuple[int, ...] | None = None  # stage 2: the joints re-armed (None: all)

    @property
    def detected(self) -> bool:
        return self.k >= 0

    def as_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "detected": self.detected, "time": self.time,
                "armed_from": self.armed_from, "joints": [j + 1 for j in self.joints],
                "joint_times": list(self.joint_times), "class": self.fault_class,
                "fit_window": None if self.fit_window is None else list(self.fit_window),
                "fits": [f.as_dict() for f in self.fits],
                "thresholds": [None if math.isinf(h) else h for h in self.thresholds],
                "armed_joints": None if self.armed_joints is None else
                [j + 1 for j in self.armed_joints]}  # fmt: skip


def _stage(
    stat_alarm: NDArray[np.bool_], k0: int, t: Array, e: Array, dq: Array, tau: Array,
    pole: float | None, s: Settings, stage: int, thresholds: Array,
) -> Detection:  # fmt: skip
    """The detection of ``stat_alarm`` (N, n; armed from ``k0``), its isolation and class."""
    N, n = e.shape
    ts = _sample_time(t)
    alarm = stat_alarm.copy()
    alarm[:k0] = False
    first = first_alarms(alarm)
    armed = float(t[k0]) if k0 < N else float("inf")
    if not np.any(first >= 0):
        return Detection(stage, armed, thresholds=_floats(thresholds))
    k = int(first[first >= 0].min())
    joints = isolate(first, round(s.isolation_window / ts))
    times = tuple(float(t[first[j]]) if first[j] >= 0 else None for j in range(n))
    k_end = min(N, k + round(s.fit_window / ts))
    window = slice(k, k_end)
    fits = tuple(fit_signatures(e[:, j], dq[:, j], tau[:, j], window, pole, s, j) for j in joints)
    return Detection(stage, armed, k, float(t[k]), joints, times, fits, overall_class(fits),
                     (float(t[k]), float(t[k_end - 1])), _floats(thresholds))  # fmt: skip


def _detector_alarm(
    kind: str, x: Array, h: Array, sigma: Array, s: Settings, k0: int
) -> NDArray[np.bool_]:
    """The alarm samples of detector ``kind`` on ``x`` (the CUSUM starts at ``k0``)."""
    if kind == "threshold":
        return dwell_alarm(x, h, s.dwell)
    alarm = np.zeros(x.shape, dtype=bool)
    if k0 < x.shape[0]:
        alarm[k0:] = cusum(x[k0:] / sigma, s.cusum_drift, h)[2]
    return alarm


def _rearmed(
    kind: str, first: Detection, x: Array, t: Array, dq: Array, tau: Array,
    pole: float | None, s: Settings,
) -> Detection | None:  # fmt: skip
    """Stage 2: from the end of stage 1's fit window, the detector on the deviation ``e`` of
    the residual from the signature fitted over that window, per joint, on the joints whose
    fit explains the window (best R² at least ``class_min_r2``; the others are not
    re-armed: their deviation would be the residual's own unexplained motion).

    Thresholds from ``e`` over the window by the zero-alarm × margin rule, and at least the
    tolerance ``ε = model_tolerance`` × the residual's RMS over the window: the threshold
    ``h ≥ ε``; for the CUSUM ``σ ≥ ε / κ``, so that a deviation within ε never accumulates.
    """
    N, n = x.shape
    ts = _sample_time(t)
    k_fit = min(N, first.k + round(s.fit_window / ts))
    if not first.detected or k_fit >= N or k_fit - first.k < s.dwell + 2:
        return None
    window = slice(first.k, k_fit)
    e = np.empty_like(x)
    armed = np.zeros(n, dtype=bool)
    for j in range(n):
        fit = fit_signatures(x[:, j], dq[:, j], tau[:, j], window, pole, s, j)
        armed[j] = max(fit.r2.values()) >= s.class_min_r2
        e[:, j] = x[:, j] - predict(fit, dq[:, j], tau[:, j], pole)
    ew = e[window]
    level = s.model_tolerance * np.sqrt(np.mean(x[window] ** 2, axis=0))
    if kind == "threshold":
        sigma = np.ones(n)
        h0 = np.array([_runmin(ew[:, j], s.dwell).max() for j in range(n)])
        h = np.maximum(np.maximum(s.margin * h0, level), s.threshold_floor)
    else:
        rms = np.sqrt(np.mean(ew**2, axis=0))
        sigma = np.maximum(np.maximum(rms, level / s.cusum_drift), s.sigma_floor)
        gp, gn, _ = cusum(ew / sigma, s.cusum_drift)
        h = np.maximum(s.margin * np.maximum(gp.max(axis=0), gn.max(axis=0)), s.cusum_floor)
    h = np.where(armed, h, np.inf)
    alarm = _detector_alarm(kind, e, h, sigma, s, k_fit)
    det = _stage(alarm, k_fit, t, e, dq, tau, pole, s, 2, h)
    return dataclasses.replace(det, armed_joints=tuple(int(j) for j in np.flatnonzero(armed)))


def monitor(
    arm: Any, t: Array, q: Array, dq: Array, tau: Array, d_hat: Array | None,
    thresholds: Thresholds,
) -> dict[str, dict[str, list[Detection]]]:  # fmt: skip
    """Detections per residual and detector (``{"momentum": {"threshold": [stage 1,
    stage 2?], "cusum": [...]}, "d_hat": ...}``) from the logs alone: the samples ``t``,
    ``q``, ``dq``, the commanded ``tau`` and the controller's ``d_hat`` (None or all zero:
    no such residual), on the nominal ``arm``. Never sees a ground truth.

    Per residual calibrated in ``thresholds`` and found in the logs: ``x = r - μ``; each
    detector armed from ``warmup``; stage 1 its first alarm; stage 2 (if the run goes on
    past stage 1's fit window) the detector re-armed on the deviation from stage 1's fit
    (:func:`_rearmed`).
    """
    return _monitor(arm, t, q, dq, tau, d_hat, thresholds)[0]


def _monitor(
    arm: Any, t: Array, q: Array, dq: Array, tau: Array, d_hat: Array | None,
    thresholds: Thresholds,
) -> tuple[dict[str, dict[str, list[Detection]]], dict[str, Array]]:  # fmt: skip
    """:func:`monitor`'s detections and the residuals (N, n) they were made on."""
    s = thresholds.settings
    t = np.asarray(t, dtype=float)
    found = residuals(arm, t, q, dq, tau, d_hat, s)
    k0 = _armed_from(t, s)
    dq = np.asarray(dq, dtype=float)
    tau = np.asarray(tau, dtype=float)
    out: dict[str, dict[str, list[Detection]]] = {}
    values: dict[str, Array] = {}
    for name, cal in thresholds.residuals.items():
        if name not in found:
            continue
        r = found[name]
        values[name] = r.values
        x = r.values - np.asarray(cal.offset)
        sigma = np.asarray(cal.scale)
        per: dict[str, list[Detection]] = {}
        for kind in DETECTORS:
            h = np.asarray(cal.threshold if kind == "threshold" else cal.cusum_threshold)
            alarm = _detector_alarm(kind, x, h, sigma, s, k0)
            first = _stage(alarm, k0, t, x, dq, tau, r.pole, s, 1, h)
            stages = [first]
            second = _rearmed(kind, first, x, t, dq, tau, r.pole, s)
            if second is not None:
                stages.append(second)
            per[kind] = stages
        out[name] = per
    return out, values


# ----------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class Diagnosis:
    """:func:`diagnose`'s answer for one run: the detections of :func:`monitor` and, for a
    simulated run with a ground truth, their evaluation (per residual, detector and stage:
    the true onset matched, the fault instances turning on there, their joints, the delay,
    whether it was a false alarm and whether the isolated joints are the true ones)."""

    scenario: str
    controller: str
    detections: dict[str, dict[str, list[Detection]]]
    evaluation: dict[str, dict[str, list[dict[str, Any] | None]]]
    thresholds: Thresholds
    onsets: tuple[float, ...]
    residuals: dict[str, Array] = field(default_factory=dict, repr=False)  # (N, n) each

    def first(self, residual: str, detector: str) -> Detection:
        return self.detections[residual][detector][0]

    def as_dict(self) -> dict[str, Any]:
        res: dict[str, Any] = {}
        for name, per in self.detections.items():
            entry: dict[str, Any] = {"calibration": self.thresholds.residuals[name].as_dict()}
            for kind, stages in per.items():
                items = []
                for i, d in enumerate(stages):
                    item = d.as_dict()
                    item["evaluation"] = self.evaluation[name][kind][i]
                    items.append(item)
                entry[kind] = items
            res[name] = entry
        th = self.thresholds
        return {"controller": self.controller, "true_onsets": list(self.onsets),
                "false_alarms_per_hour": th.false_alarms_per_hour,
                "calibration_hours": th.calibration_hours, "calibration_runs": th.runs,
                "settings": th.settings.as_dict(), "residuals": res}  # fmt: skip


def _truth(result: Any, scenario: Any) -> tuple[list[float], list[tuple[list[str], set[int]]]]:
    """Ground truth for the evaluation only: the onsets (from ``fault_active``) and, per
    onset, the instances turning on there and the joints they act on (0-based)."""
    from .faults import kinds_present

    t = np.asarray(result.t, dtype=float)
    fa = getattr(result, "fault_active", None)
    if fa is None or np.size(fa) == 0:
        return [], []
    a = np.asarray(fa, dtype=bool)
    rising = a & ~np.vstack([np.zeros((1, a.shape[1]), dtype=bool), a[:-1]])
    n = np.asarray(result.q).shape[1]
    masks = []
    faults = list(getattr(scenario, "faults", ()))
    for kind in kinds_present(faults):  # the loop's instance order (faults.instance_names)
        masks += [set(np.flatnonzero(f.mask(n)).tolist()) for f in faults if f.kind == kind]
    names = list(result.fault_names)
    onsets, info = [], []
    for k in np.flatnonzero(rising.any(axis=1)):
        inst = np.flatnonzero(rising[k])
        joints: set[int] = set()
        for i in inst:
            joints |= masks[i] if i < len(masks) else set()
        onsets.append(float(t[k]))
        info.append(([names[i] if i < len(names) else str(i) for i in inst], joints))
    return onsets, info


def _evaluate(
    stages: Sequence[Detection], onsets: list[float], info: list[tuple[list[str], set[int]]]
) -> list[dict[str, Any] | None]:
    """Stage 1 against the first onset; stage 2 against the latest onset before it that
    is later than stage 1's (none: a false alarm of the re-armed detector)."""
    if not onsets:
        return [None if not d.detected else {"false_alarm": True, "onset": None, "delay": None}
                for d in stages]  # fmt: skip
    out: list[dict[str, Any] | None] = []
    matched = -1
    for d in stages:
        if not d.detected:
            out.append({"false_alarm": False, "missed": True, "onset": None, "delay": None})
            continue
        i = max((i for i, t0 in enumerate(onsets) if t0 <= d.time + 1e-9), default=-1)
        if d.stage == 1:
            i = 0 if i >= 0 else -1
        if i < 0 or i <= matched:
            out.append({"false_alarm": True, "missed": False, "onset": None, "delay": None})
            continue
        matched = i
        names, joints = info[i]
        out.append({"false_alarm": False, "missed": False, "onset": onsets[i],
                    "faults": names, "delay": d.time - onsets[i],
                    "true_joints": sorted(j + 1 for j in joints),
                    "isolation_correct": set(d.joints) == joints})  # fmt: skip
    return out


def diagnose(result: Any, scenario: Any, thresholds: Thresholds) -> Diagnosis:
    """The diagnosis of one run (a :class:`~ftcarm.result.SimResult`) of ``scenario``.

    The detections are :func:`monitor` on the run's ``t, q, dq, tau`` and
    ``signals["d_hat"]`` with the nominal ``scenario.arm``: they never read ``d`` or
    ``fault_active``. Those are read afterwards, for the evaluation only (delays against
    the true onsets, the true joints).
    """
    det, values = _monitor(scenario.arm, result.t, result.q, result.dq, result.tau,
                           result.d_hat, thresholds)  # fmt: skip
    onsets, info = _truth(result, scenario)
    ev = {name: {kind: _evaluate(stages, onsets, info) for kind, stages in per.items()}
          for name, per in det.items()}  # fmt: skip
    return Diagnosis(result.scenario, result.controller, det, ev, thresholds, tuple(onsets),
                     values)  # fmt: skip


# ----------------------------------------------------------------------------- runs


def fault_free(scenario: Any) -> Any:
    """The scenario with no fault acting: every fault's onset moved past the end of the
    run. The same plant as ``faults=()``, bit for bit, from the same compiled kernel as
    the faulty scenario (``faults=()`` would generate and compile another one, ~10 s the
    first time per controller)."""
    late = scenario.simulation.duration + 1.0
    idle = tuple(dataclasses.replace(f, onset=late, end=math.inf) for f in scenario.faults)
    return dataclasses.replace(scenario, faults=idle)  # idle faults: valid, not a file's


def diagnose_run(
    scenario: Any, results: Mapping[str, Any], false_alarms_per_hour: float = 1.0,
    settings: Settings | None = None,
) -> dict[str, Diagnosis | str]:  # fmt: skip
    """Per controller of ``results``: its diagnosis, thresholds from one run of the
    fault-free copy of ``scenario`` (:func:`fault_free`) under the same controller; a
    message instead if that run failed."""
    from .simulator import simulate

    free_sc = fault_free(scenario)
    out: dict[str, Diagnosis | str] = {}
    for name, res in results.items():
        free = simulate(free_sc, name)
        if not free.success:
            out[name] = f"no diagnosis: the fault-free calibration run failed ({free.message})"
            continue
        th = calibrate([free], scenario.arm, false_alarms_per_hour, settings)
        out[name] = diagnose(res, scenario, th)
    return out
