"""A sweep's ``[draw]``: one fault per run drawn from templates, and the diagnosis of every run.

``[draw]`` in a sweep spec (docs/diagnosis.md; its summary.md section:
:func:`ftcarm.analysis.sweep_report.diagnosis_section`) makes each run's fault a draw, in place of
the base scenario's faults: with
probability ``fault_free`` none, else one of the ``[[draw.faults]]`` templates (a fault
table, validated as in a scenario), on one joint drawn uniformly (``joints = "one"``) or
on the template's joints (``"template"``), from an onset ~ U(``onset``), its level fields
(its kind's ``SCALED``) times a factor ~ U(``scale``). Every template is in every run
(the ones not drawn with their onset after the run's end), so that all runs share one
compiled kernel. The draws come from ``default_rng([seed, index, crc32("draw")])``.

With ``diagnose = true`` (the default) every run is also diagnosed
(:mod:`ftcarm.analysis.diagnosis`) with thresholds calibrated once, before the runs, on
``calibration_runs`` fault-free runs of the same spec (its other parameters drawn at the seed plus
:data:`CALIBRATION_OFFSET`: not runs of the sweep), at ``false_alarms_per_hour``.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm import components
from ftcarm.model.toml import Reader

CALIBRATION_OFFSET = 7_000_003
JOINT_MODES = ("one", "template")
MAX_CALIBRATION_RUNS = 1000


@dataclass(frozen=True)
class FaultDraw:
    """``[draw]`` of a sweep spec (module docstring)."""

    templates: tuple[Any, ...]
    fault_free: float = 0.2
    onset: tuple[float, float] = (5.0, 25.0)
    scale: tuple[float, float] = (1.0, 1.0)
    joints: str = "one"
    diagnose: bool = True
    false_alarms_per_hour: float = 1.0
    calibration_runs: int = 20

    def kinds(self) -> tuple[str, ...]:
        return tuple(t.kind for t in self.templates)


def read_draw(r: Reader, n: int, duration: float, size: Any = None) -> FaultDraw:
    """``[draw]`` from a spec, every error naming the file and the key; ``size`` (a
    :class:`ftcarm.limits.RunSize`) bounds the calibration batch's memory."""
    from ftcarm.config.scenario import read_fault

    tables = r.table_list("faults")
    if not tables:
        raise r.error("faults", "needs at least one [[draw.faults]] template")
    templates = tuple(read_fault(t, n, duration) for t in tables)
    free = r.number("fault_free", 0.2, min=0.0, max=1.0)
    onset = tuple(r.vector("onset", 2, [5.0, 25.0], min=0.0))
    if not onset[0] <= onset[1] <= duration:
        raise r.error("onset", f"expected [low, high] with low <= high <= {duration:g} s")
    scale = tuple(r.vector("scale", 2, [1.0, 1.0], min=0.0))
    if not scale[0] <= scale[1]:
        raise r.error("scale", "expected [low, high] with low <= high")
    joints = r.string("joints", "one", choices=JOINT_MODES)
    diagnose = r.raw("diagnose", True)
    if not isinstance(diagnose, bool):
        raise r.error("diagnose", "expected true or false")
    rate = r.number("false_alarms_per_hour", 1.0, positive=True)
    cal = r.number("calibration_runs", 20, integer=True, min=1, max=MAX_CALIBRATION_RUNS)
    if size is not None:  # the calibration runs are simulated as one batch: held at once
        from ftcarm import limits

        limits.check_run(r.source, r.key("calibration_runs"), cal, size, runs_held=int(cal))
    r.done()
    for i, t in enumerate(templates):
        if components.fault_spec(t.kind).effect == "plant" and joints == "one":
            raise r.error(f"faults[{i + 1}]", f'a {t.kind} has no joint: use joints = "template"')
    return FaultDraw(templates, free, onset, scale, joints, diagnose, rate, cal)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Drawn:
    """One run's draw: ``template`` is -1 for a fault-free run."""

    template: int
    joint: int  # 1-based; 0: the template's joints
    onset: float
    scale: float


def draw(d: FaultDraw, seed: int, index: int, n: int) -> Drawn:
    rng = np.random.default_rng([seed, index, zlib.crc32(b"draw")])
    free, which, joint, onset, scale = rng.random(5)
    if free < d.fault_free:
        return Drawn(-1, 0, math.nan, math.nan)
    k = min(int(which * len(d.templates)), len(d.templates) - 1)
    j = min(int(joint * n), n - 1) + 1 if d.joints == "one" else 0
    return Drawn(k, j, float(d.onset[0] + onset * (d.onset[1] - d.onset[0])),
                 float(d.scale[0] + scale * (d.scale[1] - d.scale[0])))  # fmt: skip


