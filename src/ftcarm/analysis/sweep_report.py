"""Summaries of a sweep's results table: summary.md, box plots, paired win rates.

``write_summary(spec, table, out_dir)`` writes ``summary.md`` (status counts,
quantiles of RMSE per joint and controller, overall and per phase, how often
each controller beats the first one, paired by run) and two PNG box plots.
Pure NumPy over the :mod:`pyarrow` table; figures on an Agg canvas, never
through pyplot (as :mod:`ftcarm.outputs.plots`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm import components
from ftcarm.components.metrics import METRICS
from ftcarm.components.metrics import column_name as metric_column
from ftcarm.components.specs import DIAGNOSIS_CLASSES
from ftcarm.outputs.display import display_name, own_colour
from ftcarm.outputs.report import markdown_table
from ftcarm.sweep_folder import STATUSES, SUMMARY

if TYPE_CHECKING:
    from ftcarm.analysis.sweep_spec import SweepSpec

QUANTILES = (5, 25, 50, 75, 95)
BOXPLOT = "rmse_boxplot.png"
PHASE_BOXPLOT = "rmse_phase_boxplot.png"
OUTPUTS = (SUMMARY, BOXPLOT, PHASE_BOXPLOT)


def display(controller: str) -> str:
    return display_name(controller)


def by_run(table: Any, controller: str, column: str) -> tuple[np.ndarray, np.ndarray]:
    """``(runs, values)`` of one controller's column, sorted by run."""
    import pyarrow.compute as pc

    t = table.filter(pc.equal(table["controller"], controller))
    runs = t["run"].to_numpy()
    col = t[column]
    values = col.to_numpy(zero_copy_only=False)
    order = np.argsort(runs, kind="stable")
    return runs[order], values[order]


def ok_values(table: Any, controller: str, column: str) -> np.ndarray:
    """The column's values over the controller's runs that finished (status "ok")."""
    _, status = by_run(table, controller, "status")
    _, v = by_run(table, controller, column)
    v = v[status == "ok"].astype(float)
    return v[np.isfinite(v)]


WIN_TOLERANCE = 0.01
"""A win needs an RMSE lower by more than this fraction of the other's; closer is a tie.
Without it, two controllers that are equal up to rounding (before any fault) would
"win" half the runs each by chance."""


CONFIDENCE_Z = 1.959963984540054
"""z of the 95 % two-sided intervals of the win shares (Wilson score intervals)."""


def wilson(wins: int, n: int, z: float = CONFIDENCE_Z) -> tuple[float, float]:
    """The Wilson score interval of a share ``wins / n`` (Wilson 1927; Agresti & Coull
    1998): unlike the normal approximation it stays inside [0, 1] and keeps its coverage
    at shares near 0 or 1, which win rates often are. NaNs for ``n = 0``."""
    if n <= 0:
        return (float("nan"), float("nan"))
    p = wins / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))


def win_rates(
    table: Any, challenger: str, baseline: str, columns: list[str], tol: float = WIN_TOLERANCE
) -> dict[str, Any]:
    """How often ``challenger`` has a lower value than ``baseline`` by more than ``tol``
    (relative), paired by run; ties are the runs within ``tol`` of each other.

    Per column, and for all columns at once (a win on every one). A run that
    did not finish counts as an infinite RMSE; runs where both failed are left
    out. Returns ``{"n": pairs, "per_column": [share...], "ci_per_column": [(lo, hi)...]
    (95 % Wilson intervals of the win shares), "ties_per_column": [share...], "all": share,
    "ci_all": (lo, hi), "tolerance": tol}``.
    """
    runs_c, st_c = by_run(table, challenger, "status")
    runs_b, st_b = by_run(table, baseline, "status")
    _, ic, ib = np.intersect1d(runs_c, runs_b, return_indices=True)
    both_failed = (st_c[ic] != "ok") & (st_b[ib] != "ok")
    keep = ~both_failed
    wins, ties = [], []
    for col in columns:
        vc = by_run(table, challenger, col)[1][ic].astype(float)
        vb = by_run(table, baseline, col)[1][ib].astype(float)
        vc = np.where((st_c[ic] == "ok") & np.isfinite(vc), vc, np.inf)
        vb = np.where((st_b[ib] == "ok") & np.isfinite(vb), vb, np.inf)
        with np.errstate(invalid="ignore"):  # inf against inf: neither wins, a tie
            win = vc < (1.0 - tol) * vb
            loss = vb < (1.0 - tol) * vc
        wins.append(win[keep])
        ties.append((~win & ~loss)[keep])
    n = int(keep.sum())
    if n == 0 or not wins:
        nan = [np.nan] * len(columns)
        return {"n": n, "per_column": nan, "ci_per_column": [(np.nan, np.nan)] * len(columns),
                "ties_per_column": nan, "all": np.nan, "ci_all": (np.nan, np.nan),
                "tolerance": tol}  # fmt: skip
    w = np.array(wins)
    every = w.all(axis=0)
    return {
        "n": n, "per_column": w.mean(axis=1).tolist(),
        "ci_per_column": [wilson(int(row.sum()), n) for row in w],
        "ties_per_column": np.array(ties).mean(axis=1).tolist(),
        "all": float(every.mean()), "ci_all": wilson(int(every.sum()), n), "tolerance": tol,
    }  # fmt: skip


