"""Results on disk and on the terminal: summary.json, per-controller CSV, tables.

Output contract (other tools read these):

- ``summary.json``: ``{"scenario": name, "controllers": {name: {"rmse_deg": [n],
  "rmse_rad": [n], "phases": [{"t0", "t1", "rmse_deg", "rmse_rad"}, ...]}}}``
  plus informational keys (``paper_table2``, ``estimate``, ``units``).
- ``<controller>.csv``: one row per controller sample; columns ``t, q1..qn,
  q_ref1..q_refn, dq1..dqn, tau1..taun, d1..dn, d_hat1..d_hatn``; SI units, radians.

:func:`write_results` writes into a temporary folder beside the target and
moves it into place only when everything is written, so a failed run leaves an
existing results folder as it was.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import correlation
from .simulator import SimResult

# The paper's Table 2 (RMSE, degrees, on the paper's unpublished arm): a reference only.
PAPER_TABLE2 = {
    "smc": [5.1409, 5.2411, 5.5501, 3.4810],
    "smc_rbf": [2.2537, 1.9933, 2.8485, 1.7519],
}
DISPLAY = {"smc": "SMC", "smc_rbf": "SMC-RBFNN"}
CSV_FIELDS = ("q", "q_ref", "dq", "tau", "d", "d_hat")


def display_name(controller: str) -> str:
    return DISPLAY.get(controller, controller)


def csv_columns(n: int) -> list[str]:
    return ["t"] + [f"{f}{i + 1}" for f in CSV_FIELDS for i in range(n)]


def write_csv(path: Path, result: SimResult) -> None:
    n = result.q.shape[1]
    data = np.column_stack([result.t] + [getattr(result, f) for f in CSV_FIELDS])
    np.savetxt(path, data, delimiter=",", header=",".join(csv_columns(n)), comments="", fmt="%.10g")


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


def summary(scenario: Any, results: Mapping[str, SimResult]) -> dict[str, Any]:
    first_fault = min((f.onset for f in scenario.faults), default=0.0)
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "source": scenario.source,
        "units": {"rmse_deg": "deg", "rmse_rad": "rad", "t0": "s", "t1": "s"},
        "controllers": {},
    }
    for name, res in results.items():
        entry = res.summary()
        entry["message"] = res.message
        est = estimate_quality(res, first_fault)
        if est is not None:
            entry["estimate"] = est
        out["controllers"][name] = entry
    if scenario.name == "paper":
        out["paper_table2"] = {"rmse_deg": PAPER_TABLE2, "note": "the paper's arm, not ours"}
    return out


def write_results(
    out_dir: Path,
    scenario: Any,
    results: Mapping[str, SimResult],
    figures: Callable[[Path], list[Path]] | None = None,
) -> Path:
    """Write summary.json, a CSV per controller and the figures; replace ``out_dir`` atomically."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700; results are ordinary files
        with open(tmp / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(summary(scenario, results), fh, indent=2)
            fh.write("\n")
        for name, res in results.items():
            write_csv(tmp / f"{name}.csv", res)
        if figures is not None:
            figures(tmp)
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def _replace_dir(new: Path, target: Path) -> None:
    """Move ``new`` to ``target``; an old ``target`` is removed only after the move."""
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
    try:
        os.replace(new, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


# ---------------------------------------------------------------- terminal tables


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
        for c in names:
            if c in PAPER_TABLE2:
                head.append(f"paper {display_name(c)}")
                for i in range(n):
                    rows[i].append(f"{PAPER_TABLE2[c][i]:.4f}")
    rad_head = [f"{display_name(c)} (rad)" for c in names]
    head += rad_head
    for c in names:
        val = results[c].rmse(degrees=False)
        for i in range(n):
            rows[i].append(f"{val[i]:.5f}")
    return _format(head, rows)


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


def _format(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    line = "  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))
    rule = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join([line, rule, *body])