def _scaled(f: Any, s: float) -> Any:
    changes = {}
    for name in components.fault_spec(f.kind).scaled:
        v = getattr(f, name)
        changes[name] = tuple(x * s for x in v) if isinstance(v, tuple) else v * s
    return dataclasses.replace(f, **changes)


def faults_of(d: FaultDraw, drawn: Drawn, duration: float) -> tuple[Any, ...]:
    """Every template, the drawn one acting from its onset on its joint, the others idle
    (onset after the end: the same kernel for every run)."""
    late = duration + 1.0
    out = []
    for i, t in enumerate(d.templates):
        if i == drawn.template:
            f = _scaled(t, drawn.scale)
            joints = (drawn.joint,) if drawn.joint else t.joints
            out.append(dataclasses.replace(f, onset=drawn.onset, end=math.inf, joints=joints))
        else:
            out.append(dataclasses.replace(t, onset=late, end=math.inf))
    return tuple(out)


def true_kind(d: FaultDraw, drawn: Drawn) -> str:
    return "none" if drawn.template < 0 else d.templates[drawn.template].kind


# ----------------------------------------------------------------------------- columns

RESIDUALS = ("momentum", "d_hat")
DETECTORS = ("threshold", "cusum")


def draw_columns() -> list[tuple[str, str]]:
    return [("fault_kind", "string"), ("fault_joint", "int64"), ("fault_onset", "float64"),
            ("fault_scale", "float64")]  # fmt: skip


def diagnosis_columns() -> list[tuple[str, str]]:
    cols = []
    for r in RESIDUALS:
        for det in DETECTORS:
            p = f"{r}_{det}"
            cols += [(f"{p}_detected", "float64"), (f"{p}_time", "float64"),
                     (f"{p}_delay", "float64"), (f"{p}_joint", "float64"),
                     (f"{p}_isolation_ok", "float64"), (f"{p}_class", "string")]  # fmt: skip
    return cols


def diagnosis_row(diag: Any, ok: bool) -> dict[str, Any]:
    """A run's diagnosis columns (stage 1 of each residual and detector); NaN (None for
    the class) where it was not diagnosed or the residual does not exist (no D̂)."""
    row: dict[str, Any] = {}
    for r in RESIDUALS:
        for det in DETECTORS:
            p = f"{r}_{det}"
            have = ok and diag is not None and r in diag.detections
            if not have:
                row.update({f"{p}_detected": math.nan, f"{p}_time": math.nan,
                            f"{p}_delay": math.nan, f"{p}_joint": math.nan,
                            f"{p}_isolation_ok": math.nan, f"{p}_class": None})  # fmt: skip
                continue
            first = diag.detections[r][det][0]
            ev = diag.evaluation[r][det][0] or {}
            delay = ev.get("delay")
            iso = ev.get("isolation_correct")
            row.update({
                f"{p}_detected": float(first.detected),
                f"{p}_time": math.nan if first.time is None else float(first.time),
                f"{p}_delay": math.nan if delay is None else float(delay),
                f"{p}_joint": float(first.joints[0] + 1) if first.joints else math.nan,
                f"{p}_isolation_ok": math.nan if iso is None else float(iso),
                f"{p}_class": first.fault_class,
            })  # fmt: skip
    return row


MIN_DIAGNOSED = 1.0  # s: a failed run is diagnosed on its samples before the failure, if as long


def finite_prefix(res: Any) -> Any:
    """The result cut before its first non-finite state (a failed run's logs are NaN from
    the failure on); the result itself if every sample is finite."""
    bad = ~np.all(np.isfinite(res.q) & np.isfinite(res.dq), axis=1)
    if not bad.any():
        return res
    k = int(np.argmax(bad))

    def cut(a: Any) -> Any:
        return None if a is None else a[:k]

    return dataclasses.replace(
        res, t=res.t[:k], q=res.q[:k], dq=res.dq[:k], q_ref=res.q_ref[:k], dq_ref=res.dq_ref[:k],
        tau=res.tau[:k], d=res.d[:k], signals={n: v[:k] for n, v in res.signals.items()},
        fault_active=cut(res.fault_active), q_meas=cut(res.q_meas), dq_meas=cut(res.dq_meas),
    )  # fmt: skip


def diagnose_logged(res: Any, scenario: Any, thresholds: Any) -> Any:
    """:func:`ftcarm.analysis.diagnosis.diagnose` of a run, a failed one on its samples before the
    failure (what a monitor saw until then); None if fewer than :data:`MIN_DIAGNOSED` s."""
    from ftcarm.analysis.diagnosis import diagnose

    run = finite_prefix(res)
    if len(run.t) < 2 or run.t[-1] < MIN_DIAGNOSED:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        return diagnose(run, scenario, thresholds)
