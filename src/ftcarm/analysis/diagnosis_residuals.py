"""The residuals of a fault diagnosis (:mod:`ftcarm.analysis.diagnosis`), from a run's logs, and the
diagnosis's settings.

Each residual estimates the lumped uncertainty ``d`` of eq. (2),
``M q̈ + C q̇ + G = τ - d``, with the sign of the paper's ``D̂``:

- ``"d_hat"``: the controller's ``D̂`` (``signals["d_hat"]``) where it is not all zero;
- ``"momentum"``: a generalized-momentum observer (De Luca & Mattone 2003) on the nominal
  arm, :func:`momentum_residual`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]

RESIDUALS = ("momentum", "d_hat")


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
    ts = sample_time(t)
    out = {"momentum": Residual("momentum", momentum_residual(arm, q, dq, tau, ts,
                                s.observer_gain), observer_pole(s.observer_gain, ts))}  # fmt: skip
    if d_hat is not None and np.any(np.nan_to_num(np.asarray(d_hat, dtype=float)) != 0.0):
        out["d_hat"] = Residual("d_hat", np.asarray(d_hat, dtype=float), None)
    return out


def sample_time(t: Array) -> float:
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError("a diagnosis needs at least two samples")
    return float(t[1] - t[0])
