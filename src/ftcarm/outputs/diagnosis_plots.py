"""Figures of a fault diagnosis (:mod:`ftcarm.analysis.diagnosis`): the residuals of each joint,
their thresholds, the detections and the true faults (docs/diagnosis.md); in the panels of
:mod:`ftcarm.outputs.plot_panels`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm.outputs.display import FaultMark, display_name, fault_marks
from ftcarm.outputs.plot_panels import (
    finish_panel,
    joint_count,
    mark_faults,
    new_figure,
    new_series,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ftcarm.components.faults import Fault
    from ftcarm.sim.result import SimResult

RESIDUAL_STYLE = {"momentum": ("tab:purple", "momentum residual r"), "d_hat": ("tab:orange", "D̂")}
DETECTOR_MARKERS = {"threshold": "v", "cusum": "D"}
TRUTH_COLOR = "0.6"


def _draw_diagnosis(
    axes: Sequence[Axes], result: SimResult, diag: Any, marks: Sequence[FaultMark],
    t_end: float, title: str,
) -> None:  # fmt: skip
    """One controller's diagnosis into ``axes`` (one per joint)."""
    t = np.asarray(result.t, dtype=float)
    d = np.asarray(result.d, dtype=float)
    truth = new_series("d (truth, for evaluation only)", t, d, TRUTH_COLOR, lw=0.8, zorder=1.5)
    values = diag.residuals
    for j, ax in enumerate(axes):
        truth.draw(ax, j)
        arrays = []
        for name, x in values.items():
            color, label = RESIDUAL_STYLE.get(name, ("tab:gray", name))
            ax.plot(t, x[:, j], color=color, lw=1.1, label=label, zorder=3)
            arrays.append(x[:, j])
            cal = diag.thresholds.residuals[name]
            mu, h = cal.offset[j], cal.threshold[j]
            for level in (mu + h, mu - h):
                ax.axhline(level, color=color, ls=(0, (4, 3)), lw=0.8, zorder=2.2)
            for kind, stages in diag.detections[name].items():
                for det in stages:
                    tj = det.joint_times[j] if det.detected else None
                    if tj is None or j not in det.joints:
                        continue
                    k = round((tj - t[0]) / (t[1] - t[0]))
                    face = color if det.stage == 1 else "white"
                    ax.plot(tj, x[k, j], DETECTOR_MARKERS[kind], ms=6.5, mfc=face, mec=color,
                            mew=1.2, zorder=6, ls="none")  # fmt: skip
        ax.axhline(0.0, color="0.5", lw=0.5, zorder=2)
        marked = mark_faults(ax, marks, j + 1, t_end)
        finish_panel(ax, f"{title}joint {j + 1}", "N·m", "N·m", arrays, t_end, marked)


def _diagnosis_legend(fig: Figure, names: Iterable[str], ncol: int, ends: bool) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=TRUTH_COLOR, lw=1.0, label="d (truth, evaluation only)")]
    for name in names:
        color, label = RESIDUAL_STYLE.get(name, ("tab:gray", name))
        handles.append(Line2D([], [], color=color, lw=1.2, label=label))
        handles.append(Line2D([], [], color=color, lw=0.8, ls=(0, (4, 3)),
                              label=f"μ ± h, {label}"))  # fmt: skip
    for kind, marker in DETECTOR_MARKERS.items():
        handles.append(Line2D([], [], color="0.2", marker=marker, ls="none", ms=6,
                              label=f"{kind} detection"))  # fmt: skip
        handles.append(Line2D([], [], color="0.2", marker=marker, ls="none", ms=6, mfc="white",
                              label=f"{kind}, re-armed (stage 2)"))  # fmt: skip
    handles.append(Line2D([], [], color="0.3", ls="--", lw=0.9, label="true fault onset"))
    if ends:
        handles.append(Line2D([], [], color="0.3", ls=":", lw=0.9, label="true fault end"))
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8)


def diagnosis_figure(
    result: SimResult, diag: Any, *, faults: Sequence[Fault] | None = None, dpi: float = 110
) -> Figure:
    """One run's diagnosis (:class:`ftcarm.analysis.diagnosis.Diagnosis`), a panel per joint: the
    residuals, their thresholds ``μ ± h`` (dashed), the true onsets (grey dashed, from
    ``faults`` or the diagnosis's evaluation) and ends (grey dotted, from ``faults``), each
    on the joints its fault acts on, the detections (markers at each isolated
    joint's first alarm: ▼ threshold, ◆ CUSUM; hollow: the re-armed stage 2) and, light, the
    true d for comparison."""
    return diagnosis_overview({result.controller: result}, {result.controller: diag},
                              faults=faults, dpi=dpi)  # fmt: skip


def diagnosis_overview(
    results: Mapping[str, SimResult], diagnoses: Mapping[str, Any], *,
    faults: Sequence[Fault] | None = None, dpi: float = 110,
) -> Figure:  # fmt: skip
    """:func:`diagnosis_figure` for several controllers: a row per joint, a column each
    (the controllers in ``diagnoses`` that are diagnoses, not messages)."""
    names = [c for c in results if not isinstance(diagnoses.get(c, ""), str)]
    if not names:
        raise ValueError("no diagnosis to plot")
    n = joint_count({c: results[c] for c in names})
    t_end = max(float(np.asarray(results[c].t)[-1]) for c in names)
    if faults is not None:
        marks = fault_marks(faults)
    else:
        onsets = sorted({o for c in names for o in diagnoses[c].onsets})
        marks = [FaultMark("fault", o) for o in onsets]
    if len(names) == 1:  # one controller: the joints in two columns, as the paper figures
        cols, rows = (2 if n > 1 else 1), -(-n // 2) if n > 1 else 1
        fig = new_figure((4.6 * cols + 0.6, 2.7 * rows + 1.6), dpi)
        flat = fig.subplots(rows, cols, squeeze=False).ravel()
        for extra in flat[n:]:
            extra.set_visible(False)
        columns = [flat[:n]]
    else:  # a row per joint, a column per controller
        cols = len(names)
        fig = new_figure((4.2 * cols + 0.6, 2.5 * n + 1.6), dpi)
        grid = fig.subplots(n, cols, squeeze=False, sharex=True)
        for ax in grid[:-1].ravel():
            ax.set_xlabel("")
        columns = [grid[:, c] for c in range(cols)]
    for name, axes in zip(names, columns, strict=True):
        prefix = f"{display_name(name)}, " if len(names) > 1 else ""
        _draw_diagnosis(axes, results[name], diagnoses[name], marks, t_end, prefix)
        if len(names) > 1:
            for ax in axes[:-1]:
                ax.set_xlabel("")
    used = sorted({k for c in names for k in diagnoses[c].detections}, key=_residual_order)
    ends = any(0.0 <= m.end <= t_end for m in marks)
    _diagnosis_legend(fig, used, ncol=max(2, min(5, round(4.4 * cols / 2.4))), ends=ends)
    scen = sorted({results[c].scenario for c in names})
    th = diagnoses[names[0]].thresholds
    who = f"{display_name(names[0])}, " if len(names) == 1 else ""
    fig.suptitle(
        f"Fault diagnosis — {who}scenario {', '.join(scen)}\nresiduals estimating d; "
        f"thresholds from a fault-free run ({th.false_alarms_per_hour:g} false alarms/h)",
        fontsize=11,
    )
    return fig


def _residual_order(name: str) -> int:
    order = list(RESIDUAL_STYLE)
    return order.index(name) if name in order else len(order)
