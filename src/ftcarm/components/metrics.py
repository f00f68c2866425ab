"""Metrics on logged runs: RMSE per joint (eq. 31) and the metrics engineers compare
controllers on, overall, per phase and after each fault onset.

Pure NumPy on arrays with time on axis 0, at the controller samples ``t_k = k Ts``;
hand-checked in tests/test_metrics.py. The definitions (docs/metrics.md), per joint, over
a window of samples ``k`` with ``e = q - q_ref`` and the commanded torque ``τ`` (held over
``[t_k, t_k + Ts)``):

==================  ======================================================================
``rmse_deg``        ``sqrt(mean e_k²)``, eq. (31)
``max_error_deg``   ``max |e_k|``
``iae_deg_s``       ``Ts Σ |e_k|``, the integral of |e| with e held like τ
``itae_deg_s2``     ``Ts Σ (t_k - t_first) |e_k|``, the integral of the time-weighted |e|
                    (time from the window's start: a late error weighs more)
``tau_rms``         ``sqrt(mean τ_k²)``, N·m
``tau_peak``        ``max |τ_k|``, N·m
``energy``          ``∫ τ² dt = Ts Σ τ_k²`` (exact for the held τ), N²·m²·s
``tv_rate``         total variation of τ per second, ``Σ |τ_k+1 - τ_k| / (t_last - t_first)``,
                    N·m/s: the chattering index; a smooth τ tracking the 0.1 Hz reference
                    has a few N·m/s, a switching one thousands
``hf_share``        share of τ's power (mean removed) above :data:`CHATTER_CUTOFF_HZ`, from
                    the periodogram of the window: 0 for a smooth τ, near 1 for chattering
``saturated``       share of samples whose command exceeds the actuator limit (if any)
==================  ======================================================================

After each fault onset ``t_f`` (a sample at which an instance turns on), over the samples
up to the next onset or the end: ``peak_error_deg`` (max |e|) and ``recovery_s``, the time
from ``t_f`` to the first sample from which on |e| stays inside :data:`RECOVERY_BAND_DEG`
(0 if it never left; None if it is outside at the window's last sample).
"""

from __future__ import annotations

from collections.abc import Callable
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


CHATTER_CUTOFF_HZ = 5.0
"""Cutoff of :func:`window_metrics`' ``hf_share``: 50 times the paper's 0.1 Hz reference and
above the 20 rad/s (3.2 Hz) loops of the default gains; a tenth of the 50 Hz Nyquist
frequency at Ts = 0.01 s, where a sign-switching τ puts its power."""

RECOVERY_BAND_DEG = 0.5
"""Error band of ``recovery_s``, degrees (docs/metrics.md)."""


@dataclass(frozen=True)
class Window:
    """What a window metric reads: the samples ``t`` (equally spaced), ``|e|`` in degrees and
    ``τ`` (N, n) each, the sample time ``ts`` and span ``t_last - t_first`` (0 for one
    sample), the chattering cutoff and the actuator limits (None: none)."""

    t: Array
    e: Array
    tau: Array
    ts: float
    span: float
    cutoff_hz: float
    tau_max: Array | None


@dataclass(frozen=True)
class Metric:
    """One per-joint metric of a window, declared once in :data:`METRICS`.

    ``key``: its name in the JSON files (a column adds its unit, :func:`column_name`);
    ``unit`` (``"1"``: a fraction); ``name``: what a table's header calls it (the unit is
    added, :attr:`label`); ``joints``: how a table combines the joints (``"mean"``,
    ``"max"``, ``"sum"``); ``fn``: the metric per joint, ``(n,)``, of a :class:`Window`.
    ``summary``: in a sweep's summary.md table too (comparison.md has every one);
    ``phases``: in comparison.md's per-phase tables; ``limited``: only where the plant has
    torque limits.
    """

    key: str
    unit: str
    name: str
    joints: str
    fn: Callable[[Window], Array]
    summary: bool = True
    phases: bool = False
    limited: bool = False

    @property
    def label(self) -> str:
        """The header of a table: ``"RMSE (deg)"``; a fraction's name alone."""
        return self.name if self.unit == "1" else f"{self.name} ({self.unit})"


def _itae(w: Window) -> Array:
    """``Ts Σ (t_k - t_first) |e_k|``: |e| weighted by the time since the window began."""
    return w.ts * ((w.t - w.t[0])[:, None] * w.e).sum(axis=0)


def _tv_rate(w: Window) -> Array:
    tv = np.abs(np.diff(w.tau, axis=0)).sum(axis=0)
    return tv / w.span if w.span > 0 else np.zeros(w.tau.shape[1])


