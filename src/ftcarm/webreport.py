"""One self-contained, interactive HTML report of a results folder: ``report.html``.

``write_report(folder)`` (``ftcarm report DIR``, or ``--report`` on ``ftcarm run``
and ``ftcarm sweep``) reads what a run or a sweep wrote and writes one HTML file
that needs nothing else at view time: plotly.js is embedded once, every number is
embedded, and nothing is fetched from the network (docs/report.md).

- A run's folder: the scenario (name, description, source, ``scenario.toml``),
  Table 2 and the per-phase table from ``summary.json``; time plots of θ against
  θd, the error, τ, d_t and D̂ (one row per quantity, one column per joint, one
  linked time axis, each fault's onset and end marked on the joints it acts on); the
  tool's path x, y, z against x_d; and the arm in 3D (any arm: its links parent ->
  child, so a branching tree too), animated over time (slider, play), the time and
  the faults active then in its title. Hovering or clicking a time in any time plot
  moves the 3D view to that time. Faults are described by
  :class:`ftcarm.display.FaultMark`, as in the figures and the animation.
- A sweep's folder: the status counts, box plots of RMSE per joint and
  controller (overall and per phase), and parameter-against-RMSE scatter plots.

Why Plotly: a maintained library (plotly.py and plotly.js, MIT) whose figures
zoom, pan and hover in the browser with no server, whose 3D scenes and animation
frames are built in, and whose whole JavaScript bundle can be inlined in one
file, so a report is one file to mail or archive. Its Python side turns NumPy
arrays into compact base64 typed arrays. The price is the bundle, about 4.8 MB,
once per report; the data are kept small beside it (at most
:data:`MAX_POINTS` points per trace, :data:`MAX_FRAMES` animation frames).

The report is an ftcarm output: in a run's folder it is written through
:mod:`ftcarm.outdir` and listed in ``manifest.json``; in a sweep's folder it is
one of the names the sweep owns (:meth:`ftcarm.sweep.Store.outputs`), written
beside its place and renamed in. Plotly is imported only when a report is built.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import outdir
from .errors import ConfigError
from .feedback import Progress

REPORT = "report.html"
RUN_PLOTS = 3  # a run's report: time plots, task space, the arm in 3D
SWEEP_PLOTS = 3  # a sweep's: box plots, per-phase box plots, scatter plots (where it has them)
MAX_POINTS = 3000  # per time trace: the runs are subsampled to at most this many samples
MAX_FRAMES = 300  # of the 3D animation
REFERENCE = "#000000"
_TAB = {
    "tab:blue": "#1f77b4", "tab:orange": "#ff7f0e", "tab:green": "#2ca02c",
    "tab:red": "#d62728", "tab:purple": "#9467bd", "tab:brown": "#8c564b",
    "tab:olive": "#bcbd22", "tab:cyan": "#17becf",
}  # fmt: skip
_FAULT_LINE = {"color": "#7f7f7f", "dash": "dash", "width": 1}


def write_report(folder: str | Path, progress: bool = False) -> Path:
    """Write ``folder/report.html`` for a run's or a sweep's results folder; return its path.

    Any other folder is a ConfigError (one line in the CLI). ``progress``: a bar (or a line
    every 10 s) on stderr, one step per plot (:class:`ftcarm.feedback.Progress`; silent under
    ``--quiet``)."""
    folder = Path(folder)
    manifest = outdir.read_manifest(folder) if folder.is_dir() else None
    kind = outdir.manifest_kind(manifest)
    if kind == "run":
        return _write_run(folder, progress)
    if kind == "sweep":
        return _write_sweep(folder, progress)
    if not folder.exists():
        raise ConfigError(folder, "", "does not exist")
    if kind is not None:  # another command's folder (ftcarm tune): no report of its own
        raise ConfigError(
            folder, "", f"is a results folder of `ftcarm {kind}`, which has no report; a report "
            "is written for the folders of `ftcarm run`, `ftcarm compare` and `ftcarm sweep`",
        )  # fmt: skip
    raise ConfigError(
        folder, "", "is not a results folder of `ftcarm run` or `ftcarm sweep` (no ftcarm manifest)"
    )


def _write_run(folder: Path, progress: bool) -> Path:
    from .report import read_results

    run = read_results(folder)
    with Progress(RUN_PLOTS, "report", unit="plot", enabled=progress) as bar:
        text = run_report_html(run, bar.update)
    outdir.write_run_files(
        folder, [REPORT], lambda staging: (staging / REPORT).write_text(text, encoding="utf-8")
    )
    return folder / REPORT


def _write_sweep(folder: Path, progress: bool) -> Path:
    from .sweep import _atomic_text

    with Progress(SWEEP_PLOTS, "report", unit="plot", enabled=progress) as bar:
        text = sweep_report_html(folder, bar.update)
    path = folder / REPORT
    try:
        _atomic_text(text, path)
    except OSError as exc:
        raise outdir.os_error(folder, exc) from None
    return path


# --------------------------------------------------------------------------- helpers


def _nothing(count: int) -> None:
    """The default progress callback: nothing to report to."""


def color(controller: str, index: int) -> str:
    from .display import OTHER_COLORS, own_colour

    name = own_colour(controller) or OTHER_COLORS[index % len(OTHER_COLORS)]
    return _TAB.get(name, name)


def display(controller: str) -> str:
    from .display import display_name

    return display_name(controller)


def subsample(n: int, most: int) -> np.ndarray:
    """Indices of evenly strided samples of ``n``, at most ``most + 1`` (``most`` intervals),
    the first and the last included: 3001 samples (30 s at 10 ms) stay 3001 for 3000."""
    step = max(1, math.ceil((n - 1) / most))
    idx = np.arange(0, n, step)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _f4(a: Any) -> np.ndarray:
    """Float32 for the page: half the bytes, still 7 digits for hover."""
    return np.ascontiguousarray(a, dtype=np.float32)


def _typed(a: Any) -> dict[str, str]:
    """``a`` as float32 in plotly.js's base64 typed-array form, as plotly.py embeds arrays."""
    return {"dtype": "f4", "bdata": base64.b64encode(_f4(a).tobytes()).decode("ascii")}


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], cls: str = "") -> str:
    th = "".join(f"<th>{_esc(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>'


def _details(title: str, text: str) -> str:
    return f"<details><summary>{_esc(title)}</summary><pre>{_esc(text)}</pre></details>"


def _plot(
    div_id: str,
    fig: Any,
    extra: dict[str, Any] | None = None,
    height: int = 0,
    share_x: bool = False,
    frames: list[dict[str, Any]] | None = None,
) -> str:
    """A div and its figure as JSON in a script tag, rendered by the page's script.

    ``share_x``: the first trace's ``x`` (the time axis) is embedded once, as ``extra.x``,
    and the page's script gives it back to every trace that had the same (half the bytes).
    ``frames``: the figure's animation frames as plain dicts (arrays as :func:`_typed`),
    set beside the figure, not validated by plotly.py."""
    from plotly.io.json import to_json_plotly

    data = fig.to_plotly_json()  # arrays as base64 typed-array specs already
    if frames is not None:
        data["frames"] = frames
    extra = dict(extra or {})
    if share_x and data["data"]:
        x = data["data"][0].get("x")
        for trace in data["data"]:
            if trace.get("x") == x:
                del trace["x"]
        extra["x"] = x
    spec = to_json_plotly({"fig": data, "extra": extra})
    spec = spec.replace("</", "<\\/")  # no "</script>" inside the tag (valid JSON escape)
    style = f' style="height:{height}px"' if height else ""
    return (
        f'<div class="plot" id="{div_id}"{style}></div>\n'
        f'<script type="application/json" data-plot="{div_id}">{spec}</script>'
    )


def _mark_faults(
    fig: Any, marks: Sequence[Any], rows: int, cols: int, t_end: float, joints: bool
) -> None:
    """Vertical lines at the fault onsets (dashed) and ends (dotted) in [0, t_end], labels
    on the top row (``"friction"``, ``"torque_bias ends"``). ``joints``: the columns are
    the joints (column c is joint c), and a fault is marked only in those it acts on.

    The lines and labels are what ``fig.add_vline(..., row, col, annotation_text=...)``
    makes, set in one go: each ``add_vline`` validates every shape already there, which
    made the marks of a 6-joint arm's report take seconds (quadratic in their number)."""
    shapes, notes = [], []
    for m in marks:
        for t, dash, label in ((m.onset, "dash", m.label), (m.end, "dot", f"{m.label} ends")):
            if not (math.isfinite(t) and 0.0 <= t <= t_end):
                continue
            for r in range(1, rows + 1):
                for c in range(1, cols + 1):
                    if joints and not m.acts_on(c):
                        continue
                    sub = fig.get_subplot(r, c)
                    x, y = (a.plotly_name.replace("axis", "") for a in (sub.xaxis, sub.yaxis))
                    line = {**_FAULT_LINE, "dash": dash}
                    shapes.append({"type": "line", "x0": t, "x1": t, "xref": x, "y0": 0, "y1": 1,
                                   "yref": f"{y} domain", "line": line})  # fmt: skip
                    if r == 1:
                        notes.append({"text": label, "x": t, "xref": x, "xanchor": "left",
                                      "y": 1, "yref": f"{y} domain", "yanchor": "top",
                                      "showarrow": False, "font": {"size": 10}})  # fmt: skip
    fig.update_layout(shapes=[*fig.layout.shapes, *shapes],
                      annotations=[*fig.layout.annotations, *notes])  # fmt: skip


# --------------------------------------------------------------------------- run report


def run_report_html(run: Any, done: Callable[[int], None] = _nothing) -> str:
    """The report of a run's folder read by :func:`ftcarm.report.read_results`; ``done(1)``
    after each of its :data:`RUN_PLOTS` plots."""
    from .display import fault_marks

    sc, summary, logs = run.scenario, run.summary, run.logs
    marks = fault_marks(sc.faults)
    names = list(logs)
    folder = Path(run.path)
    info = summary.get("run", {})
    parts = [f"<h1>ftcarm report: scenario <code>{_esc(sc.name)}</code></h1>"]
    parts.append(f'<p class="lead">{_esc(sc.description)}</p>')
    facts = [
        ("source", summary.get("source", sc.source)),
        ("folder", str(folder.resolve())),
        ("arm", f"{sc.arm.name} ({sc.arm.n} joints)"),
        ("controllers", ", ".join(display(c) for c in names)),
        ("duration", f"{sc.simulation.duration:g} s, sample time {sc.simulation.sample_time:g} s"),
        ("faults", "; ".join(m.describe() for m in marks) or "none"),
        ("ftcarm", f"{info.get('ftcarm_version', '?')}, {info.get('time', '?')}"),
        ("command", info.get("command", "?")),
        ("platform", f"{info.get('platform', '?')}, {info.get('processor', '?')}"),
    ]
    parts.append(_table(["", ""], [[k, v] for k, v in facts], "facts"))
    for name in ("scenario.toml", "arm.toml"):
        if (folder / name).is_file():
            parts.append(_details(name, (folder / name).read_text(encoding="utf-8")))
    parts.append('<h2 id="table2">Table 2: RMSE per joint, eq. (31)</h2>')
    parts.append(_table2(summary, names, sc.arm.n))
    parts.append('<h2 id="phases">RMSE (deg) per phase</h2>')
    parts.append(_phase_table(summary, names, sc.arm.n))
    est = _estimate_table(summary, names, sc.arm.n)
    if est:
        parts.append("<h2>How D̂ follows d_t after the first fault</h2>" + est)
    hint = (
        "Drag to zoom (all time axes move together), double-click to reset; hover or click a "
        "time to move the 3D arm there; click a legend entry to hide a trace."
    )
    n_samples = len(next(iter(logs.values())).t)
    step = int(np.diff(subsample(n_samples, MAX_POINTS)[:2])[0]) if n_samples > 1 else 1
    if step > 1:
        hint += f" Every {step}th of the {n_samples} samples is drawn; the CSVs hold them all."
    parts.append(f'<h2 id="time">Joints over time</h2><p class="hint">{hint}</p>')
    fig = _time_figure(sc, logs, marks)
    parts.append(_plot("plot-time", fig, {"link": True}, fig.layout.height, True))
    done(1)
    parts.append('<h2 id="task">Tool path in task space</h2>')
    fig = _task_figure(sc, logs, marks)
    parts.append(_plot("plot-task", fig, {"link": True}, fig.layout.height, True))
    done(1)
    parts.append('<h2 id="arm3d">The arm in 3D</h2>')
    fig, times, frames = _arm_figure(sc, logs, marks)
    parts.append(_plot("plot-3d", fig, {"frame_times": times}, fig.layout.height, frames=frames))
    done(1)
    return _page(f"scenario {sc.name}", "\n".join(parts))


def _table2(summary: dict[str, Any], names: list[str], n: int) -> str:
    ctrl = summary["controllers"]
    paper = summary.get("paper_table2", {}).get("rmse_deg", {})
    head = ["Joint"] + [f"{display(c)} (deg)" for c in names]
    head += [f"paper {display(c)}" for c in names if c in paper]
    head += [f"{display(c)} (rad)" for c in names]
    rows = []
    for j in range(n):
        row = [str(j + 1)] + [f"{ctrl[c]['rmse_deg'][j]:.4f}" for c in names]
        row += [f"{paper[c][j]:.4f}" for c in names if c in paper]
        row += [f"{ctrl[c]['rmse_rad'][j]:.5f}" for c in names]
        rows.append(row)
    note = (
        '<p class="hint">The paper\'s columns are its own, unpublished arm: a reference for '
        "the shape, not the numbers.</p>"
        if paper
        else ""
    )
    return _table(head, rows, "num") + note


def _phase_table(summary: dict[str, Any], names: list[str], n: int) -> str:
    ctrl = summary["controllers"]
    phases = ctrl[names[0]].get("phases", [])
    rows = []
    for k, ph in enumerate(phases):
        last = k == len(phases) - 1
        label = f"[{ph['t0']:g}, {ph['t1']:g}{']' if last else ')'}"
        for c in names:
            vals = ctrl[c]["phases"][k]["rmse_deg"]
            rows.append([label, display(c)] + [f"{v:.4f}" for v in vals])
    return _table(["Phase", "Controller"] + [f"J{j + 1}" for j in range(n)], rows, "num")


def _estimate_table(summary: dict[str, Any], names: list[str], n: int) -> str:
    rows = []
    for c in names:
        est = summary["controllers"][c].get("estimate")
        if not est:
            continue
        rows.append([display(c), "correlation of D̂ with d_t"]
                    + [f"{v:.3f}" for v in est["correlation"]])  # fmt: skip
        rows.append([display(c), "RMS of d_t − D̂ (N·m)"]
                    + [f"{v:.3f}" for v in est["rms_estimation_error"]])  # fmt: skip
        rows.append([display(c), "RMS of d_t (N·m)"] + [f"{v:.3f}" for v in est["rms_d"]])
    if not rows:
        return ""
    return _table(["Controller", "from the first fault on"]
                  + [f"J{j + 1}" for j in range(n)], rows, "num")  # fmt: skip


def _time_figure(sc: Any, logs: dict[str, Any], marks: Sequence[Any]) -> Any:
    from plotly.subplots import make_subplots

    n = sc.arm.n
    rows = [
        ("θ and θd (deg)", "tracking"), ("error θ − θd (deg)", "error"),
        ("τ (N·m)", "torque"), ("d_t and D̂ (N·m)", "uncertainty"),
    ]  # fmt: skip
    fig = make_subplots(
        rows=len(rows), cols=n, shared_xaxes=True, vertical_spacing=0.045,
        horizontal_spacing=0.04, column_titles=[f"joint {j + 1}" for j in range(n)],
        row_titles=[r[0] for r in rows],
    )  # fmt: skip
    first = next(iter(logs.values()))
    idx = subsample(len(first.t), MAX_POINTS)
    t = _f4(first.t[idx])
    shown: set[str] = set()

    def add(row: int, j: int, y: np.ndarray, name: str, group: str, **line: Any) -> None:
        fig.add_scatter(
            x=t, y=_f4(y), name=name, legendgroup=group, showlegend=group not in shown,
            mode="lines", line={"width": 1.2, **line}, row=row, col=j + 1,
        )  # fmt: skip
        shown.add(group)

    for j in range(n):
        add(1, j, np.degrees(first.q_ref[idx, j]), "θd (reference)", "ref",
            color=REFERENCE, dash="dot")  # fmt: skip
        for k, (c, res) in enumerate(logs.items()):
            col = color(c, k)
            add(1, j, np.degrees(res.q[idx, j]), display(c), c, color=col)
            add(2, j, np.degrees(res.q[idx, j] - res.q_ref[idx, j]), display(c), c, color=col)
            add(3, j, res.tau[idx, j], display(c), c, color=col)
            add(4, j, res.d[idx, j], f"{display(c)}: d_t", f"{c}:d", color=col, width=1.0)
            if np.any(res.d_hat):
                add(4, j, res.d_hat[idx, j], f"{display(c)}: D̂", f"{c}:dhat",
                    color="#2ca02c" if col != "#2ca02c" else "#9467bd", width=1.4)  # fmt: skip
    T = float(first.t[-1])
    _mark_faults(fig, marks, len(rows), n, T, joints=True)
    fig.update_xaxes(matches="x", showspikes=True, spikemode="across", spikethickness=1,
                     hoverformat=".3f")  # fmt: skip
    fig.update_xaxes(title_text="t (s)", row=len(rows))
    fig.update_yaxes(hoverformat=".4g")
    fig.update_annotations(font_size=11)
    fig.update_layout(
        height=240 * len(rows) + 80, hovermode="x", template="plotly_white",
        margin={"l": 50, "r": 40, "t": 40, "b": 40},
        legend={"orientation": "h", "y": -0.05},
    )  # fmt: skip
    return fig


def _task_figure(sc: Any, logs: dict[str, Any], marks: Sequence[Any]) -> Any:
    from plotly.subplots import make_subplots

    first = next(iter(logs.values()))
    idx = subsample(len(first.t), MAX_POINTS)
    t = _f4(first.t[idx])
    ref = sc.arm.tool_position(first.q_ref[idx])
    titles = ["x (m)", "y (m)", "z (m)", "|x − x_d| (mm)"]
    fig = make_subplots(rows=1, cols=4, horizontal_spacing=0.05, subplot_titles=titles)
    for a in range(3):
        fig.add_scatter(
            x=t, y=_f4(ref[:, a]), name="x_d (reference)", legendgroup="ref",
            showlegend=a == 0, mode="lines", line={"color": REFERENCE, "dash": "dot", "width": 1.2},
            row=1, col=a + 1,
        )  # fmt: skip
    for k, (c, res) in enumerate(logs.items()):
        p = sc.arm.tool_position(res.q[idx])
        for a in range(3):
            fig.add_scatter(
                x=t, y=_f4(p[:, a]), name=display(c), legendgroup=c, showlegend=a == 0,
                mode="lines", line={"color": color(c, k), "width": 1.2}, row=1, col=a + 1,
            )  # fmt: skip
        err = 1e3 * np.linalg.norm(p - ref, axis=1)
        fig.add_scatter(
            x=t, y=_f4(err), name=display(c), legendgroup=c, showlegend=False, mode="lines",
            line={"color": color(c, k), "width": 1.2}, row=1, col=4,
        )  # fmt: skip
    _mark_faults(fig, marks, 1, 4, float(first.t[-1]), joints=False)
    fig.update_xaxes(matches="x", title_text="t (s)", hoverformat=".3f")
    fig.update_yaxes(hoverformat=".4g")
    fig.update_layout(
        height=360, hovermode="x", template="plotly_white",
        margin={"l": 50, "r": 20, "t": 50, "b": 40}, legend={"orientation": "h", "y": -0.2},
    )  # fmt: skip
    return fig


def _arm_figure(
    sc: Any, logs: dict[str, Any], marks: Sequence[Any]
) -> tuple[Any, list[float], list[dict[str, Any]]]:
    """The arms (one per controller) with the tool paths, their frames over time (plain
    dicts, for :func:`_plot`) and the frames' times. An arm is its links drawn parent ->
    child (:func:`ftcarm.display.link_polyline`: one line with gaps where a tree branches),
    a marker at the base, each joint and the tool."""
    import plotly.graph_objects as go

    from .display import active_faults, link_path, link_polyline

    first = next(iter(logs.values()))
    fidx = subsample(len(first.t), MAX_FRAMES)
    times = [round(float(x), 6) for x in first.t[fidx]]
    pidx = subsample(len(first.t), MAX_POINTS)
    points = {c: sc.arm.link_points(res.q[fidx]) for c, res in logs.items()}  # (F, n+2, 3)
    parents = sc.arm.link_parents
    lines = {c: link_polyline(p, parents) for c, p in points.items()}  # (F, L, 3)
    ref_path = sc.arm.tool_position(first.q_ref[pidx])
    paths = {c: sc.arm.tool_position(res.q[pidx]) for c, res in logs.items()}
    every = np.concatenate([*(p.reshape(-1, 3) for p in points.values()), ref_path,
                            *paths.values()])  # fmt: skip
    centre = (every.max(axis=0) + every.min(axis=0)) / 2
    half = 0.55 * float(np.max(every.max(axis=0) - every.min(axis=0))) or 0.5
    tool = len(parents) - 1
    sizes = [7 if k == 0 else 8 if k == tool else 5 for k in link_path(parents).tolist()]

    def arms(k: int) -> list[dict[str, Any]]:
        """The arms at frame ``k``: only the points (the style stays the trace's)."""
        return [{"type": "scatter3d", "x": _typed(p[k, :, 0]), "y": _typed(p[k, :, 1]),
                 "z": _typed(p[k, :, 2])} for p in lines.values()]  # fmt: skip

    def title(k: int) -> str:
        return f"t = {times[k]:.2f} s · active faults: {active_faults(marks, times[k])}"

    data = []
    for i, (c, p) in enumerate(lines.items()):
        data.append(go.Scatter3d(
            x=_f4(p[0, :, 0]), y=_f4(p[0, :, 1]), z=_f4(p[0, :, 2]), name=f"{display(c)} arm",
            mode="lines+markers", legendgroup=c, line={"color": color(c, i), "width": 7},
            marker={"size": sizes, "color": color(c, i)},
            hovertemplate="%{x:.3f}, %{y:.3f}, %{z:.3f} m<extra>" + display(c) + "</extra>",
        ))  # fmt: skip
    data.append(go.Scatter3d(
        x=_f4(ref_path[:, 0]), y=_f4(ref_path[:, 1]), z=_f4(ref_path[:, 2]),
        name="x_d path (reference)", mode="lines", hoverinfo="skip",
        line={"color": REFERENCE, "width": 2, "dash": "dash"},
    ))  # fmt: skip
    for i, (c, p) in enumerate(paths.items()):
        data.append(go.Scatter3d(
            x=_f4(p[:, 0]), y=_f4(p[:, 1]), z=_f4(p[:, 2]), name=f"{display(c)} tool path",
            mode="lines", line={"color": color(c, i), "width": 2}, opacity=0.6,
            hoverinfo="skip", legendgroup=c,
        ))  # fmt: skip
    arm_traces = list(range(len(points)))
    frames = [
        {"name": str(k), "data": arms(k), "traces": arm_traces,
         "layout": {"title": {"text": title(k)}}}
        for k in range(len(times))
    ]  # fmt: skip
    duration = max(30, round(1000 * (times[-1] - times[0]) / max(1, len(times) - 1)))
    still = {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
             "transition": {"duration": 0}}  # fmt: skip
    steps = [
        {"method": "animate", "label": f"{t:.1f}", "args": [[str(k)], still]}
        for k, t in enumerate(times)
    ]
    play = {"frame": {"duration": duration, "redraw": True}, "fromcurrent": True,
            "transition": {"duration": 0}, "mode": "immediate"}  # fmt: skip
    axis = {"showbackground": True, "backgroundcolor": "#f4f4f8"}
    fig = go.Figure(data=data)
    fig.update_layout(
        title={"text": title(0), "x": 0.02, "font": {"size": 14}},
        height=720, template="plotly_white", uirevision="arm",
        margin={"l": 10, "r": 10, "t": 50, "b": 10},
        scene={
            "aspectmode": "cube",
            "xaxis": {**axis, "title": "x (m)", "range": [centre[0] - half, centre[0] + half]},
            "yaxis": {**axis, "title": "y (m)", "range": [centre[1] - half, centre[1] + half]},
            "zaxis": {**axis, "title": "z (m)", "range": [centre[2] - half, centre[2] + half]},
        },
        updatemenus=[{
            "type": "buttons", "direction": "left", "x": 0.02, "y": 0.02, "xanchor": "left",
            "yanchor": "bottom", "pad": {"r": 10, "t": 10},
            "buttons": [
                {"label": "▶ play", "method": "animate", "args": [None, play]},
                {"label": "❚❚ pause", "method": "animate", "args": [[None], still]},
            ],
        }],
        sliders=[{
            "active": 0, "steps": steps, "x": 0.2, "len": 0.78, "y": 0.02, "yanchor": "bottom",
            "currentvalue": {"prefix": "t = ", "suffix": " s"}, "pad": {"t": 10},
        }],
        legend={"x": 0.01, "y": 0.95},
    )  # fmt: skip
    return fig, times, frames


# --------------------------------------------------------------------------- sweep report


def sweep_report_html(folder: Path, done: Callable[[int], None] = _nothing) -> str:
    """The report of a sweep's folder: manifest.json, results.parquet, sweep.toml;
    ``done(1)`` after each of its :data:`SWEEP_PLOTS` plots (also one it has no data for)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .sweep import MANIFEST, RESULTS
    from .sweep_report import STATUSES, SUMMARY

    manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    try:
        table = pq.read_table(folder / RESULTS)
    except Exception as exc:
        raise ConfigError(folder / RESULTS, "", f"cannot read the sweep's results: {exc}") from None
    cols = table.column_names
    if "controller" not in cols or "status" not in cols:
        raise ConfigError(folder / RESULTS, "", "is not a sweep's results table")
    # the parameters, and a [draw]'s numeric columns (fault_onset, ...; not fault_kind)
    params = [c for c in cols[cols.index("controller") + 1 : cols.index("status")]
              if pa.types.is_integer(table.schema.field(c).type)
              or pa.types.is_floating(table.schema.field(c).type)]  # fmt: skip
    joints = sorted(int(c[len("rmse_deg_j"):]) for c in cols if c.startswith("rmse_deg_j")
                    and c[len("rmse_deg_j"):].isdigit())  # fmt: skip
    if not joints and "rmse_deg_1" in cols:  # results format 2 (ftcarm.sweep.FORMAT)
        raise ConfigError(folder / RESULTS, "", "was written by an older ftcarm (columns "
                          "rmse_deg_1 ..., now rmse_deg_j1 ...): run the sweep again with "
                          "--fresh")  # fmt: skip
    ctrl_col = np.asarray(table["controller"].to_pylist(), dtype=object)
    status = np.asarray(table["status"].to_pylist(), dtype=object)
    run = table["run"].to_numpy()
    controllers = list(dict.fromkeys(ctrl_col.tolist()))
    name = manifest.get("sweep", folder.name)
    parts = [f"<h1>ftcarm report: sweep <code>{_esc(name)}</code></h1>"]
    facts = [
        ("source", manifest.get("source", "?")), ("folder", str(folder.resolve())),
        ("spec hash", manifest.get("spec_hash", "?")), ("created", manifest.get("created", "?")),
        ("runs", str(len(set(run.tolist())))),
        ("controllers", ", ".join(display(c) for c in controllers)),
        ("parameters", ", ".join(params) or "none"),
    ]  # fmt: skip
    parts.append(_table(["", ""], [[k, v] for k, v in facts], "facts"))
    for fname in ("sweep.toml", "scenario.toml", SUMMARY):
        if (folder / fname).is_file():
            parts.append(_details(fname, (folder / fname).read_text(encoding="utf-8")))
    statuses = list(STATUSES) + sorted(set(status.tolist()) - set(STATUSES))
    rows = [[display(c)] + [str(int(np.sum((ctrl_col == c) & (status == s)))) for s in statuses]
            for c in controllers]  # fmt: skip
    parts.append('<h2 id="status">Status of the runs</h2>')
    parts.append(_table(["Controller", *statuses], rows, "num status"))
    parts.append('<p class="hint">The plots below show the runs that finished (status "ok").</p>')
    ok = status == "ok"

    def values(column: str, c: str) -> np.ndarray:
        return table[column].to_numpy(zero_copy_only=False)[(ctrl_col == c) & ok]

    parts.append('<h2 id="box">RMSE per joint and controller</h2>')
    fig = _box_figure(controllers, joints, values)
    parts.append(_plot("plot-box", fig, height=fig.layout.height))
    done(1)
    n_phases = sum(1 for c in cols if c.startswith("phase") and c.endswith("_t0"))
    if n_phases:
        parts.append('<h2 id="phase-box">RMSE per phase</h2>')
        fig = _phase_box_figure(table, controllers, joints, n_phases, values)
        parts.append(_plot("plot-phase-box", fig, height=fig.layout.height))
    done(1)
    varied = [p for p in params if np.unique(table[p].to_numpy()).size > 1]
    fixed = [p for p in params if p not in varied]
    if varied:
        parts.append('<h2 id="scatter">Parameters against RMSE</h2>')
        if fixed:
            consts = ", ".join(f"{p} = {table[p][0].as_py():g}" for p in fixed)
            parts.append(f'<p class="hint">Not varied: {_esc(consts)}.</p>')
        run_of = {c: run[(ctrl_col == c) & ok] for c in controllers}
        fig = _scatter_figure(controllers, joints, varied, values, run_of)
        parts.append(_plot("plot-scatter", fig, height=fig.layout.height))
    done(1)
    return _page(f"sweep {name}", "\n".join(parts))


def _box_data(values: Any, controller: str, columns: list[tuple[str, str]]) -> tuple[list, Any]:
    """One controller's values of ``columns`` (name, label) as a box trace's x labels and y."""
    xs: list[str] = []
    ys = []
    for column, label in columns:
        v = values(column, controller)
        xs += [label] * len(v)
        ys.append(v)
    return xs, _f4(np.concatenate(ys) if ys else [])


def _box_figure(controllers: list[str], joints: list[int], values: Any) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure()
    for k, c in enumerate(controllers):
        xs, ys = _box_data(values, c, [(f"rmse_deg_j{j}", f"joint {j}") for j in joints])
        fig.add_box(
            x=xs, y=ys, name=display(c),
            marker_color=color(c, k), boxpoints="outliers", offsetgroup=c,
        )  # fmt: skip
    fig.update_layout(
        boxmode="group", height=440, template="plotly_white", yaxis_title="RMSE (deg)",
        margin={"l": 60, "r": 20, "t": 30, "b": 40},
    )  # fmt: skip
    return fig


def _phase_box_figure(
    table: Any, controllers: list[str], joints: list[int], n_phases: int, values: Any
) -> Any:
    from plotly.subplots import make_subplots

    titles = []
    for p in range(n_phases):
        t0 = table[f"phase{p + 1}_t0"].to_numpy()
        titles.append(f"phase {p + 1} (from t ≈ {np.nanmedian(t0):.3g} s)")
    fig = make_subplots(rows=1, cols=n_phases, subplot_titles=titles, horizontal_spacing=0.04)
    for p in range(n_phases):
        for k, c in enumerate(controllers):
            cols = [(f"rmse_deg_phase{p + 1}_j{j}", f"J{j}") for j in joints]
            xs, ys = _box_data(values, c, cols)
            fig.add_box(
                x=xs, y=ys, name=display(c),
                marker_color=color(c, k), boxpoints=False, offsetgroup=c, legendgroup=c,
                showlegend=p == 0, row=1, col=p + 1,
            )  # fmt: skip
    fig.update_layout(
        boxmode="group", height=400, template="plotly_white",
        margin={"l": 60, "r": 20, "t": 40, "b": 40},
    )  # fmt: skip
    fig.update_yaxes(title_text="RMSE (deg)", col=1)
    return fig


def _scatter_figure(
    controllers: list[str], joints: list[int], params: list[str], values: Any, run_of: Any
) -> Any:
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=len(params), cols=len(joints), vertical_spacing=min(0.08, 0.4 / len(params)),
        horizontal_spacing=0.04, column_titles=[f"joint {j}" for j in joints],
    )  # fmt: skip
    for r, p in enumerate(params):
        for k, c in enumerate(controllers):
            x = values(p, c)
            for i, j in enumerate(joints):
                fig.add_scattergl(
                    x=_f4(x), y=_f4(values(f"rmse_deg_j{j}", c)), customdata=run_of[c],
                    name=display(c), legendgroup=c, showlegend=r == 0 and i == 0,
                    mode="markers", marker={"color": color(c, k), "size": 5, "opacity": 0.6},
                    hovertemplate="run %{customdata}<br>" + p + " = %{x:.4g}<br>RMSE %{y:.3f}°"
                    + "<extra>" + display(c) + "</extra>", row=r + 1, col=i + 1,
                )  # fmt: skip
            fig.update_xaxes(title_text=p, row=r + 1)
        fig.update_yaxes(title_text="RMSE (deg)", row=r + 1, col=1)
    fig.update_layout(
        height=240 * len(params) + 60, template="plotly_white",
        margin={"l": 60, "r": 20, "t": 40, "b": 40},
    )  # fmt: skip
    return fig


# --------------------------------------------------------------------------- the page

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;
max-width:1500px;padding:8px 24px 40px;color:#222}
h1{font-size:1.5em;margin:.6em 0 .2em} h2{font-size:1.15em;margin:1.6em 0 .4em;
border-bottom:1px solid #ddd;padding-bottom:.2em} .lead{margin:.2em 0 .8em;color:#444}
table{border-collapse:collapse;margin:.4em 0;font-size:.9em}
td,th{border:1px solid #ddd;padding:3px 8px} th{background:#f4f4f8}
table.num td{text-align:right;font-variant-numeric:tabular-nums}
table.facts th{display:none} table.facts td:first-child{font-weight:600;background:#fafafa}
pre{background:#f7f7f7;padding:8px;overflow:auto;font-size:.82em;max-height:480px}
details{margin:.3em 0} summary{cursor:pointer;color:#1f4f8f}
.hint{color:#666;font-size:.85em;margin:.2em 0} .plot{width:100%}
#ftcarm-status{position:fixed;right:6px;bottom:4px;font-size:11px;color:#999}
"""

# Renders every figure, counts the ones drawn, links the time plots to the 3D view, and
# records errors: the browser test reads #ftcarm-status (data-rendered, data-errors).
_APP_JS = r"""
(function () {
  var status = document.getElementById("ftcarm-status");
  var config = {responsive: true, displaylogo: false};
  var specs = Array.prototype.slice.call(document.querySelectorAll("script[data-plot]"));
  var scene = null, frameTimes = null, current = null;
  function drawn(gd) {
    var fl = gd && gd._fullLayout;
    if (!fl) return false;
    if (fl.scene) return !!(fl.scene._scene && fl.scene._scene.glplot);  // WebGL context made
    if (gd.querySelector(".main-svg .trace")) return true;  // SVG traces drawn
    return !!(fl._glcanvas && fl._glcanvas.size() && gd.querySelector("canvas"));  // scattergl
  }
  function nearest(t) {
    var lo = 0, hi = frameTimes.length - 1;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (frameTimes[mid] <= t) lo = mid; else hi = mid;
    }
    return (Math.abs(frameTimes[hi] - t) < Math.abs(frameTimes[lo] - t)) ? hi : lo;
  }
  function goTo(t) {
    if (!scene || !frameTimes || typeof t !== "number" || !isFinite(t)) return Promise.resolve();
    var k = String(nearest(t));
    if (k === current) return Promise.resolve();
    current = k;
    return Plotly.animate(scene, [k], {mode: "immediate", frame: {duration: 0, redraw: true},
                                       transition: {duration: 0}})
      .then(function () { status.dataset.frame = k; });
  }
  window.ftcarmGoTo = goTo;
  var jobs = specs.map(function (el) {
    var spec = JSON.parse(el.textContent), div = document.getElementById(el.dataset.plot);
    var fig = spec.fig, extra = spec.extra || {};
    if (extra.x) fig.data.forEach(function (tr) { if (tr.x === undefined) tr.x = extra.x; });
    return Plotly.newPlot(div, fig.data, fig.layout || {}, config).then(function (gd) {
      if (extra.frame_times && fig.frames) {
        scene = gd; frameTimes = extra.frame_times;
        return Plotly.addFrames(gd, fig.frames).then(function () { return gd; });
      }
      if (extra.link) {
        var follow = function (ev) {
          var p = ev && ev.points && ev.points[0];
          if (p) goTo(typeof p.x === "number" ? p.x : Number(p.x));
        };
        gd.on("plotly_hover", follow);
        gd.on("plotly_click", follow);
      }
      return gd;
    });
  });
  Promise.all(jobs).then(function (gds) {
    var n = gds.filter(drawn).length;
    status.dataset.rendered = String(n);
    status.dataset.rects = JSON.stringify(gds.map(function (gd) {
      var r = gd.getBoundingClientRect();
      return [gd.id, Math.round(r.left + window.scrollX), Math.round(r.top + window.scrollY),
              Math.round(r.width), Math.round(r.height)];
    }));
    status.textContent = n + " of " + specs.length + " plots rendered";
    var m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
    return m ? goTo(parseFloat(m[1])) : null;
  }).catch(function (e) {
    window.ftcarmErrors.push("render: " + (e && e.stack || e));
  }).then(function () {
    status.dataset.errors = window.ftcarmErrors.join(" | ");
    status.dataset.done = "1";
  });
})();
"""

# First in <head>: catches errors of everything after it, plotly.js included.
_ERRORS_JS = r"""
window.ftcarmErrors = [];
window.addEventListener("error", function (e) {
  window.ftcarmErrors.push(String(e.message || e));
});
window.addEventListener("unhandledrejection", function (e) {
  window.ftcarmErrors.push("unhandled rejection: " + String(e.reason));
});
(function () {
  var original = console.error;
  console.error = function () {
    window.ftcarmErrors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    return original.apply(console, arguments);
  };
})();
"""


def _page(title: str, body: str) -> str:
    from plotly.offline import get_plotlyjs

    n_plots = body.count('<div class="plot"')
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>ftcarm report: {_esc(title)}</title>\n"
        f"<script>{_ERRORS_JS}</script>\n"
        f"<style>{_CSS}</style>\n"
        f"<script>{get_plotlyjs()}</script>\n"
        "</head>\n<body>\n"
        f'<div id="ftcarm-status" data-expected="{n_plots}" data-rendered="0" data-errors="">'
        "rendering…</div>\n"
        f"{body}\n"
        f"<script>{_APP_JS}</script>\n"
        "</body>\n</html>\n"
    )
