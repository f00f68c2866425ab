"""Figures of simulation results: the paper's Figures 4-8 and a one-run overview.

``paper_figures(results, out_dir, ...)`` writes ``fig4_tracking.png`` ..
``fig8_torque.png`` (docs/paper.md §6.6);
``plot_result(result)`` draws tracking, error, estimate and torque of one run
(``SimResult.plot()`` calls it).

Figures are :class:`matplotlib.figure.Figure` objects on an Agg canvas, never
made through ``pyplot``: nothing enters pyplot's list of open figures, so
nothing is left open, and no backend is picked for the user's session. The
core modules never import this one.

The panels, their readability conventions (chattering traces, robust limits, fault
marks) are in :mod:`ftcarm.outputs.plot_panels`; the diagnosis figures in
:mod:`ftcarm.outputs.diagnosis_plots` (:func:`diagnosis_figure`, :func:`diagnosis_overview`,
importable from here too).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm.feedback import Progress
from ftcarm.outputs.diagnosis_plots import diagnosis_figure, diagnosis_overview
from ftcarm.outputs.display import REFERENCE_COLOR, FaultMark, controller_colors, display_name
from ftcarm.outputs.plot_panels import (
    CLIP_PERCENTILE,
    SMOOTH_WINDOW,
    Series,
    fault_list,
    finish_panel,
    has_estimator,
    joint_count,
    mark_faults,
    new_figure,
    new_series,
    panel_title,
    raw_band_handle,
    run_label,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ftcarm.components.faults import Fault
    from ftcarm.sim.result import SimResult

FIGURE_FILES = (
    "fig4_tracking.png",
    "fig5_error.png",
    "fig6_estimate.png",
    "fig7_estimation_error.png",
    "fig8_torque.png",
)


# ----------------------------------------------------------------------------- paper figures


def _joint_figure(
    series: Sequence[Series],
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
    fig = new_figure((10.0, 3.4 * -(-n // 2) + 0.6), dpi)
    ncols = 2 if n > 1 else 1
    grid = fig.subplots(-(-n // ncols), ncols, squeeze=False).ravel()  # every panel its own ticks
    for extra in grid[n:]:
        extra.set_visible(False)
    clipped = False
    for j, ax in enumerate(grid[:n]):
        arrays = [s.draw(ax, j) for s in series]
        if zero_line:
            ax.axhline(0.0, color="0.5", lw=0.6, zorder=2)
        marked = mark_faults(ax, marks, j + 1, t_end)
        clipped |= finish_panel(ax, panel_title(j), ylabel, unit, arrays, t_end, marked)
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
        handles.append(raw_band_handle())
        names.append("every sample (light)")
        suptitle += (
            f"\nchattering traces: light = every sample, solid = {SMOOTH_WINDOW:g} s moving mean"
        )
    if clipped:
        suptitle += f"\ny-axes marked 'clipped' show the {CLIP_PERCENTILE:g}-"
        suptitle += f"{100 - CLIP_PERCENTILE:g} percentile range of the data"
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
    n = joint_count(results)
    t_end = max(float(np.asarray(r.t)[-1]) for r in results.values())
    colors = controller_colors(results)
    scen = sorted({r.scenario for r in results.values()})
    where = f" — scenario {', '.join(scen)}"
    runs = list(results.items())
    estimating = [(c, r) for c, r in runs if has_estimator(r)]
    note = None if estimating else "no controller has an estimator (D̂ ≡ 0)"

    def tracking() -> list[Series]:  # Figure 4: θ and θd; the reference once per distinct q_ref
        series: list[Series] = []
        refs: list[np.ndarray] = []
        for _, r in runs:
            if not any(np.array_equal(r.q_ref, x) for x in refs):
                refs.append(np.asarray(r.q_ref))
                label = "θd (reference)" if not series else f"θd, {r.scenario}"
                series.append(
                    new_series(label, r.t, np.degrees(r.q_ref), REFERENCE_COLOR, lw=1.8, zorder=2.5)
                )
        return series + [new_series(run_label(r, c), r.t, np.degrees(r.q), colors[c])
                         for c, r in runs]  # fmt: skip

    def error() -> list[Series]:  # Figure 5: tracking error
        return [new_series(run_label(r, c), r.t, np.degrees(r.error), colors[c]) for c, r in runs]

    def estimate() -> list[Series]:  # Figure 6: D̂ against d_t, the controllers with one
        single = len(estimating) == 1
        series: list[Series] = []
        for c, r in estimating:
            name = display_name(c)
            d_color = REFERENCE_COLOR if single else colors[c]
            d_label = "d_t (lumped uncertainty)" if single else f"d_t, {name}"
            ls = "-" if single else "--"
            series.append(new_series(d_label, r.t, r.d, d_color, ls=ls, zorder=2.5))
            series.append(new_series(f"D̂, {name}", r.t, r.d_hat, colors[c], lw=1.6))
        return series

    def estimation_error() -> list[Series]:  # Figure 7: d_t - D̂
        return [new_series(f"d_t − D̂, {display_name(c)}", r.t, r.estimation_error, colors[c])
                for c, r in estimating]  # fmt: skip

    def torque() -> list[Series]:  # Figure 8: control torques
        return [new_series(run_label(r, c), r.t, r.tau, colors[c]) for c, r in runs]

    def figure(
        series: Callable[[], list[Series]], title: str, ylabel: str, unit: str, **kw: Any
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
    marks = fault_list(fault_onsets, fault_labels, faults)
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
    if not given). ``diagnoses`` (controller -> :class:`ftcarm.analysis.diagnosis.Diagnosis`, or a
    message where there is none) adds ``diagnosis.png``, :func:`diagnosis_overview`.
    ``progress``: a bar (or a line every 10 s) on stderr, one step per figure
    (:class:`ftcarm.feedback.Progress`; silent under ``--quiet``).
    Returns the paths written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    marks = fault_list(fault_onsets, fault_labels, faults)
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
    marks = fault_list(fault_onsets, fault_labels, faults)
    n = np.asarray(result.q).shape[1]
    if ax is None:
        fig = new_figure((3.2 * n + 0.8, 9.5), 100)
        axes = fig.subplots(4, n, sharex=True, squeeze=False)
    else:
        axes = np.asarray(ax, dtype=object).reshape(4, -1) if np.size(ax) == 4 * n else None
        if axes is None:
            raise ValueError(f"plot_result needs a (4, {n}) array of Axes, got {np.shape(ax)}")
        fig = axes[0, 0].get_figure()
    t = np.asarray(result.t, dtype=float)
    t_end = float(t[-1])
    color = controller_colors([result.controller])[result.controller]
    rows: list[tuple[str, str, list[Series]]] = [
        (
            "θ (deg)",
            "deg",
            [
                new_series("θd", t, np.degrees(result.q_ref), REFERENCE_COLOR, lw=1.6, zorder=2.5),
                new_series("θ", t, np.degrees(result.q), color),
            ],
        ),
        ("e (deg)", "deg", [new_series("e = θ − θd", t, np.degrees(result.error), color)]),
        (
            "d_t, D̂ (N·m)",
            "N·m",
            [new_series("d_t", t, result.d, REFERENCE_COLOR, zorder=2.5)]
            + ([new_series("D̂", t, result.d_hat, color, lw=1.6)] if has_estimator(result) else []),
        ),
        ("τ (N·m)", "N·m", [new_series("τ", t, result.tau, color)]),
    ]
    for i, (ylabel, unit, series) in enumerate(rows):
        for j in range(n):
            a = axes[i, j]
            arrays = [s.draw(a, j) for s in series]
            marked = mark_faults(a, marks, j + 1, t_end, text=(i == 0))
            title = f"Joint {j + 1}" if i == 0 else ""
            finish_panel(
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


__all__ = [
    "FIGURE_FILES",
    "diagnosis_figure",
    "diagnosis_overview",
    "paper_figure_set",
    "paper_figures",
    "plot_result",
    "save_png",
]
