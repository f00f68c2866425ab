"""Metrics on logged runs: RMSE per joint (eq. 31), overall and per phase.

Pure NumPy on arrays with time on axis 0; hand-checked in tests/test_metrics.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Phase:
    """A time window ``[t0, t1)``; ``closed=True`` makes it ``[t0, t1]`` (the last phase)."""

    t0: float
    t1: float
    closed: bool = False

    def mask(self, t: Array) -> Array:
        # A half-sample tolerance so that t = k Ts rounding never moves a sample.
        # (Scaled by the finite bounds only: t1 = inf, the open-ended window, gave eps = inf.)
        scale = max([1.0] + [abs(b) for b in (self.t0, self.t1) if np.isfinite(b)])
        eps = 1e-9 * scale
        upper = t <= self.t1 + eps if self.closed else t < self.t1 - eps
        return (t >= self.t0 - eps) & upper


def rmse(
    t: Array, error: Array, t0: float | None = None, t1: float | None = None, degrees: bool = True
) -> Array:
    """``sqrt(mean(e²))`` per joint over samples with ``t0 <= t < t1`` (eq. 31).

    With ``t1=None`` the window runs to the end, last sample included.
    """
    t = np.asarray(t, dtype=float)
    lo = -np.inf if t0 is None else t0
    if t1 is None:
        m = Phase(lo, np.inf, closed=True).mask(t)
    else:
        m = Phase(lo, t1).mask(t)
    if not m.any():
        raise ValueError(f"no samples in [{t0}, {t1})")
    value = _rms(np.asarray(error)[m])
    return np.degrees(value) if degrees else value


def rmse_table(t: Array, error: Array, phases: tuple[Phase, ...]) -> dict[str, Any]:
    """The summary.json entry of one controller: overall and per-phase RMSE."""
    out: dict[str, Any] = {
        "rmse_deg": rmse(t, error).tolist(),
        "rmse_rad": rmse(t, error, degrees=False).tolist(),
        "phases": [],
    }
    for ph in phases:
        val = _rms(np.asarray(error)[ph.mask(np.asarray(t))])
        out["phases"].append(
            {
                "t0": ph.t0,
                "t1": ph.t1,
                "rmse_deg": np.degrees(val).tolist(),
                "rmse_rad": val.tolist(),
            }
        )
    return out


def _rms(e: Array) -> Array:
    return np.sqrt(np.mean(e**2, axis=0))


def correlation(a: Array, b: Array) -> Array:
    """Pearson correlation per column of two (N, n) arrays."""
    a = np.asarray(a) - np.mean(a, axis=0)
    b = np.asarray(b) - np.mean(b, axis=0)
    return (a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))