METRICS = (
    Metric("rmse_deg", "deg", "RMSE", "mean", lambda w: np.sqrt(np.mean(w.e**2, axis=0)),
           phases=True),
    Metric("max_error_deg", "deg", "max error", "max", lambda w: w.e.max(axis=0)),
    Metric("iae_deg_s", "deg·s", "IAE", "mean", lambda w: w.ts * w.e.sum(axis=0),
           summary=False),
    Metric("itae_deg_s2", "deg·s²", "ITAE", "mean", _itae, summary=False),
    Metric("tau_rms", "N·m", "τ RMS", "mean", lambda w: np.sqrt(np.mean(w.tau**2, axis=0))),
    Metric("tau_peak", "N·m", "τ peak", "max", lambda w: np.abs(w.tau).max(axis=0),
           summary=False),
    Metric("energy", "N²·m²·s", "∫τ² dt", "sum", lambda w: w.ts * (w.tau**2).sum(axis=0)),
    Metric("tv_rate", "N·m/s", "TV(τ)", "mean", _tv_rate, phases=True),
    Metric("hf_share", "1", f"τ power > {CHATTER_CUTOFF_HZ:g} Hz", "mean",
           lambda w: high_frequency_share(w.tau, w.ts, w.cutoff_hz)),
    Metric("saturated", "1", "saturated", "mean",
           lambda w: np.mean(np.abs(w.tau) > np.asarray(w.tau_max), axis=0), limited=True),
)  # fmt: skip
"""Every window metric, in the order of the tables and files (docs/metrics.md)."""

JOINTS = {"mean": np.mean, "max": np.max, "sum": np.sum}
"""How a table may combine a metric's joints."""


def check_metrics(metrics: tuple[Metric, ...]) -> dict[str, Metric]:
    """``metrics`` by key, each checked: an identifier key, a known unit and way of
    combining the joints, a function; ValueError naming the metric otherwise."""
    out: dict[str, Metric] = {}
    for m in metrics:
        if not m.key.isidentifier() or m.key in out:
            raise ValueError(f"metrics.METRICS: {m.key!r}: not an identifier, or declared twice")
        if m.joints not in JOINTS:
            raise ValueError(f"metrics.METRICS: {m.key!r}: joints {m.joints!r} is not one of "
                             f"{', '.join(JOINTS)}")  # fmt: skip
        if m.unit not in _ASCII_UNITS:
            raise ValueError(f"metrics.METRICS: {m.key!r}: unit {m.unit!r} has no ASCII form "
                             "for column names (metrics._ASCII_UNITS)")  # fmt: skip
        if not callable(m.fn):
            raise ValueError(f"metrics.METRICS: {m.key!r}: fn is not a function")
        out[m.key] = m
    return out


_ASCII_UNITS = {"1": "", "deg": "deg", "deg·s": "deg_s", "deg·s²": "deg_s2", "rad": "rad",
                "N·m": "Nm", "N²·m²·s": "N2m2s", "N·m/s": "Nm_s", "s": "s"}  # fmt: skip
BY_KEY = check_metrics(METRICS)
"""The metrics by key, checked when the module loads."""

WINDOW_KEYS = tuple(m.key for m in METRICS if not m.limited)
"""The per-joint metrics of every window, in :func:`window_metrics`' order (the ``limited``
ones, ``saturated``, are added where the plant has torque limits)."""

UNITS = {**{m.key: m.unit for m in METRICS}, "peak_error_deg": "deg", "recovery_s": "s",
         "t0": "s", "t1": "s", "rmse_rad": "rad"}  # fmt: skip
"""The unit of every key of the metrics' JSON: the window metrics, the after-onset ones
(:func:`after_onsets`) and the windows' bounds."""


def column_name(key: str) -> str:
    """A metric's name as a table column, its unit in it (ASCII, as :mod:`ftcarm.sim.logs`'
    columns): ``tau_rms_Nm``, ``tv_rate_Nm_s``; a key that already ends in its unit
    (``rmse_deg``, ``recovery_s``) or has none (``hf_share``, a fraction) stays as it is."""
    unit = _ASCII_UNITS[UNITS.get(key, "1")]
    return key if not unit or key.endswith(unit) else f"{key}_{unit}"


