"""The panels of ftcarm's figures (:mod:`ftcarm.outputs.plots`,
:mod:`ftcarm.outputs.diagnosis_plots`): a figure on an Agg canvas, never through pyplot; traces that
chatter drawn as a light band of every sample under their moving mean; robust y-limits; the faults
marked on the joints they act on.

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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm.outputs.display import FaultMark, display_name, fault_marks

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ftcarm.components.faults import Fault
    from ftcarm.sim.result import SimResult

SMOOTH_WINDOW = 0.1  # s: moving average drawn over chattering traces
_LW = 1.0  # line width of a trace
_RAW_ALPHA = 0.3  # the light band of every sample under a chattering trace
_CHATTER = 0.03  # a trace chatters if (x - mean) has an RMS over 3 % of its robust span
CLIP_PERCENTILE = 0.5  # robust limits: the [0.5, 99.5] percentiles of a panel's data
_CLIP_SLACK = 0.5  # clip only if the data leave those limits by over 50 % of their span
_LABEL_ROOM = 0.12  # extra headroom (fraction of the y-span) for the fault labels


def new_figure(size: tuple[float, float], dpi: float) -> Figure:
    """A constrained-layout Figure of ``size`` inches on its own Agg canvas (not pyplot's)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def has_estimator(result: SimResult) -> bool:
    """Whether the run's controller estimates d (a D̂ not all zero)."""
    return bool(np.any(np.nan_to_num(np.asarray(result.d_hat)) != 0.0))


def run_label(result: SimResult, name: str) -> str:
    """The controller's name in a legend, marked if its run stopped early."""
    return display_name(name) + ("" if result.success else " (stopped early)")


def moving_mean(t: np.ndarray, x: np.ndarray, window: float = SMOOTH_WINDOW) -> np.ndarray:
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


def chatters(t: np.ndarray, y: np.ndarray) -> bool:
    """Whether any column of ``y`` (N, n) moves much faster than its 0.1 s average."""
    for col in np.atleast_2d(np.asarray(y, dtype=float).T):
        ok = np.isfinite(col)
        if ok.sum() < 8:
            continue
        lo, hi = np.percentile(col[ok], [CLIP_PERCENTILE, 100.0 - CLIP_PERCENTILE])
        span = hi - lo
        if span <= 0:
            continue
        resid = col - moving_mean(t, col)  # NaN within a window of a NaN sample
        resid = resid[np.isfinite(resid)]
        if resid.size and np.sqrt(np.mean(resid**2)) > _CHATTER * span:
            return True
    return False


@dataclass
class Series:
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
            mean = moving_mean(self.t, col)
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


def new_series(label: str, t: Any, y: Any, color: str, **kw: Any) -> Series:
    """A :class:`Series`, drawn smoothed if it chatters (:func:`chatters`; the label says so)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    s = Series(label, t, y, color, **kw)
    s.smooth = chatters(t, y)
    if s.smooth:
        s.label += f", {SMOOTH_WINDOW:g} s mean"
    return s


def robust_limits(
    arrays: Sequence[np.ndarray],
) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """(y-limits, or None to autoscale; the full (min, max) if clipped, else None)."""
    data = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.empty(0)
    data = data[np.isfinite(data)]
    if data.size == 0:
        return None, None
    full_lo, full_hi = float(data.min()), float(data.max())
    lo, hi = np.percentile(data, [CLIP_PERCENTILE, 100.0 - CLIP_PERCENTILE])
    span = float(hi - lo)
    if span <= 0.0:
        return None, None
    if full_lo >= lo - _CLIP_SLACK * span and full_hi <= hi + _CLIP_SLACK * span:
        return None, None
    pad = 0.1 * span
    return (float(lo - pad), float(hi + pad)), (full_lo, full_hi)


def finish_panel(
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
    ylim, full = robust_limits(arrays)
    if ylim is not None and full is not None:
        ax.set_ylim(*ylim)
        title += f" [y clipped: data span {full[0]:.3g} to {full[1]:.3g} {unit}]"
    if label_room:
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + _LABEL_ROOM * (hi - lo))
    ax.set_title(title, fontsize=10)
    return full is not None


def mark_faults(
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


def fault_list(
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


def joint_count(results: Mapping[str, SimResult]) -> int:
    """The joints of the runs (one number for all, else ValueError)."""
    ns = {np.asarray(r.q).shape[1] for r in results.values()}
    if len(ns) != 1:
        raise ValueError(f"results have different numbers of joints: {sorted(ns)}")
    return ns.pop()


def panel_title(j: int) -> str:
    """``(a) Joint 1``, ... for joint index ``j``."""
    return f"({chr(ord('a') + j)}) Joint {j + 1}" if j < 26 else f"Joint {j + 1}"


def raw_band_handle(color: str = "0.45") -> Any:
    """A legend entry for the light band of every sample."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color=color, lw=4, alpha=_RAW_ALPHA + 0.1, label="every sample")
