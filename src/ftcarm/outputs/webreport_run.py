"""The report of a run's folder (:mod:`ftcarm.outputs.webreport`): the scenario, Table 2 and the
per-phase table, time plots of every joint, the tool's path, and the arm in 3D, animated
over time and linked to the time plots."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm.outputs.display import active_faults, fault_marks, link_path, link_polyline
from ftcarm.outputs.webreport_page import (
    REFERENCE,
    color,
    details,
    display,
    esc,
    f4,
    html_table,
    mark_faults,
    nothing,
    page,
    plot,
    subsample,
    typed,
)

RUN_PLOTS = 3  # a run's report: time plots, task space, the arm in 3D
MAX_POINTS = 3000  # per time trace: the runs are subsampled to at most this many samples
MAX_FRAMES = 300  # of the 3D animation


def run_report_html(run: Any, done: Callable[[int], None] = nothing) -> str:
    """The report of a run's folder read by :func:`ftcarm.outputs.report.read_results`; ``done(1)``
    after each of its :data:`RUN_PLOTS` plots."""
    sc, summary, logs = run.scenario, run.summary, run.logs
    marks = fault_marks(sc.faults)
    names = list(logs)
    folder = Path(run.path)
    info = summary.get("run", {})
    parts = [f"<h1>ftcarm report: scenario <code>{esc(sc.name)}</code></h1>"]
    parts.append(f'<p class="lead">{esc(sc.description)}</p>')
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
    parts.append(html_table(["", ""], [[k, v] for k, v in facts], "facts"))
    for name in ("scenario.toml", "arm.toml"):
        if (folder / name).is_file():
            parts.append(details(name, (folder / name).read_text(encoding="utf-8")))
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
    parts.append(plot("plot-time", fig, {"link": True}, fig.layout.height, True))
    done(1)
    parts.append('<h2 id="task">Tool path in task space</h2>')
    fig = _task_figure(sc, logs, marks)
    parts.append(plot("plot-task", fig, {"link": True}, fig.layout.height, True))
    done(1)
    parts.append('<h2 id="arm3d">The arm in 3D</h2>')
    fig, times, frames = _arm_figure(sc, logs, marks)
    parts.append(plot("plot-3d", fig, {"frame_times": times}, fig.layout.height, frames=frames))
    done(1)
    return page(f"scenario {sc.name}", "\n".join(parts))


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
    return html_table(head, rows, "num") + note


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
    return html_table(["Phase", "Controller"] + [f"J{j + 1}" for j in range(n)], rows, "num")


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
    return html_table(["Controller", "from the first fault on"]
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
    t = f4(first.t[idx])
    shown: set[str] = set()

    def add(row: int, j: int, y: np.ndarray, name: str, group: str, **line: Any) -> None:
        fig.add_scatter(
            x=t, y=f4(y), name=name, legendgroup=group, showlegend=group not in shown,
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
    mark_faults(fig, marks, len(rows), n, T, joints=True)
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
    t = f4(first.t[idx])
    ref = sc.arm.tool_position(first.q_ref[idx])
    titles = ["x (m)", "y (m)", "z (m)", "|x − x_d| (mm)"]
    fig = make_subplots(rows=1, cols=4, horizontal_spacing=0.05, subplot_titles=titles)
    for a in range(3):
        fig.add_scatter(
            x=t, y=f4(ref[:, a]), name="x_d (reference)", legendgroup="ref",
            showlegend=a == 0, mode="lines", line={"color": REFERENCE, "dash": "dot", "width": 1.2},
            row=1, col=a + 1,
        )  # fmt: skip
    for k, (c, res) in enumerate(logs.items()):
        p = sc.arm.tool_position(res.q[idx])
        for a in range(3):
            fig.add_scatter(
                x=t, y=f4(p[:, a]), name=display(c), legendgroup=c, showlegend=a == 0,
                mode="lines", line={"color": color(c, k), "width": 1.2}, row=1, col=a + 1,
            )  # fmt: skip
        err = 1e3 * np.linalg.norm(p - ref, axis=1)
        fig.add_scatter(
            x=t, y=f4(err), name=display(c), legendgroup=c, showlegend=False, mode="lines",
            line={"color": color(c, k), "width": 1.2}, row=1, col=4,
        )  # fmt: skip
    mark_faults(fig, marks, 1, 4, float(first.t[-1]), joints=False)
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
    dicts, for :func:`plot`) and the frames' times. An arm is its links drawn parent ->
    child (:func:`ftcarm.outputs.display.link_polyline`: one line with gaps where a tree branches),
    a marker at the base, each joint and the tool."""
    import plotly.graph_objects as go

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
        return [{"type": "scatter3d", "x": typed(p[k, :, 0]), "y": typed(p[k, :, 1]),
                 "z": typed(p[k, :, 2])} for p in lines.values()]  # fmt: skip

    def title(k: int) -> str:
        return f"t = {times[k]:.2f} s · active faults: {active_faults(marks, times[k])}"

    data = []
    for i, (c, p) in enumerate(lines.items()):
        data.append(go.Scatter3d(
            x=f4(p[0, :, 0]), y=f4(p[0, :, 1]), z=f4(p[0, :, 2]), name=f"{display(c)} arm",
            mode="lines+markers", legendgroup=c, line={"color": color(c, i), "width": 7},
            marker={"size": sizes, "color": color(c, i)},
            hovertemplate="%{x:.3f}, %{y:.3f}, %{z:.3f} m<extra>" + display(c) + "</extra>",
        ))  # fmt: skip
    data.append(go.Scatter3d(
        x=f4(ref_path[:, 0]), y=f4(ref_path[:, 1]), z=f4(ref_path[:, 2]),
        name="x_d path (reference)", mode="lines", hoverinfo="skip",
        line={"color": REFERENCE, "width": 2, "dash": "dash"},
    ))  # fmt: skip
    for i, (c, p) in enumerate(paths.items()):
        data.append(go.Scatter3d(
            x=f4(p[:, 0]), y=f4(p[:, 1]), z=f4(p[:, 2]), name=f"{display(c)} tool path",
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
