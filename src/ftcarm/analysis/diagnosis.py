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

The residuals and the settings are in :mod:`ftcarm.analysis.diagnosis_residuals`, the detectors and
their calibration in :mod:`ftcarm.analysis.diagnosis_detectors`, the signatures in
:mod:`ftcarm.analysis.diagnosis_signatures`; their public names are importable from here too.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm.analysis.diagnosis_detectors import (
    DETECTORS,
    SECONDS_PER_HOUR,
    ResidualThresholds,
    Thresholds,
    as_floats,
    calibrate,
    calibrate_residual,
    cusum,
    dwell_alarm,
    dwell_statistic,
    episodes,
    first_alarms,
    first_armed,
    isolate,
)
from ftcarm.analysis.diagnosis_residuals import (
    RESIDUALS,
    Array,
    Residual,
    Settings,
    interval_disturbance,
    lowpass,
    momentum_residual,
    observer_pole,
    residuals,
    sample_time,
)
from ftcarm.analysis.diagnosis_signatures import (
    CLASSES,
    SignatureFit,
    fit_signatures,
    overall_class,
    predict,
)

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
    ts = sample_time(t)
    alarm = stat_alarm.copy()
    alarm[:k0] = False
    first = first_alarms(alarm)
    armed = float(t[k0]) if k0 < N else float("inf")
    if not np.any(first >= 0):
        return Detection(stage, armed, thresholds=as_floats(thresholds))
    k = int(first[first >= 0].min())
    joints = isolate(first, round(s.isolation_window / ts))
    times = tuple(float(t[first[j]]) if first[j] >= 0 else None for j in range(n))
    k_end = min(N, k + round(s.fit_window / ts))
    window = slice(k, k_end)
    fits = tuple(fit_signatures(e[:, j], dq[:, j], tau[:, j], window, pole, s, j) for j in joints)
    return Detection(stage, armed, k, float(t[k]), joints, times, fits, overall_class(fits),
                     (float(t[k]), float(t[k_end - 1])), as_floats(thresholds))  # fmt: skip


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
    ts = sample_time(t)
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
        h0 = np.array([dwell_statistic(ew[:, j], s.dwell).max() for j in range(n)])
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
    k0 = first_armed(t, s)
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
    from ftcarm.components.faults import kinds_present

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
    """The diagnosis of one run (a :class:`~ftcarm.sim.result.SimResult`) of ``scenario``.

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
    settings: Settings | None = None, controllers: Mapping[str, Any] | None = None,
) -> dict[str, Diagnosis | str]:  # fmt: skip
    """Per controller of ``results``: its diagnosis, thresholds from one run of the
    fault-free copy of ``scenario`` (:func:`fault_free`) under the same controller
    (``controllers[name]``, a name or a controller of your own; default the name
    itself); a message instead if that run failed."""
    from ftcarm.sim.simulator import simulate

    free_sc = fault_free(scenario)
    out: dict[str, Diagnosis | str] = {}
    for name, res in results.items():
        free = simulate(free_sc, name if controllers is None else controllers[name])
        if not free.success:
            out[name] = f"no diagnosis: the fault-free calibration run failed ({free.message})"
            continue
        th = calibrate([free], scenario.arm, false_alarms_per_hour, settings)
        out[name] = diagnose(res, scenario, th)
    return out


__all__ = [
    "CLASSES",
    "DETECTORS",
    "RESIDUALS",
    "SECONDS_PER_HOUR",
    "Detection",
    "Diagnosis",
    "Residual",
    "ResidualThresholds",
    "Settings",
    "SignatureFit",
    "Thresholds",
    "calibrate",
    "calibrate_residual",
    "cusum",
    "diagnose",
    "diagnose_run",
    "dwell_alarm",
    "episodes",
    "fault_free",
    "first_alarms",
    "fit_signatures",
    "interval_disturbance",
    "isolate",
    "lowpass",
    "momentum_residual",
    "monitor",
    "observer_pole",
    "overall_class",
    "predict",
    "residuals",
]
