"""``ftcarm compare``: controllers side by side on one scenario, under the same faults.

Every controller runs on the same plant, reference, faults, sample time and integrator;
only the controller changes. Its gains are the scenario's own table where the scenario
has one of that name, else the component's defaults (the paper arm) or its default-gain
rule (any other arm, :mod:`ftcarm.components.controllers.rules`). A controller that diverges is a
result, not an error: its row says where it stopped.

Writes, beside the run's usual files (summary.json, metrics.csv, one CSV per controller,
scenario.toml): ``comparison.md`` (tables), ``comparison.json`` (one entry per
controller: status, gains, every metric overall, per phase and after each fault onset;
docs/metrics.md) and three figures: ``compare_error.png``, ``compare_torque.png`` (the
tracking errors and torques overlaid per joint) and ``compare_metrics.png`` (a chart of
the main metrics per controller).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components
from ftcarm.components.metrics import BY_KEY, JOINTS, METRICS
from ftcarm.config.scenario import Scenario, scenario_from_dict
from ftcarm.errors import ConfigError
from ftcarm.model.toml import parse, resolve
from ftcarm.outputs.report import markdown_table
from ftcarm.sim.result import SimResult

FIGURES = ("compare_error.png", "compare_torque.png", "compare_metrics.png")
FILES = ("comparison.md", "comparison.json")

# The overall columns of comparison.md: (metric, header, how the joints are combined)
TABLE = tuple((m.key, m.label, m.joints) for m in METRICS if not m.limited)
FIGURE_KEYS = ("rmse_deg", "max_error_deg", "tv_rate", "energy")
"""The metrics compare_metrics.png shows, one panel each."""


def comparison_scenario(
    name_or_path: str | Path, controllers: Sequence[str] | None, flag: str = "--controllers"
) -> Scenario:
    """The scenario with its controllers replaced by ``controllers`` (default: every
    registered controller and the scenario's own, ``object = "module:attribute"``): a name
    the scenario has keeps its table; any other must be a registered controller, with its
    default gains or its rule's. ``flag``: the command-line
    option that named them, for errors."""
    source, text = resolve(name_or_path, "scenarios")
    base = Path(name_or_path).parent if not source.endswith("(built-in)") else None
    data = parse(source, text)
    scenario_from_dict(data, source, base)  # the file as written must be valid, every table
    own = data.get("controllers", {})
    own = own if isinstance(own, dict) else {}
    mine = [n for n, t in own.items() if isinstance(t, dict) and "object" in t]  # your own
    names = [*components.CONTROLLERS, *mine] if controllers is None else list(controllers)
    if not names:
        raise ConfigError(flag, "", "names no controller")
    for name in names:
        if name not in own and name not in components.CONTROLLERS:
            known = ", ".join([*own, *(c for c in components.CONTROLLERS if c not in own)])
            raise ConfigError(flag, name, f"unknown controller; known: {known}")
    if len(set(names)) != len(names):
        raise ConfigError(flag, "", "names a controller twice")
    data = {**data, "controllers": {name: own.get(name, {}) for name in names}}
    return scenario_from_dict(data, source, base)


def _combined(values: Sequence[float] | None, how: str) -> float:
    if values is None:
        return float("nan")
    a = np.asarray(values, dtype=float)
    return float(JOINTS[how](a)) if a.size and np.all(np.isfinite(a)) else float("nan")


def comparison(scenario: Scenario, results: Mapping[str, SimResult]) -> dict[str, Any]:
    """comparison.json: the protocol and one entry per controller."""
    from ftcarm.components.metrics import CHATTER_CUTOFF_HZ, RECOVERY_BAND_DEG, UNITS

    rows = []
    for name, res in results.items():
        params = scenario.controllers.get(name)  # None: a controller of your own
        rows.append({
            "controller": name,
            "type": "python" if params is None else params.kind,
            "status": res.status,
            "message": res.message,
            "derived_gains": list(scenario.derived_gains.get(name, ())),
            "params": {} if params is None else components.params_dict(params),
            **res.metrics(),
        })  # fmt: skip
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        "sample_time": scenario.simulation.sample_time,
        "duration": scenario.simulation.duration,
        "torque_limit": None if scenario.torque_limit is None else list(scenario.torque_limit),
        "definitions": {
            "hf_cutoff_hz": CHATTER_CUTOFF_HZ,
            "recovery_band_deg": RECOVERY_BAND_DEG,
            "units": UNITS,
        },
        "controllers": rows,
    }


def _combined_text() -> str:
    """``", or the max for the max error and τ peak, or the sum for ∫τ² dt"``: the metrics
    whose joints a table does not average."""
    out = ""
    for how in JOINTS:
        names = [m.name for m in METRICS if m.joints == how and how != "mean"]
        if names:
            out += f", or the {how} for the {' and '.join(names)}"
    return out


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "—"
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def _md(head: list[str], rows: list[list[str]]) -> list[str]:
    return markdown_table(head, rows).splitlines()


def markdown(data: dict[str, Any]) -> str:
    """comparison.md from :func:`comparison`'s data."""
    rows = data["controllers"]
    lim = data["torque_limit"]
    lines = [
        f"# Controller comparison: scenario `{data['scenario']}`",
        "",
        f"Every controller on the same plant, reference and faults ({data['source']}; "
        f"Ts = {data['sample_time']:g} s, {data['duration']:g} s). Torque limits: "
        + ("none" if lim is None else ", ".join(f"{x:g}" for x in lim) + " N·m")
        + ". "
        "Gains: the scenario's own, else each controller's defaults or its default-gain "
        "rule (derived keys listed below). Metrics: docs/metrics.md; over the joints the "
        f"mean{_combined_text()}.",
        "",
        "## Whole run",
        "",
    ]
    head = ["controller", "status", *(h for _, h, _ in TABLE)]
    limited = [m for m in METRICS if m.limited]
    if lim is not None:
        head += [m.label for m in limited]
    body = []
    for r in rows:
        o = r["overall"]
        cells = [f"`{r['controller']}`", r["status"]]
        cells += [_fmt(_combined(o.get(k), how)) for k, _, how in TABLE]
        if lim is not None:
            cells += [_fmt(_combined(o.get(m.key), m.joints)) for m in limited]
        body.append(cells)
    lines += _md(head, body)
    n = len(rows[0]["overall"]["rmse_deg"]) if rows else 0
    lines += ["", "## RMSE per joint (deg)", ""]
    lines += _md(["controller", *(f"J{j + 1}" for j in range(n))],
                 [[f"`{r['controller']}`", *(_fmt(x) for x in r["overall"]["rmse_deg"])]
                  for r in rows])  # fmt: skip
    if rows and rows[0]["phases"]:
        last = len(rows[0]["phases"]) - 1
        windows = [f"[{p['t0']:g}, {p['t1']:g}{']' if i == last else ')'}"
                   for i, p in enumerate(rows[0]["phases"])]  # fmt: skip
        for m in (m for m in METRICS if m.phases):
            title = f"{m.name} ({m.unit}, {m.joints} over joints)"
            lines += ["", f"## Per phase: {title}", ""]
            lines += _md(["controller", *windows],
                         [[f"`{r['controller']}`",
                           *(_fmt(_combined(p.get(m.key), m.joints)) for p in r["phases"])]
                          for r in rows])  # fmt: skip
    if rows and rows[0]["faults"]:
        band = data["definitions"]["recovery_band_deg"]
        onsets = [f"{f['onset']:g} s" for f in rows[0]["faults"]]
        lines += ["", "## After each fault onset", "",
                  f"Peak error (deg, max over joints) / recovery into ±{band:g}° (s, the "
                  "slowest joint; — : not back inside before the next onset or the end).",
                  ""]  # fmt: skip
        body = []
        for r in rows:
            cells = [f"`{r['controller']}`"]
            for f in r["faults"]:
                rec = f["recovery_s"]
                slowest = float("nan") if any(x is None for x in rec) else max(rec)
                cells.append(f"{_fmt(max(f['peak_error_deg']))} / {_fmt(slowest)}")
            body.append(cells)
        lines += _md(["controller", *onsets], body)
    derived = [r for r in rows if r["derived_gains"]]
    if derived:
        lines += [
            "",
            "Gains derived by the default-gain rule: "
            + "; ".join(f"`{r['controller']}` ({', '.join(r['derived_gains'])})" for r in derived)
            + ".",
        ]
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        lines += ["", f"`{r['controller']}`: {r['message']}"]
    return "\n".join(lines) + "\n"


def metrics_figure(data: dict[str, Any], dpi: float = 120) -> Any:
    """Bars per controller: RMSE, max |e|, TV(τ), ∫τ² (joints combined as in the table)."""
    from ftcarm.outputs.display import controller_colors
    from ftcarm.outputs.plot_panels import new_figure

    rows = data["controllers"]
    names = [r["controller"] for r in rows]
    colors = controller_colors(names)
    shown = [(k, BY_KEY[k].label, BY_KEY[k].joints) for k in FIGURE_KEYS]
    fig = new_figure((10.0, 1.2 + 0.35 * len(names) * 2), dpi)
    axes = fig.subplots(1, len(shown), sharey=True)
    y = np.arange(len(names))
    for ax, (key, head, how) in zip(axes, shown, strict=True):
        vals = np.array([_combined(r["overall"].get(key), how) for r in rows])
        ok = np.isfinite(vals)
        ax.barh(y[ok], vals[ok], color=[colors[c] for c, k in zip(names, ok, strict=True) if k])
        for yi in y[~ok]:
            ax.text(0.02, yi, "failed", transform=ax.get_yaxis_transform(), va="center")
        if ok.any() and vals[ok].max() > 0 and vals[ok].max() > 50 * max(vals[ok].min(), 1e-300):
            ax.set_xscale("log")
        ax.set_title(head, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, [f"{c}" for c in names])
    axes[0].invert_yaxis()
    fig.suptitle(f"Scenario {data['scenario']}: whole-run metrics per controller", fontsize=12)
    return fig


def write_figures(
    scenario: Scenario, results: Mapping[str, SimResult], data: dict[str, Any], out: Path
) -> list[Path]:
    """The three figures of :data:`FIGURES` into ``out``."""
    from ftcarm.outputs.plots import paper_figure_set

    figs = paper_figure_set(results, faults=scenario.faults)
    chosen = {"compare_error.png": figs["fig5_error.png"],
              "compare_torque.png": figs["fig8_torque.png"],
              "compare_metrics.png": metrics_figure(data)}  # fmt: skip
    paths = []
    for name, fig in chosen.items():
        fig.savefig(out / name, dpi=120)
        fig.clear()
        paths.append(out / name)
    return paths


def files(scenario: Scenario, results: Mapping[str, SimResult]) -> tuple[dict[str, Any], dict]:
    """comparison.json's data and the text files ``{comparison.md, comparison.json}``."""
    data = comparison(scenario, results)
    text = json.dumps(_finite(data), indent=2, allow_nan=False) + "\n"
    return data, {"comparison.md": markdown(data), "comparison.json": text}


def _finite(obj: Any) -> Any:
    """``obj`` with every NaN or infinite float as None (strict JSON: a failed run's
    metrics are NaN)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
