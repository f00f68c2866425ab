"""Figures of simulation results: the paper's Figures 4-8 and a one-run overview.

``paper_figures(results, out_dir, ...)`` writes ``fig4_tracking.png`` ..
``fig8_torque.png`` (docs/paper.md §6.6);
``plot_result(result)`` draws tracking, error, estimate and torque of one run
(``SimResult.plot()`` calls it).

Figures are :class:`matplotlib.figure.Figure` objects on an Agg canvas, never
made through ``pyplot``: nothing enters pyplot's list of open figures, so
nothing is left open, and no backend is picked for the user's session. The
core modules never import this one.

Readability conventions:

- angles in degrees (the logs are radians), torques in N·m, time in s;
- the switching term ``-eta sign(s)`` makes the torque, and with it d_t, flip
  sign from one sample to the next. A trace that chatters like that is drawn
  twice: every sample as a light band, and its 0.1 s centred moving average as
  a solid line, so the slow content stays visible. The legend and the title
  say so;
- where a few spikes would dwarf the signal, a panel's y-axis is limited to the
  0.5-99.5 percentiles of its data, and the panel title says so, with the
  full data range.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .display import (
    REFERENCE_COLOR,
    FaultMark,
    controller_colors,
    display_name,
    fault_marks,
)
from .feedback import Progress

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .faults import Fault
    from .result import SimResult

FIGURE_FILES = (
    "fig4_tracking.png",
    "fig5_error.png",
    "fig6_estimate.png",
    "fig7_estimation_error.png",
    "fig8_torque.png",
)

SMOOTH_WINDOW = 0.1  # s: moving average drawn over chattering traces
_LW = 1.0  # line width of a trace
_RAW_ALPHA = 0.3  # the light band of every sample under a chattering trace
_CHATTER = 0.03  # a trace chatters if (x - mean) has an RMS over 3 % of its robust span
_CLIP_PERCENTILE = 0.5  # robust limits: the [0.5, 99.5] percentiles of a panel's data
_CLIP_SLACK = 0.5  # clip only if the data leave those limits by over 50 % of their span
_LABEL_ROOM = 0.12  # extra headroom (fraction of the y-span) for the fault labels


# ----------------------------------------------------------------------------- helpers


def _new_figure(size: tuple[float, float], dpi: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _has_estimator(result: SimResult) -> bool:
    return bool(np.any(np.nan_to_num(np.asarray(result.d_hat)) != 0.0))


def _run_label(result: SimResult, name: str) -> str:
    return display_name(name) + ("" if result.success else " (stopped early)")


def _moving_mean(t: np.ndarray, x: np.ndarray, window: float = SMOOTH_WINDOW) -> np.ndarray:
    """Centred moving average over ``window`` s along axis 0, an even number of samples.

    An even window cancels the period-2 (one sample up, one down) chattering
    exactly. Near the ends the window shrinks; a NaN (a stopped run) spreads
    over one window.
    """
    t = np.asarray(t, dtype=float)
    ts = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    w = max(2, round(window / ts))
    w += w % 2
    kernel = np.ones(w)
    count = np.convolve(np.ones(t.size), kernel, mode="same")
    cols = [np.convolve(col, kernel, mode="same") / count for col in np.atleast_2d(x.T)]
    return np.stack(cols, axis=-1).reshape(x.shape)


def _chatters(t: np.ndarray, y: np.ndarray) -> bool:
    """Whether any column of ``y`` (N, n) moves much faster than its 0.1 s average."""
    for col in np.atleast_2d(np.asarray(y, dtype=float).T):
        ok = np.isfinite(col)
        if ok.sum() < 8:
            continue
        lo, hi = np.percentile(col[ok], [_CLIP_PERCENTILE, 100.0 - _CLIP_PERCENTILE])
        span = hi - lo
        if span <= 0:
            continue
        resid = col - _moving_mean(t, col)  # NaN within a window of a NaN sample
        resid = resid[np.isfinite(resid)]
        if resid.size and np.sqrt(np.mean(resid**2)) > _CHATTER * span:
            return True
    return False


@dataclass
class _Series:
    """One line per joint panel: ``y`` is (N, n) in display units."""

    label: str
    t: np.ndarray
    y: np.ndarray
    color: str
    lw: float = _LW
    ls: str = "-"
    zorder: float = 3.0
    smooth: bool = False  # decided once for all joints, so the legend holds for every panel

    def draw(self, ax: Axes, j: int) -> np.ndarray:
        col = self.y[:, j]
        if self.smooth:
            ax.plot(self.t, col, color=self.color, lw=0.5, alpha=_RAW_ALPHA, zorder=1)
            mean = _moving_mean(self.t, col)
            ax.plot(
                self.t,
                mean,
                color=self.color,
                lw=self.lw + 0.2,
                ls=self.ls,
                label=self.label,
                zorder=self.zorder,
            )
        else:
            ax.plot(
                self.t,
                col,
                color=self.color,
                lw=self.lw,
                ls=self.ls,
                label=self.label,
                zorder=self.zorder,
            )
        return col


def _series(label: str, t: Any, y: Any, color: str, **kw: Any) -> _Series:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    s = _Series(label, t, y, color, **kw)
    s.smooth = _chatters(t, y)
    if s.smooth:
        s.label += f", {SMOOTH_WINDOW:g} s mean"
    return s


def _robust_limits(
    arrays: Sequence[np.ndarray],
) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """(y-limits, or None to autoscale; the full (min, max) if clipped, else None)."""
    data = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.empty(0)
    data = data[np.isfinite(data)]
    if data.size == 0:
        return None, None
    full_lo, full_hi = float(data.min()), float(data.max())
    lo, hi = np.percentile(data, [_CLIP_PERCENTILE, 100.0 - _CLIP_PERCENTILE])
    span = float(hi - lo)
    if span <= 0.0:
        return None, None
    if full_lo >= lo - _CLIP_SLACK * span and full_hi <= hi + _CLIP_SLACK * span:
        return None, None
    pad = 0.1 * span
    return (float(lo - pad), float(hi + pad)), (full_lo, full_hi)


def _finish_panel(
    ax: Axes,
    title: str,
    ylabel: str,
    unit: str,
    arrays: Sequence[np.ndarray],
    t_end: float,
    label_room: bool,
    xlabel: bool = True,
) -> bool:
    """Limits, labels, title; returns whether the y-axis was clipped."""
    ax.set_xlim(0.0, t_end)
    if xlabel:
        ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.4, alpha=0.5)
    ylim, full = _robust_limits(arrays)
    if ylim is not None and full is not None:
        ax.set_ylim(*ylim)
        title += f" [y clipped: data span {full[0]:.3g} to {full[1]:.3g} {unit}]"
    if label_room:
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + _LABEL_ROOM * (hi - lo))
    ax.set_title(title, fontsize=10)
    return full is not None


def _mark_faults(
    ax: Axes, marks: Sequence[FaultMark], joint: int | None, t_end: float, text: bool = True
) -> bool:
    """The faults that act on ``joint`` (from 1; None: every fault) as vertical lines in
    [0, t_end]: dashed at an onset, dotted at an end, labelled at the top of the panel
    (``"friction"``, ``"torque_bias ends"``). Returns whether a line was drawn."""
    events: dict[float, tuple[set[str], list[str]]] = {}
    for m in marks:
        if joint is not None and not m.acts_on(joint):
            continue
        for t, style, label in ((m.onset, "--", m.label), (m.end, ":", f"{m.label} ends")):
            if np.isfinite(t) and 0.0 <= t <= t_end:
                styles, labels = events.setdefault(float(t), (set(), []))
                styles.add(style)
                labels.append(label)
    for t, (styles, labels) in events.items():
        for style in sorted(styles):
            ax.axvline(t, color="0.3", ls=style, lw=0.9, zorder=2)
        if text:
            ax.text(
                t,
                0.985,
                " " + " + ".join(labels),
                transform=ax.get_xaxis_transform(),
                ha="left",
                va="top",
                fontsize=8,
                color="0.2",
                zorder=5,
            )
    return bool(events)


def _fault_lists(
    fault_onsets: Sequence[float],
    fault_labels: Sequence[str] | None,
    faults: Sequence[Fault] | None,
) -> list[FaultMark]:
    """The faults to mark: ``faults`` (a scenario's), or bare onsets with their labels
    ("fault" if none), which act on every joint and never end."""
    if faults is not None:
        if len(fault_onsets) or fault_labels is not None:
            raise ValueError("pass either faults or fault_onsets/fault_labels, not both")
        return fault_marks(faults)
    onsets = [float(x) for x in fault_onsets]
    labels = ["fault"] * len(onsets) if fault_labels is None else [str(x) for x in fault_labels]
    if len(labels) != len(onsets):
        raise ValueError(f"{len(labels)} fault labels for {len(onsets)} onsets; give one each")
    return [FaultMark(lab, on) for on, lab in zip(onsets, labels, strict=True)]


def _n_joints(results: Mapping[str, SimResult]) -> int:
    ns = {np.asarray(r.q).shape[1] for r in results.values()}
    if len(ns) != 1:
        raise ValueError(f"results have different numbers of joints: {sorted(ns)}")
    return ns.pop()


def _panel_title(j: int) -> str:
    return f"({chr(ord('a') + j)}) Joint {j + 1}" if j < 26 else f"Joint {j + 1}"


def _raw_band_handle(color: str = "0.45") -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], color=color, lw=4, alpha=_RAW_ALPHA + 0.1, label="every sample")


# ----------------------------------------------------------------------------- paper figures


def _joint_figure(
    series: Sequence[_Series],
    n: int,
    t_end: float,
    suptitle: str,
    ylabel: str,
    unit: str,
    marks: Sequence[FaultMark],
    dpi: float,
    zero_line: bool = False,
    note: str | None = None,
) -> Figure:
    """One panel per joint (2 columns), every series in every panel, one legend; each
    panel marks the faults that act on its joint."""
    fig = _new_figure((10.0, 3.4 * -(-n // 2) + 0.6), dpi)
    ncols = 2 if n > 1 else 1
    grid = fig.subplots(-(-n // ncols), ncols, squeeze=False).ravel()  # every panel its own ticks
    for extra in grid[n:]:
        extra.set_visible(False)
    clipped = False
    for j, ax in enumerate(grid[:n]):
        arrays = [s.draw(ax, j) for s in series]
        if zero_line:
            ax.axhline(0.0, color="0.5", lw=0.6, zorder=2)
        marked = _mark_faults(ax, marks, j + 1, t_end)
        clipped |= _finish_panel(ax, _panel_title(j), ylabel, unit, arrays, t_end, marked)
        if note is not None:
            ax.text(
                0.5,
                0.5,
                note,
                transform=ax.transAxes,
                ha="center",
                va="center",
                fontsize=9,
                color="0.3",
            )
    handles, names = grid[0].get_legend_handles_labels()
    if any(s.smooth for s in series):
        handles.append(_raw_band_handle())
        names.append("every sample (light)")
        suptitle += (
            f"\nchattering traces: light = every sample, solid = {SMOOTH_WINDOW:g} s moving mean"
        )
    if clipped:
        suptitle += f"\ny-axes marked 'clipped' show the {_CLIP_PERCENTILE:g}-"
        suptitle += f"{100 - _CLIP_PERCENTILE:g} percentile range of the data"
    fig.suptitle(suptitle, fontsize=12)
    if handles:
        fig.legend(
            handles, names, loc="outside lower center", ncol=min(len(handles), 5), fontsize=9
        )
    return fig


def _figure_builders(
    results: Mapping[str, SimResult], marks: Sequence[FaultMark], dpi: float
) -> dict[str, Callable[[], Figure]]:
    """The five paper figures as functions that draw each, keyed by file name: a caller
    draws, saves and frees one at a time (:func:`paper_figures`)."""
    if not results:
        raise ValueError("no results to plot")
    n = _n_joints(results)
    t_end = max(float(np.asarray(r.t)[-1]) for r in results.values())
    colors = controller_colors(results)
    scen = sorted({r.scenario for r in results.values()})
    where = f" — scenario {', '.join(scen)}"
    runs = list(results.items())
    estimating = [(c, r) for c, r in runs if _has_estimator(r)]
    note = None if estimating else "no controller has an estimator (D̂ ≡ 0)"

    def tracking() -> list[_Series]:  # Figure 4: θ and θd; the reference once per distinct q_ref
        series: list[_Series] = []
        refs: list[np.ndarray] = []
        for _, r in runs:
            if not any(np.array_equal(r.q_ref, x) for x in refs):
                refs.append(np.asarray(r.q_ref))
                label = "θd (reference)" if not series else f"θd, {r.scenario}"
                series.append(
                    _series(label, r.t, np.degrees(r.q_ref), REFERENCE_COLOR, lw=1.8, zorder=2.5)
                )
        return series + [_series(_run_label(r, c), r.t, np.degrees(r.q), colors[c])
                         for c, r in runs]  # fmt: skip

    def error() -> list[_Series]:  # Figure 5: tracking error
        return [_series(_run_label(r, c), r.t, np.degrees(r.error), colors[c]) for c, r in runs]

    def estimate() -> list[_Series]:  # Figure 6: D̂ against d_t, the controllers with one
        single = len(estimating) == 1
        series: list[_Series] = []
        for c, r in estimating:
            name = display_name(c)
            d_color = REFERENCE_COLOR if single else colors[c]
            d_label = "d_t (lumped uncertainty)" if single else f"d_t, {name}"
            ls = "-" if single else "--"
            series.append(_series(d_label, r.t, r.d, d_color, ls=ls, zorder=2.5))
            series.append(_series(f"D̂, {name}", r.t, r.d_hat, colors[c], lw=1.6))
        return series

    def estimation_error() -> list[_Series]:  # Figure 7: d_t - D̂
        return [_series(f"d_t − D̂, {display_name(c)}", r.t, r.estimation_error, colors[c])
                for c, r in estimating]  # fmt: skip

    def torque() -> list[_Series]:  # Figure 8: control torques
        return [_series(_run_label(r, c), r.t, r.tau, colors[c]) for c, r in runs]

    def figure(
        series: Callable[[], list[_Series]], title: str, ylabel: str, unit: str, **kw: Any
    ) -> Callable[[], Figure]:
        return lambda: _joint_figure(series(), n, t_end, title + where, ylabel, unit, marks,
                                     dpi, **kw)  # fmt: skip

    zero = {"zero_line": True}
    return {
        "fig4_tracking.png": figure(tracking, "Joint angles θ and reference θd", "θ (deg)", "deg"),
        "fig5_error.png": figure(error, "Tracking error e = θ − θd", "e (deg)", "deg", **zero),
        "fig6_estimate.png": figure(estimate, "Lumped uncertainty d_t and its RBFNN estimate D̂",
                                    "d_t, D̂ (N·m)", "N·m", note=note, **zero),
        "fig7_estimation_error.png": figure(estimation_error, "Estimation error d_t − D̂",
                                            "d_t − D̂ (N·m)", "N·m", note=note, **zero),
        "fig8_torque.png": figure(torque, "Control torques τ", "τ (N·m)", "N·m", **zero),
    }  # fmt: skip


def paper_figure_set(
    results: Mapping[str, SimResult],
    fault_onsets: Sequence[float] = (),
    fault_labels: Sequence[str] | None = None,
    *,
    faults: Sequence[Fault] | None = None,
    dpi: float = 120,
) -> dict[str, Figure]:
    """The five figures of :func:`paper_figures` as Figures keyed by file name (not saved)."""
    marks = _fault_lists(fault_onsets, fault_labels, faults)
    return {name: build() for name, build in _figure_builders(results, marks, dpi).items()}


def save_png(fig: Figure, path: Path | str, dpi: float) -> None:
    """``fig.savefig(path, dpi=dpi)``, drawn once instead of twice.

    ``savefig`` draws a figure with a layout engine (ours are constrained) twice: once
    without rendering, only to place the axes, then again to render. Here the layout runs
    on its own, the engine is removed, and ``savefig`` renders once: the same pixels, the
    same file bytes (tests/test_plots.py). The figure keeps its layout and loses its engine:
    ready to save, not to edit. (Where the rcParams give every figure a layout engine,
    removing it brings another back, and savefig draws twice as before.)"""
    engine = fig.get_layout_engine()
    if engine is not None and fig.axes and dpi == fig.dpi:  # as Figure.draw: no axes, no layout
        engine.execute(fig)
        fig.set_layout_engine(None)  # None, not "none": "none" leaves a placeholder engine,
        # and savefig draws twice for any engine
    fig.savefig(path, dpi=dpi)


def paper_figures(
    results: Mapping[str, SimResult],
    out_dir: Path | str,
    fault_onsets: Sequence[float] = (),
    dpi: float = 120,
    *,
    fault_labels: Sequence[str] | None = None,
    faults: Sequence[Fault] | None = None,
    diagnoses: Mapping[str, Any] | None = None,
    progress: bool = False,
) -> list[Path]:
    """Write the paper's Figures 4-8 for ``results`` (controller name -> run) into ``out_dir``.

    - ``fig4_tracking.png``: θ of every controller and θd (black) per joint, deg;
    - ``fig5_error.png``: tracking error θ − θd per joint, deg;
    - ``fig6_estimate.png``: D̂ against d_t per joint for the controllers with an
      estimator (``d_hat`` not all zero), N·m;
    - ``fig7_estimation_error.png``: d_t − D̂ per joint for those controllers, N·m;
    - ``fig8_torque.png``: control torques τ per joint, N·m.

    ``faults=scenario.faults`` marks each fault in the panels of the joints it acts on:
    a dashed line at its onset, a dotted one at its end, labelled. Bare ``fault_onsets``
    (s) are marked on every joint, labelled with ``fault_labels`` (one per onset; "fault"
    if not given). ``diagnoses`` (controller -> :class:`ftcarm.diagnosis.Diagnosis`, or a
    message where there is none) adds ``diagnosis.png``, :func:`diagnosis_overview`.
    ``progress``: a bar (or a line every 10 s) on stderr, one step per figure
    (:class:`ftcarm.feedback.Progress`; silent under ``--quiet``).
    Returns the paths written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    marks = _fault_lists(fault_onsets, fault_labels, faults)
    builders = _figure_builders(results, marks, dpi)
    if diagnoses and any(not isinstance(d, str) for d in diagnoses.values()):
        builders["diagnosis.png"] = lambda: diagnosis_overview(
            {c: results[c] for c in diagnoses}, diagnoses, faults=faults, dpi=dpi
        )
    paths = []
    with Progress(len(builders), "figures", unit="figure", enabled=progress) as bar:
        for name, build in builders.items():
            fig = build()
            path = out / name
            save_png(fig, path, dpi)
            fig.clear()  # not in pyplot's list: freed as soon as it is no longer referenced
            paths.append(path)
            bar.set(len(paths))
    return paths


# ----------------------------------------------------------------------------- one run


def plot_result(
    result: SimResult,
    fault_onsets: Sequence[float] = (),
    ax: Any = None,
    *,
    fault_labels: Sequence[str] | None = None,
    faults: Sequence[Fault] | None = None,
) -> Figure:
    """Overview of one run: rows tracking, error, D̂ against d_t, torque; a column per joint.

    ``ax``: a (4, n) array of Axes to draw into (a new Figure if None).
    Returns the Figure.
    """
    marks = _fault_lists(fault_onsets, fault_labels, faults)
    n = np.asarray(result.q).shape[1]
    if ax is None:
        fig = _new_figure((3.2 * n + 0.8, 9.5), 100)
        axes = fig.subplots(4, n, sharex=True, squeeze=False)
    else:
        axes = np.asarray(ax, dtype=object).reshape(4, -1) if np.size(ax) == 4 * n else None
        if axes is None:
            raise ValueError(f"plot_result needs a (4, {n}) array of Axes, got {np.shape(ax)}")
        fig = axes[0, 0].get_figure()
    t = np.asarray(result.t, dtype=float)
    t_end = float(t[-1])
    color = controller_colors([result.controller])[result.controller]
    rows: list[tuple[str, str, list[_Series]]] = [
        (
            "θ (deg)",
            "deg",
            [
                _series("θd", t, np.degrees(result.q_ref), REFERENCE_COLOR, lw=1.6, zorder=2.5),
                _series("θ", t, np.degrees(result.q), color),
            ],
        ),
        ("e (deg)", "deg", [_series("e = θ − θd", t, np.degrees(result.error), color)]),
        (
            "d_t, D̂ (N·m)",
            "N·m",
            [_series("d_t", t, result.d, REFERENCE_COLOR, zorder=2.5)]
            + ([_series("D̂", t, result.d_hat, color, lw=1.6)] if _has_estimator(result) else []),
        ),
        ("τ (N·m)", "N·m", [_series("τ", t, result.tau, color)]),
    ]
    for i, (ylabel, unit, series) in enumerate(rows):
        for j in range(n):
            a = axes[i, j]
            arrays = [s.draw(a, j) for s in series]
            marked = _mark_faults(a, marks, j + 1, t_end, text=(i == 0))
            title = f"Joint {j + 1}" if i == 0 else ""
            _finish_panel(
                a,
                title,
                ylabel if j == 0 else "",
                unit,
                arrays,
                t_end,
                label_room=marked and i == 0,
                xlabel=(i == 3),
            )
        if ax is None:
            axes[i, -1].legend(
                loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
            )
    status = "" if result.success else f"\n{result.message}"
    smooth = any(s.smooth for _, _, row in rows for s in row)
    note = f"\nchattering traces: light = every sample, solid = {SMOOTH_WINDOW:g} s mean"
    fig.suptitle(
        f"{display_name(result.controller)}, scenario {result.scenario}{status}"
        + (note if smooth else ""),
        fontsize=12,
    )
    return fig


# ----------------------------------------------------------------------------- diagnosis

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
    truth = _series("d (truth, for evaluation only)", t, d, TRUTH_COLOR, lw=0.8, zorder=1.5)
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
        marked = _mark_faults(ax, marks, j + 1, t_end)
        _finish_panel(ax, f"{title}joint {j + 1}", "N·m", "N·m", arrays, t_end, marked)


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
    """One run's diagnosis (:class:`ftcarm.diagnosis.Diagnosis`), a panel per joint: the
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
    n = _n_joints({c: results[c] for c in names})
    t_end = max(float(np.asarray(results[c].t)[-1]) for c in names)
    if faults is not None:
        marks = fault_marks(faults)
    else:
        onsets = sorted({o for c in names for o in diagnoses[c].onsets})
        marks = [FaultMark("fault", o) for o in onsets]
    if len(names) == 1:  # one controller: the joints in two columns, as the paper figures
        cols, rows = (2 if n > 1 else 1), -(-n // 2) if n > 1 else 1
        fig = _new_figure((4.6 * cols + 0.6, 2.7 * rows + 1.6), dpi)
        flat = fig.subplots(rows, cols, squeeze=False).ravel()
        for extra in flat[n:]:
            extra.set_visible(False)
        columns = [flat[:n]]
    else:  # a row per joint, a column per controller
        cols = len(names)
        fig = _new_figure((4.2 * cols + 0.6, 2.5 * n + 1.6), dpi)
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