def window_metrics(
    t: Array, error: Array, tau: Array, tau_max: Array | None = None,
    cutoff_hz: float = CHATTER_CUTOFF_HZ,
) -> dict[str, Array]:  # fmt: skip
    """The metrics of :data:`METRICS` per joint over samples ``t`` (equally spaced); the
    ``limited`` ones (``saturated``) only when ``tau_max`` is given."""
    t = np.asarray(t, dtype=float)
    N = len(t)
    if N == 0:
        raise ValueError("no samples in the window")
    w = Window(t, np.degrees(np.abs(np.asarray(error, dtype=float))),
               np.asarray(tau, dtype=float), float(t[1] - t[0]) if N > 1 else 0.0,
               float(t[-1] - t[0]), cutoff_hz, tau_max)  # fmt: skip
    return {m.key: m.fn(w) for m in METRICS if tau_max is not None or not m.limited}


def high_frequency_share(x: Array, ts: float, cutoff_hz: float) -> Array:
    """Per column, the share of the periodogram's power (mean removed) above ``cutoff_hz``;
    0 for a constant column or fewer than 4 samples."""
    x = np.asarray(x, dtype=float)
    if len(x) < 4 or ts <= 0:
        return np.zeros(x.shape[1])
    N = len(x)
    power = np.abs(np.fft.rfft(x - x.mean(axis=0), axis=0)) ** 2
    power[1 : (N + 1) // 2] *= 2.0  # one-sided: every bin but 0 and Nyquist stands for two
    f = np.fft.rfftfreq(N, ts)
    total = power[1:].sum(axis=0)
    high = power[f > cutoff_hz].sum(axis=0)
    return np.divide(high, total, out=np.zeros_like(total), where=total > 0)


def onsets_of(t: Array, fault_active: Array | None) -> list[float]:
    """The samples at which some fault instance turns on (its first active sample)."""
    if fault_active is None or fault_active.size == 0:
        return []
    a = np.asarray(fault_active, dtype=bool)
    rising = a & ~np.vstack([np.zeros((1, a.shape[1]), dtype=bool), a[:-1]])
    return sorted({float(t[k]) for k in np.flatnonzero(rising.any(axis=1))})


def after_onsets(
    t: Array, error: Array, onsets: list[float], band_deg: float = RECOVERY_BAND_DEG
) -> list[dict[str, Any]]:
    """Per onset: ``peak_error_deg`` and ``recovery_s`` per joint (module docstring)."""
    t = np.asarray(t, dtype=float)
    e = np.degrees(np.abs(np.asarray(error, dtype=float)))
    out = []
    for i, t0 in enumerate(onsets):
        t1 = onsets[i + 1] if i + 1 < len(onsets) else np.inf
        m = Phase(t0, t1, closed=not np.isfinite(t1)).mask(t)
        tw, ew = t[m], e[m]
        recovery: list[float | None] = []
        for j in range(e.shape[1]):
            outside = np.flatnonzero(ew[:, j] > band_deg)
            if len(outside) == 0:
                recovery.append(0.0)
            elif outside[-1] == len(tw) - 1:
                recovery.append(None)
            else:
                recovery.append(round(float(tw[outside[-1] + 1] - t0), 9))
        out.append({"onset": t0, "peak_error_deg": ew.max(axis=0).tolist(),
                    "recovery_s": recovery})  # fmt: skip
    return out


def run_metrics(
    t: Array, error: Array, tau: Array, phases: tuple[Phase, ...], onsets: list[float],
    tau_max: Array | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Every metric of a run (module docstring): ``overall``, ``phases`` (one dict per
    window, with ``t0`` and ``t1``) and ``faults`` (one per onset), lists per joint."""
    t = np.asarray(t)

    def lists(d: dict[str, Array]) -> dict[str, Any]:
        return {k: np.asarray(v).tolist() for k, v in d.items()}

    res: dict[str, Any] = {"overall": lists(window_metrics(t, error, tau, tau_max))}
    res["phases"] = []
    for ph in phases:
        m = ph.mask(t)
        entry: dict[str, Any] = {"t0": ph.t0, "t1": ph.t1}
        if m.any():
            entry.update(lists(window_metrics(t[m], error[m], tau[m], tau_max)))
        res["phases"].append(entry)
    res["faults"] = after_onsets(t, error, onsets)
    res["definitions"] = {"hf_cutoff_hz": CHATTER_CUTOFF_HZ,
                          "recovery_band_deg": RECOVERY_BAND_DEG}  # fmt: skip
    return res


def _rms(e: Array) -> Array:
    return np.sqrt(np.mean(e**2, axis=0))


def correlation(a: Array, b: Array) -> Array:
    """Pearson correlation per column of two (N, n) arrays."""
    a = np.asarray(a) - np.mean(a, axis=0)
    b = np.asarray(b) - np.mean(b, axis=0)
    return (a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))
