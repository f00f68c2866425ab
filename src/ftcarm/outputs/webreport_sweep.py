"""The report of a sweep's folder (:mod:`ftcarm.outputs.webreport`): the status counts, box plots
of RMSE per joint and controller (overall and per phase), and parameter-against-RMSE
scatter plots."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm.errors import ConfigError
from ftcarm.outputs.webreport_page import (
    color,
    details,
    display,
    esc,
    f4,
    html_table,
    nothing,
    page,
    plot,
)
from ftcarm.sweep_folder import MANIFEST, RESULTS, STATUSES, SUMMARY

SWEEP_PLOTS = 3  # a sweep's: box plots, per-phase box plots, scatter plots (where it has them)


def sweep_report_html(folder: Path, done: Callable[[int], None] = nothing) -> str:
    """The report of a sweep's folder: manifest.json, results.parquet, sweep.toml;
    ``done(1)`` after each of its :data:`SWEEP_PLOTS` plots (also one it has no data for)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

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
    if not joints and "rmse_deg_1" in cols:  # results format 2 (ftcarm.analysis.sweep_spec.FORMAT)
        raise ConfigError(folder / RESULTS, "", "was written by an older ftcarm (columns "
                          "rmse_deg_1 ..., now rmse_deg_j1 ...): run the sweep again with "
                          "--fresh")  # fmt: skip
    ctrl_col = np.asarray(table["controller"].to_pylist(), dtype=object)
    status = np.asarray(table["status"].to_pylist(), dtype=object)
    run = table["run"].to_numpy()
    controllers = list(dict.fromkeys(ctrl_col.tolist()))
    name = manifest.get("sweep", folder.name)
    parts = [f"<h1>ftcarm report: sweep <code>{esc(name)}</code></h1>"]
    facts = [
        ("source", manifest.get("source", "?")), ("folder", str(folder.resolve())),
        ("spec hash", manifest.get("spec_hash", "?")), ("created", manifest.get("created", "?")),
        ("runs", str(len(set(run.tolist())))),
        ("controllers", ", ".join(display(c) for c in controllers)),
        ("parameters", ", ".join(params) or "none"),
    ]  # fmt: skip
    parts.append(html_table(["", ""], [[k, v] for k, v in facts], "facts"))
    for fname in ("sweep.toml", "scenario.toml", SUMMARY):
        if (folder / fname).is_file():
            parts.append(details(fname, (folder / fname).read_text(encoding="utf-8")))
    statuses = list(STATUSES) + sorted(set(status.tolist()) - set(STATUSES))
    rows = [[display(c)] + [str(int(np.sum((ctrl_col == c) & (status == s)))) for s in statuses]
            for c in controllers]  # fmt: skip
    parts.append('<h2 id="status">Status of the runs</h2>')
    parts.append(html_table(["Controller", *statuses], rows, "num status"))
    parts.append('<p class="hint">The plots below show the runs that finished (status "ok").</p>')
    ok = status == "ok"

    def values(column: str, c: str) -> np.ndarray:
        return table[column].to_numpy(zero_copy_only=False)[(ctrl_col == c) & ok]

    parts.append('<h2 id="box">RMSE per joint and controller</h2>')
    fig = _box_figure(controllers, joints, values)
    parts.append(plot("plot-box", fig, height=fig.layout.height))
    done(1)
    n_phases = sum(1 for c in cols if c.startswith("phase") and c.endswith("_t0"))
    if n_phases:
        parts.append('<h2 id="phase-box">RMSE per phase</h2>')
        fig = _phase_box_figure(table, controllers, joints, n_phases, values)
        parts.append(plot("plot-phase-box", fig, height=fig.layout.height))
    done(1)
    varied = [p for p in params if np.unique(table[p].to_numpy()).size > 1]
    fixed = [p for p in params if p not in varied]
    if varied:
        parts.append('<h2 id="scatter">Parameters against RMSE</h2>')
        if fixed:
            consts = ", ".join(f"{p} = {table[p][0].as_py():g}" for p in fixed)
            parts.append(f'<p class="hint">Not varied: {esc(consts)}.</p>')
        run_of = {c: run[(ctrl_col == c) & ok] for c in controllers}
        fig = _scatter_figure(controllers, joints, varied, values, run_of)
        parts.append(plot("plot-scatter", fig, height=fig.layout.height))
    done(1)
    return page(f"sweep {name}", "\n".join(parts))


def _box_data(values: Any, controller: str, columns: list[tuple[str, str]]) -> tuple[list, Any]:
    """One controller's values of ``columns`` (name, label) as a box trace's x labels and y."""
    xs: list[str] = []
    ys = []
    for column, label in columns:
        v = values(column, controller)
        xs += [label] * len(v)
        ys.append(v)
    return xs, f4(np.concatenate(ys) if ys else [])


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
                    x=f4(x), y=f4(values(f"rmse_deg_j{j}", c)), customdata=run_of[c],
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
