"""Results on disk and on the terminal: summary.json, per-controller CSV, tables.

Output contract (other tools read these):

- ``summary.json``: ``{"scenario": name, "controllers": {name: {"rmse_deg": [n],
  "rmse_rad": [n], "phases": [{"t0", "t1", "rmse_deg", "rmse_rad"}, ...]}}}``
  plus ``"metrics"`` per controller (:meth:`SimResult.metrics`: ``overall``, ``phases``,
  ``faults``, each metric a list per joint; docs/metrics.md), ``"diagnosis"`` (``ftcarm
  run``: ``{"calibration": how, "controllers": {name: Diagnosis.as_dict()}}``,
  docs/diagnosis.md) and informational keys (``paper_table2``, ``estimate``, ``units``).
- ``metrics.csv``: the same metrics as one row per controller, window and joint (joints
  from 1), the unit in each column's name (``t0_s``, ``tau_rms_Nm``;
  :func:`ftcarm.components.metrics. column_name`).
- ``<controller>.csv``: one row per controller sample; columns ``t_s``, then
  ``q_rad_j1..jn``, ``q_ref_rad_j*``, ``dq_rad_s_j*``, ``tau_Nm_j*``, ``d_Nm_j*``,
  ``d_hat_Nm_j*`` and, with sensor faults, ``q_meas_rad_j*``, ``dq_meas_rad_s_j*`` (what
  the controller measured): the unit in each name (:mod:`ftcarm.sim.logs`), SI, radians.

:func:`write_results` writes into a staging folder inside the target and
renames each file into place only when everything is written, so a failed run
leaves an existing results folder as it was; it replaces only files that
ftcarm wrote there (``manifest.json``, :mod:`ftcarm.outdir`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components, outdir
from ftcarm.components.metrics import METRICS, correlation
from ftcarm.components.metrics import UNITS as METRIC_UNITS
from ftcarm.components.metrics import column_name as metric_column
from ftcarm.errors import ConfigError
from ftcarm.outputs.display import display_name
from ftcarm.sim.logs import column
from ftcarm.sim.result import SimResult


def paper_table2() -> dict[str, list[float]]:
    """The paper's Table 2 (RMSE, degrees, on the paper's unpublished arm): a reference only,
    by controller (their specs' ``paper_rmse_deg``)."""
    return {c.name: list(c.paper_rmse_deg) for c in components.registry()[0] if c.paper_rmse_deg}


def csv_fields() -> tuple[str, ...]:
    """The per-joint logs of a controller's CSV, in order: the states, the reference, the
    torque, d, and the controller's estimate D̂ (the signal of role ``"estimate"``; zero for
    one without)."""
    return ("q", "q_ref", "dq", "tau", "d", components.role_signal("estimate"))


MEASURED_FIELDS = ("q_meas", "dq_meas")
"""CSV columns after :func:`csv_fields` when sensor faults made the measurement differ."""


def csv_columns(n: int, measured: bool = False) -> list[str]:
    """The CSV's header: ``t_s``, then per field one column per joint with its unit
    (``q_rad_j1``; :func:`ftcarm.sim.logs.column`)."""
    fields = csv_fields() + (MEASURED_FIELDS if measured else ())
    return ["t_s"] + [column(f, i) for f in fields for i in range(n)]


def write_csv(path: Path, result: SimResult) -> None:
    """One row per controller sample: :func:`csv_fields`, and with sensor faults what the
    controller measured (``q_meas``, ``dq_meas``) after them."""
    n = result.q.shape[1]
    measured = result.q_meas is not None
    fields = csv_fields() + (MEASURED_FIELDS if measured else ())
    logs = [result.q, result.q_ref, result.dq, result.tau, result.d, result.d_hat]
    data = np.column_stack([result.t, *logs] + [getattr(result, f) for f in fields[len(logs) :]])
    header = ",".join(csv_columns(n, measured))
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.10g")


@dataclass(frozen=True)
class RunFolder:
    """A run's results folder read back: the resolved scenario, summary.json, and one
    :class:`~ftcarm.sim.result.SimResult`-like log per controller (from its CSV)."""

    path: Path
    scenario: Any
    summary: dict[str, Any]
    logs: dict[str, SimResult]


def read_results(folder: str | Path) -> RunFolder:
    """Read a folder written by ``ftcarm run``: ``scenario.toml``, ``summary.json`` and the
    CSVs of the controllers in the summary. Missing or foreign content is a ConfigError
    naming the file (one line in the CLI)."""
    from ftcarm.config.scenario import load_scenario

    folder = Path(folder)
    is_run = folder.is_dir() and outdir.manifest_kind(outdir.read_manifest(folder)) == "run"
    if not is_run:
        raise ConfigError(folder, "", "is not a results folder of `ftcarm run` (no run manifest)")
    path = folder / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        controllers = list(data["controllers"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(path, "", f"cannot read the run's summary: {exc}") from None
    scenario_file = folder / "scenario.toml"
    if not scenario_file.is_file():
        raise ConfigError(scenario_file, "", "missing: the folder was written by an older ftcarm")
    sc = load_scenario(scenario_file)
    logs = {}
    for name in controllers:
        logs[name] = read_csv(folder / f"{name}.csv", sc, name)
    return RunFolder(folder, sc, data, logs)


def read_csv(path: Path, scenario: Any, controller: str) -> SimResult:
    """One controller's CSV (:func:`write_csv`) back as a SimResult (``s`` and the final
    state are not in the CSV: zeros and an empty array)."""
    n = scenario.arm.n
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ConfigError(path, "", f"cannot read: {exc}") from None
    logged = csv_fields()
    plain, measured = 1 + n * len(logged), 1 + n * (len(logged) + len(MEASURED_FIELDS))
    if data.shape[1] not in (plain, measured):
        raise ConfigError(path, "", f"expected {plain} or {measured} columns, got {data.shape[1]}")
    fields = logged + (MEASURED_FIELDS if data.shape[1] == measured else ())
    cols = {f: data[:, 1 + i * n : 1 + (i + 1) * n] for i, f in enumerate(fields)}
    return SimResult(
        scenario=scenario.name, controller=controller, t=data[:, 0], q=cols["q"], dq=cols["dq"],
        q_ref=cols["q_ref"], dq_ref=np.full_like(cols["q"], np.nan), tau=cols["tau"],
        d=cols["d"], signals={logged[-1]: cols[logged[-1]],
                              components.role_signal("sliding"): np.zeros_like(cols["q"])},
        state_final=np.empty(0),
        success=bool(np.all(np.isfinite(cols["q"]))), message="read from " + path.name,
        phases=scenario.phases(), q_meas=cols.get("q_meas"), dq_meas=cols.get("dq_meas"),
    )  # fmt: skip


def run_info() -> dict[str, Any]:
    """Where and how results were made: ftcarm's version, the time, the platform, the command."""
    import platform
    import shlex
    import sys

    from ftcarm import __version__

    return {
        "ftcarm_version": __version__,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": _cpu_name(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "command": shlex.join(["ftcarm", *sys.argv[1:]]),
    }


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor()


def estimate_quality(result: SimResult, t0: float) -> dict[str, Any] | None:
    """How D̂ follows d_t from ``t0`` on: per-joint correlation and RMS of d_t - D̂."""
    if not np.any(result.d_hat):
        return None
    m = result.t >= t0
    d, dh = result.d[m], result.d_hat[m]
    return {
        "t0": t0,
        "correlation": correlation(d, dh).tolist(),
        "rms_d": np.sqrt(np.mean(d**2, axis=0)).tolist(),
        "rms_estimation_error": np.sqrt(np.mean((d - dh) ** 2, axis=0)).tolist(),
    }


DIAGNOSIS_CALIBRATION = (
    "thresholds per controller from one run of the scenario's fault-free copy (every fault's "
    "onset past the end: the plant of faults = (), bit for bit), at the target false-alarm "
    "rate; where that run is too short to show the rate (e.g. 30 s at 1 per hour) they are "
    "margin x the smallest thresholds with no alarm on it (docs/diagnosis.md)"
)


def diagnosis_summary(diagnoses: Mapping[str, Any]) -> dict[str, Any]:
    """summary.json's ``"diagnosis"``: how the thresholds were set and, per controller, its
    :meth:`~ftcarm.analysis.diagnosis.Diagnosis.as_dict` (or ``{"skipped": why}``)."""
    ctrl = {name: ({"skipped": d} if isinstance(d, str) else d.as_dict())
            for name, d in diagnoses.items()}  # fmt: skip
    return {"calibration": DIAGNOSIS_CALIBRATION, "controllers": ctrl}


def summary(
    scenario: Any, results: Mapping[str, SimResult], meta: Mapping[str, Any] | None = None,
    diagnoses: Mapping[str, Any] | None = None,
) -> dict[str, Any]:  # fmt: skip
    first_fault = min((f.onset for f in scenario.faults), default=0.0)
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "source": scenario.source,
        "run": dict(meta or run_info()),
        "units": dict(METRIC_UNITS),
        "controllers": {},
    }
    for name, res in results.items():
        entry = res.summary()
        entry["status"] = res.status
        entry["message"] = res.message
        est = estimate_quality(res, first_fault)
        if est is not None:
            entry["estimate"] = est
        out["controllers"][name] = entry
    if diagnoses is not None:
        out["diagnosis"] = diagnosis_summary(diagnoses)
    if scenario.name == "paper":
        out["paper_table2"] = {"rmse_deg": paper_table2(), "note": "the paper's arm, not ours"}
    return out


FIGURES = (
    "fig4_tracking.png", "fig5_error.png", "fig6_estimate.png", "fig7_estimation_error.png",
    "fig8_torque.png", "diagnosis.png",
)  # fmt: skip
"""Every figure name :func:`ftcarm.outputs.plots.paper_figures` may write."""


def metrics_csv(results: Mapping[str, SimResult]) -> str:
    """Every controller's metrics (:meth:`SimResult.metrics`) as CSV: one row per
    controller, window (``all``, ``phase1``..., ``fault1``...) and joint."""
    keys = [*(m.key for m in METRICS), "peak_error_deg", "recovery_s"]
    names = ["controller", "window", "t0_s", "t1_s", "joint", *map(metric_column, keys)]
    lines = [",".join(names)]

    def cell(v: Any) -> str:
        return "" if v is None else repr(float(v))

    for name, res in results.items():
        m = res.metrics()
        t_end = float(res.t[-1])
        windows = [("all", 0.0, t_end, m["overall"])]
        windows += [(f"phase{i + 1}", p["t0"], p["t1"], p) for i, p in enumerate(m["phases"])]
        for i, f in enumerate(m["faults"]):
            t1 = m["faults"][i + 1]["onset"] if i + 1 < len(m["faults"]) else t_end
            windows.append((f"fault{i + 1}", f["onset"], t1, f))
        for label, t0, t1, d in windows:
            for j in range(res.q.shape[1]):
                vals = [cell(d[k][j]) if k in d else "" for k in keys]
                lines.append(",".join([name, label, repr(float(t0)), repr(float(t1)),
                                       str(j + 1), *vals]))  # fmt: skip
    return "\n".join(lines) + "\n"


def output_names(
    controllers: Iterable[str], figures: bool, files: Iterable[str] = (),
    figure_names: Iterable[str] = FIGURES,
) -> list[str]:  # fmt: skip
    """The names a run writes into its folder (the figures that it may write)."""
    return ["summary.json", "metrics.csv", *(f"{c}.csv" for c in controllers), *files,
            *(figure_names if figures else ())]  # fmt: skip


def check_out(
    out_dir: Path, controllers: Iterable[str], figures: bool, files: Iterable[str] = (),
    figure_names: Iterable[str] = FIGURES,
) -> None:  # fmt: skip
    """Refuse, before any work, a results folder that :func:`write_results` would refuse."""
    names = output_names(controllers, figures, files, figure_names)
    outdir.check_run_outputs(Path(out_dir), names)


def write_results(
    out_dir: Path,
    scenario: Any,
    results: Mapping[str, SimResult],
    figures: Callable[[Path], list[Path]] | None = None,
    files: Mapping[str, str] | None = None,
    meta: Mapping[str, Any] | None = None,
    figure_names: Iterable[str] = FIGURES,
    diagnoses: Mapping[str, Any] | None = None,
) -> Path:
    """Write summary.json, a CSV per controller, the text ``files`` (name -> text) and the
    figures (``figure_names``: every name ``figures`` may write) into ``out_dir``,
    replacing only the files ftcarm owns there (:mod:`ftcarm.outdir`).

    ``meta`` goes into summary.json's ``"run"`` entry (version, time, command line...);
    ``diagnoses`` (controller -> :class:`~ftcarm.analysis.diagnosis.Diagnosis` or a message) into
    its ``"diagnosis"``.
    """
    out_dir = Path(out_dir)
    files = dict(files or {})

    def write(staging: Path) -> None:
        with open(staging / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(summary(scenario, results, meta, diagnoses), fh, indent=2)
            fh.write("\n")
        (staging / "metrics.csv").write_text(metrics_csv(results), encoding="utf-8")
        for name, res in results.items():
            write_csv(staging / f"{name}.csv", res)
        for name, text in files.items():
            (staging / name).write_text(text, encoding="utf-8")
        if figures is not None:
            figures(staging)

    names = output_names(results, figures is not None, files, figure_names)
    outdir.write_run_files(out_dir, names, write)
    return out_dir


# ---------------------------------------------------------------- terminal tables


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table (summary.md, comparison.md)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def table2(results: Mapping[str, SimResult], with_paper: bool) -> str:
    """RMSE per joint (deg) for each controller, the paper's Table 2 beside."""
    names = list(results)
    n = next(iter(results.values())).q.shape[1]
    head = ["Joint"] + [f"{display_name(c)} (deg)" for c in names]
    rows = [[str(i + 1)] for i in range(n)]
    for c in names:
        val = results[c].rmse()
        for i in range(n):
            rows[i].append(f"{val[i]:.4f}")
    if with_paper:
        paper = paper_table2()
        for c in names:
            if c in paper:
                head.append(f"paper {display_name(c)}")
                for i in range(n):
                    rows[i].append(f"{paper[c][i]:.4f}")
    rad_head = [f"{display_name(c)} (rad)" for c in names]
    head += rad_head
    for c in names:
        val = results[c].rmse(degrees=False)
        for i in range(n):
            rows[i].append(f"{val[i]:.5f}")
    return _format(head, rows) + _status_notes(results)


def _status_notes(results: Mapping[str, SimResult]) -> str:
    """A line under a table per controller whose run did not complete (its RMSE over the
    whole run or a later phase is NaN: the run has no samples there)."""
    return "".join(
        f"\n{display_name(c)}: {res.status} ({res.message.removeprefix(c + ': ')})"
        for c, res in results.items() if not res.success
    )  # fmt: skip


def phase_table(results: Mapping[str, SimResult]) -> str:
    """Per-phase RMSE (deg) for every controller and joint."""
    names = list(results)
    first = next(iter(results.values()))
    n = first.q.shape[1]
    head = ["Phase", "Controller"] + [f"J{i + 1}" for i in range(n)]
    rows = []
    for ph in first.phases:
        label = f"[{ph.t0:g}, {ph.t1:g}{']' if ph.closed else ')'}"
        for c in names:
            val = results[c].rmse(t0=ph.t0, t1=None if ph.closed else ph.t1)
            rows.append([label, display_name(c)] + [f"{v:.4f}" for v in val])
    return _format(head, rows)


def diagnosis_table(diagnoses: Mapping[str, Any]) -> str:
    """Per controller, residual and detector: the first detection and the re-armed one
    (time, isolated joints, class guess), and the delay against the true onset."""
    head = ["Controller", "Residual", "Detector", "Detected (s)", "Delay (s)", "Joints",
            "Class", "Re-armed (s)", "Delay (s)", "Joints", "Class"]  # fmt: skip
    rows = []
    for name, diag in diagnoses.items():
        if isinstance(diag, str):
            rows.append([display_name(name), diag] + [""] * (len(head) - 2))
            continue
        for res, per in diag.detections.items():
            for kind, stages in per.items():
                row = [display_name(name), res, kind]
                for i in range(2):
                    d = stages[i] if i < len(stages) else None
                    ev = diag.evaluation[res][kind][i] if d is not None else None
                    row += _detection_cells(d, ev)
                rows.append(row)
    return _format(head, rows)


def _detection_cells(d: Any, ev: dict[str, Any] | None) -> list[str]:
    if d is None or not d.detected:
        return ["-", "", "", ""]
    if ev is None or ev.get("false_alarm"):
        delay = "false alarm" if ev is not None else ""
    else:
        delay = f"{ev['delay']:.2f}"
    joints = ",".join(str(j + 1) for j in d.joints)
    return [f"{d.time:.2f}", delay, joints, str(d.fault_class)]


def _format(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    line = "  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))
    rule = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join([line, rule, *body])