def _ci(ci: tuple[float, float]) -> str:
    """``[lo–hi]`` in per cent."""
    lo, hi = ci
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return ""
    return f"[{100 * lo:.0f}–{100 * hi:.0f}]"


def _fmt(x: float, digits: int = 3) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{digits}f}"


def _pct(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{100 * x:.1f} %"


def quantile_rows(spec: SweepSpec, table: Any, column: str, label: list[str]) -> list[list[str]]:
    rows = []
    for c in spec.controllers:
        v = ok_values(table, c, column)
        q = np.percentile(v, QUANTILES) if v.size else np.full(len(QUANTILES), np.nan)
        mean = v.mean() if v.size else np.nan
        rows.append([*label, display(c), str(v.size), _fmt(mean), *(_fmt(x) for x in q)])
    return rows


def phase_labels(spec: SweepSpec) -> list[str]:
    """What each phase column means, for the base scenario's faults (a ``[draw]``'s: before
    and after each run's one fault)."""
    P = spec.n_phases
    if spec.base.phase_bounds is not None:
        edges = [f"{e:g} s" for e in (0.0, *spec.base.phase_bounds, spec.base.simulation.duration)]
        return [f"[{edges[p]}, {edges[p + 1]}{']' if p == P - 1 else ')'}" for p in range(P)]
    if spec.one_fault:
        return ["[0, onset) before the fault", "[onset, T] after the fault"]
    if P == 1:
        return ["[0, T]"]
    ordinal = {1: "1st", 2: "2nd", 3: "3rd"}
    names = ["0", *(f"{ordinal.get(p, f'{p}th')} onset" for p in range(1, P)), "T"]
    return [f"[{names[p]}, {names[p + 1]}{']' if p == P - 1 else ')'}" for p in range(P)]


METRIC_TABLE = tuple((m.key, m.label) for m in METRICS if m.summary)
"""The whole-run metrics of summary.md's per-controller table (docs/metrics.md)."""


def phase_runs(spec: SweepSpec, table: Any, p: int) -> int:
    """How many runs have phase ``p`` (0-based): a window of some length between its
    start (column ``phase{p+1}_t0``) and the next phase's (or T)."""
    t0 = table[f"phase{p + 1}_t0"].to_numpy()
    if p + 1 < spec.n_phases:
        t1 = table[f"phase{p + 2}_t0"].to_numpy()
    else:
        t1 = np.full(len(t0), spec.base.simulation.duration)
    return len(set(table["run"].to_numpy()[t1 > t0].tolist()))


def phases_present(spec: SweepSpec, table: Any) -> list[int]:
    """The phases (0-based) that some run has (:func:`phase_runs`). The others (a phase
    that is empty in every run, such as phase 2 of a ``[draw]`` whose runs are all
    fault-free) are left out of summary.md's tables and the box plots."""
    return [p for p in range(spec.n_phases) if phase_runs(spec, table, p)]


def phases_line(spec: SweepSpec, table: Any) -> str:
    """summary.md's line on the phases: what each means, and in how many runs it exists."""
    runs = len(set(table["run"].to_pylist()))
    parts = []
    for p, lab in enumerate(phase_labels(spec)):
        have = phase_runs(spec, table, p)
        where = "" if have == runs else f" in {have} of {runs} runs"
        parts.append(f"phase{p + 1} = {lab}{where}")
    if spec.base.phase_bounds is not None:
        at, note = "fixed by the base scenario's [metrics] phases", ""
    elif spec.one_fault:
        at = "at the onset of each run's drawn fault"
        note = " (a fault-free run has phase1 = [0, T] and no phase2)"
    else:
        at, note = "at the onsets of each run's own faults, in time order", ""
    missing = [f"phase{p + 1}" for p in range(spec.n_phases) if not phase_runs(spec, table, p)]
    if missing:
        note += "; " + ", ".join(missing) + " in no run: left out below"
    return f"- phases, {at}: " + ", ".join(parts) + note


def joint_mean(table: Any, controller: str, key: str, n: int) -> np.ndarray:
    """Per finished run (status ok) of ``controller``, the mean over the joints of metric
    ``key`` (columns ``<key with its unit>_j1 .. _jn``,
    :func:`ftcarm.components.metrics.column_name`)."""
    _, status = by_run(table, controller, "status")
    name = metric_column(key)
    cols = [by_run(table, controller, f"{name}_j{j + 1}")[1].astype(float) for j in range(n)]
    v = np.mean(cols, axis=0)[status == "ok"]
    return v[np.isfinite(v)]


def metrics_section(spec: SweepSpec, table: Any) -> list[str]:
    """summary.md's table of every controller's whole-run metrics: the median over the
    finished runs of the joints' mean, with the 5-95 % range."""
    n = spec.n_joints
    have = set(table.column_names)
    keys = [(k, h) for k, h in METRIC_TABLE if f"{metric_column(k)}_j1" in have]
    rows = []
    for c in spec.controllers:
        cells = [display(c)]
        for k, _ in keys:
            v = joint_mean(table, c, k, n)
            if v.size == 0:
                cells.append("–")
                continue
            lo, med, hi = np.percentile(v, [5, 50, 95])
            cells.append(f"{med:.3g} [{lo:.3g}–{hi:.3g}]")
        rows.append(cells)
    return ["## Whole-run metrics per controller", "",
            "Median over the finished runs of the mean over the joints, and in brackets its "
            "5–95 % range (docs/metrics.md).", "",
            markdown_table(["controller", *(h for _, h in keys)], rows), ""]  # fmt: skip


def summary_markdown(spec: SweepSpec, table: Any, out_dir: Path | None = None) -> str:
    n, P = spec.n_joints, spec.n_phases
    base = spec.base
    done = len(set(table["run"].to_pylist()))
    out = [f"# Sweep `{spec.name}`", ""]
    if spec.description:
        out += [spec.description, ""]
    params = ", ".join(f"`{name}` ~ {d.describe()}" for name, d in spec.parameters) or "none"
    out += [
        f"- spec: {spec.source}, hash `{spec.hash}`, seed {spec.seed}",
        f"- base scenario: `{base.name}` ({base.source}), {base.simulation.duration:g} s, "
        f"Ts = {base.simulation.sample_time:g} s",
        f"- runs: {done}; controllers: " + ", ".join(display(c) for c in spec.controllers),
        f"- parameters: {params}",
        phases_line(spec, table),
        "",
        "## Status",
        "",
    ]
    rows = []
    for c in spec.controllers:
        _, st = by_run(table, c, "status")
        other = int(np.sum(~np.isin(st, STATUSES)))
        rows.append([display(c), *(str(int(np.sum(st == s))) for s in STATUSES), str(other)])
    out += [markdown_table(["controller", *STATUSES, "other"], rows), ""]

    qhead = ["n", "mean", *(f"{q} %" for q in QUANTILES)]
    out += ["## RMSE per joint (deg), eq. (31), over the whole run", ""]
    out += ["Quantiles over the runs that finished (status ok).", ""]
    rows = []
    for j in range(n):
        rows += quantile_rows(spec, table, f"rmse_deg_j{j + 1}", [f"J{j + 1}"])
    out += [markdown_table(["joint", "controller", *qhead], rows), ""]

    present = phases_present(spec, table) if P > 1 else []
    if present:
        out += ["## RMSE per phase and joint (deg)", ""]
        rows = []
        labels = phase_labels(spec)
        for p in present:
            for j in range(n):
                col = f"rmse_deg_phase{p + 1}_j{j + 1}"
                rows += quantile_rows(spec, table, col, [f"phase{p + 1} {labels[p]}", f"J{j + 1}"])
        out += [markdown_table(["phase", "joint", "controller", *qhead], rows), ""]

    baseline = spec.controllers[0]
    for c in spec.controllers[1:]:
        out += [f"## {display(c)} against {display(baseline)}, paired by run", ""]
        out += [
            f"Share of runs in which {display(c)} has the lower RMSE than {display(baseline)} "
            f"by more than {WIN_TOLERANCE:.0%} of it, per joint (in brackets: the share within "
            f"{WIN_TOLERANCE:.0%} of each other, ties), and on all joints at once; under each "
            "share its 95 % Wilson confidence interval. A run that did not finish counts as "
            "an infinite RMSE; runs where both failed are left out.",
            "",
        ]
        windows = [("whole run", [f"rmse_deg_j{j + 1}" for j in range(n)])]
        windows += [
            (f"phase{p + 1}", [f"rmse_deg_phase{p + 1}_j{j + 1}" for j in range(n)])
            for p in present
        ]
        rows = []
        for label, cols in windows:
            w = win_rates(table, c, baseline, cols)
            cols3 = zip(w["per_column"], w["ties_per_column"], w["ci_per_column"], strict=True)
            per = [f"{_pct(x)} ({_pct(t)}) {_ci(ci)}" for x, t, ci in cols3]
            rows.append([label, str(w["n"]), *per, f"{_pct(w['all'])} {_ci(w['ci_all'])}"])
        head = ["window", "runs", *(f"J{j + 1}" for j in range(n)), "all joints"]
        out += [markdown_table(head, rows), ""]

    out += metrics_section(spec, table)
    out += diagnosis_section(spec, table)
    out += ["## Box plots", "", f"![RMSE per joint]({BOXPLOT})", ""]
    if present:
        out += [f"![RMSE per phase and joint]({PHASE_BOXPLOT})", ""]
    return "\n".join(out)


def _color(c: str, i: int) -> str:
    others = ("tab:green", "tab:orange", "tab:purple", "tab:brown")
    return own_colour(c) or others[i % len(others)]


def boxplot_figure(spec: SweepSpec, table: Any, phases: bool = False) -> Any:
    """Box plots of RMSE (deg): one panel per joint (and per phase with ``phases``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = spec.n_joints
    shown = phases_present(spec, table) if phases else [0]
    fig = Figure(figsize=(3.0 * n, 2.9 * len(shown) + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(shown), n, squeeze=False)
    labels = phase_labels(spec)
    for row, p in enumerate(shown):
        for j in range(n):
            ax = axes[row, j]
            col = f"rmse_deg_phase{p + 1}_j{j + 1}" if phases else f"rmse_deg_j{j + 1}"
            data = [ok_values(table, c, col) for c in spec.controllers]
            names = [display(c) for c in spec.controllers]
            if not any(d.size for d in data):
                ax.text(0.5, 0.5, "no finished runs", ha="center", va="center",
                        transform=ax.transAxes)  # fmt: skip
                continue
            box = ax.boxplot(
                [d if d.size else [np.nan] for d in data], tick_labels=names, whis=(5, 95),
                patch_artist=True, showfliers=True, flierprops={"markersize": 2, "alpha": 0.4},
                medianprops={"color": "black"},
            )  # fmt: skip
            for i, (patch, c) in enumerate(zip(box["boxes"], spec.controllers, strict=True)):
                patch.set_facecolor(_color(c, i))
                patch.set_alpha(0.55)
            title = f"joint {j + 1}"
            if phases:
                title = f"phase{p + 1} {labels[p]}, {title}"
            ax.set_title(title, fontsize=9)
            ax.grid(axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel("RMSE (deg)")
    runs = len(set(table["run"].to_pylist()))
    what = "per phase and joint" if phases else "per joint"
    fig.suptitle(
        f"Sweep {spec.name}: RMSE {what}, {runs} runs (box 25-75 %, whiskers 5-95 %)",
        fontsize=10,
    )
    return fig


def write_summary(spec: SweepSpec, table: Any, out_dir: Path) -> list[Path]:
    """Write summary.md and the box plots into ``out_dir`` (each file atomically)."""
    out_dir = Path(out_dir)
    written = []
    with_phases = spec.n_phases > 1 and bool(phases_present(spec, table))
    figures = [(BOXPLOT, False)] + ([(PHASE_BOXPLOT, True)] if with_phases else [])
    for name, phases in figures:
        path = out_dir / name
        tmp = path.with_name(f".{name}.tmp-{os.getpid()}.png")
        boxplot_figure(spec, table, phases=phases).savefig(tmp, dpi=110)
        os.replace(tmp, path)
        written.append(path)
    path = out_dir / SUMMARY
    tmp = path.with_name(f".{SUMMARY}.tmp-{os.getpid()}")
    tmp.write_text(summary_markdown(spec, table, out_dir), encoding="utf-8")
    os.replace(tmp, path)
    written.append(path)
    return written


# ---------------------------------------------------------------- diagnosis (a [draw])


def _col(table: Any, name: str) -> np.ndarray:
    return np.asarray(table[name].to_pylist(), dtype=object)


def _sig(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.3g}"


def _diagnosed(table: Any, prefix: str, rows: np.ndarray) -> tuple[Any, np.ndarray]:
    """``(rows, detected)`` for the detector columns ``prefix_*``: ``rows`` as given, or
    None where none of them has the residual (a controller without D̂)."""
    detected = np.asarray(_col(table, f"{prefix}_detected"), dtype=float)
    return (rows if np.isfinite(detected[rows]).any() else None), detected


def diagnosis_section(spec: SweepSpec, table: Any) -> list[str]:
    """summary.md's diagnosis section (a spec with ``[draw]``, :mod:`ftcarm.analysis.fault_draw`):
    per residual and detector, detection delays, false alarms per hour on the fault-free
    runs, missed detections, isolation accuracy; and the confusion matrix of true kind
    against class guess."""
    if "momentum_threshold_detected" not in table.column_names:
        return []
    from ftcarm.analysis.fault_draw import DETECTORS, RESIDUALS

    d = spec.draw
    duration = spec.base.simulation.duration
    kind = _col(table, "fault_kind").astype(str)
    status = _col(table, "status").astype(str)
    ok = np.isfinite(np.asarray(_col(table, "momentum_threshold_detected"), dtype=float))
    failed = int(np.sum(ok & (status != "ok")))
    out = ["## Diagnosis", "",
           f"Thresholds from {d.calibration_runs} fault-free calibration runs (not runs of "
           f"this sweep) at {d.false_alarms_per_hour:g} false alarm per hour; "
           "docs/diagnosis.md. Faulty runs: detected (stage 1), delay from the true onset "
           "(median, 95th percentile), isolation right (the isolated joints are the faulty "
           "ones); fault-free runs: false alarms per hour of run. A run that failed is "
           f"diagnosed on its samples before the failure ({failed} here).", ""]  # fmt: skip
    head = ["controller", "residual", "detector", "faulty runs", "detected", "missed",
            "delay median (s)", "delay p95 (s)", "isolation right", "fault-free runs",
            "false alarms / h"]  # fmt: skip
    rows = []
    controllers = _col(table, "controller").astype(str)
    for c in spec.controllers:
        for r in RESIDUALS:
            for det in DETECTORS:
                p = f"{r}_{det}"
                m, detected = _diagnosed(table, p, (controllers == c) & ok)
                if m is None:
                    continue
                faulty, free = m & (kind != "none"), m & (kind == "none")
                delay = np.asarray(_col(table, f"{p}_delay"), dtype=float)[faulty]
                delay = delay[np.isfinite(delay)]
                iso = np.asarray(_col(table, f"{p}_isolation_ok"), dtype=float)[faulty]
                iso = iso[np.isfinite(iso)]
                hours = free.sum() * duration / 3600.0
                fa = np.nansum(detected[free]) / hours if hours else math.nan
                n_f = int(faulty.sum())
                det_share = np.nanmean(detected[faulty]) if n_f else math.nan
                rows.append([c, r, det, str(n_f), _pct(det_share), _pct(1 - det_share),
                             _sig(np.median(delay)) if delay.size else "–",
                             _sig(np.percentile(delay, 95)) if delay.size else "–",
                             _pct(iso.mean()) if iso.size else "–", str(int(free.sum())),
                             _sig(fa)])  # fmt: skip
    out += [markdown_table(head, rows), ""]
    for c in spec.controllers:
        for r in RESIDUALS:
            p = f"{r}_cusum"
            m, detected = _diagnosed(table, p, (controllers == c) & ok)
            if m is None:
                continue
            guess = np.array(
                ["unknown" if g is None else str(g) for g in _col(table, f"{p}_class")]
            )
            classes = [*DIAGNOSIS_CLASSES, "ambiguous", "unknown", "not detected"]
            kinds = [*dict.fromkeys(t.kind for t in d.templates), "none"]
            rows = []
            for k in kinds:
                sel = m & (kind == k)
                cells = [k, str(int(sel.sum()))]
                for cl in classes:
                    if cl == "not detected":
                        hit = sel & (detected == 0)
                    elif cl == "ambiguous":  # a tie between classes, e.g. "friction|bias"
                        hit = sel & (detected == 1) & (np.char.find(guess, "|") >= 0)
                    else:
                        hit = sel & (detected == 1) & (guess == cl)
                    cells.append(str(int(hit.sum())))
                # the class the kind's spec says it leaves (FaultSpec.diagnosis)
                own = components.fault_spec(k).diagnosis if k != "none" else None
                found = sel & (detected == 1)
                right = _pct(np.mean(guess[found] == own)) if own and found.any() else "–"
                rows.append([*cells, own or "–", right])
            out += [f"Confusion matrix, {c}, {r} residual, CUSUM: true kind (rows) against "
                    "the class guess (columns; ambiguous: a tie such as friction|bias; unknown: "
                    "no signature fits with R² >= 0.8); its class: the one the kind declares "
                    "(none: –), class right: the detected runs guessed it", "",
                    markdown_table(["true kind", "runs", *classes, "its class", "class right"],
                                   rows), ""]  # fmt: skip
    return out


def terminal_summary(spec: SweepSpec, table: Any, out_dir: Path) -> str:
    """A few lines for the terminal: status counts, median RMSE, win rates."""
    n = spec.n_joints
    runs = len(set(table["run"].to_pylist()))
    lines = [f"# sweep {spec.name!r} ({spec.source}, hash {spec.hash}): {runs} runs"]
    head = ["controller", "ok", "failed", *(f"median J{j + 1}" for j in range(n))]
    rows = []
    for c in spec.controllers:
        _, st = by_run(table, c, "status")
        med = [np.median(v) if v.size else np.nan for v in
               (ok_values(table, c, f"rmse_deg_j{j + 1}") for j in range(n))]  # fmt: skip
        rows.append([display(c), str(int(np.sum(st == "ok"))), str(int(np.sum(st != "ok")))]
                    + [_fmt(m) for m in med])  # fmt: skip
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    for r in [head, *rows]:
        lines.append("  ".join(x.rjust(w) for x, w in zip(r, widths, strict=True)))
    baseline = spec.controllers[0]
    for c in spec.controllers[1:]:
        w = win_rates(table, c, baseline, [f"rmse_deg_j{j + 1}" for j in range(n)])
        pairs = enumerate(zip(w["per_column"], w["ci_per_column"], strict=True))
        per = ", ".join(f"J{j + 1} {_pct(x)} {_ci(ci)}" for j, (x, ci) in pairs)
        lines.append(
            f"# {display(c)} beats {display(baseline)} (RMSE lower by > {WIN_TOLERANCE:.0%}, "
            "paired by run): "
            f"{per}; all joints at once {_pct(w['all'])}"
        )
    lines.append(
        f"# wrote {out_dir}/ (results.parquet, {', '.join(OUTPUTS)}, sweep.toml, scenario.toml)"
    )
    return "\n".join(lines)
