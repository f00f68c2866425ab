"""report.html (ftcarm.outputs.webreport) without a browser: self-contained, holds the run's
numbers, frames and fault onsets, is an owned output, and is refused for foreign folders.
The browser's view of it is tests/test_report_browser.py."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ftcarm
from ftcarm.analysis.sweep import load_sweep
from ftcarm.analysis.sweep_store import Store
from ftcarm.outputs.webreport import MAX_FRAMES, MAX_POINTS, REPORT
from ftcarm.outputs.webreport_page import subsample
from tests.conftest import bias_scenario_file, short_tree_scenario_file
from tests.conftest import short_scenario_file as _short

TIMEOUT = 300  # s: bound on every subprocess wait
SPEC_RE = re.compile(r'<script type="application/json" data-plot="([\w-]+)">(.*?)</script>', re.S)


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)  # the ftcarm under test, also from another working directory
    src = str(Path(ftcarm.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", *args],
        capture_output=True, text=True, cwd=cwd, timeout=TIMEOUT, env=env,
    )  # fmt: skip


def _specs(text: str) -> dict[str, dict]:
    """Each plot's embedded figure, by the id of its div."""
    return {div: json.loads(body) for div, body in SPEC_RE.findall(text)}


def _array(v: object) -> np.ndarray:
    """A trace's array as Plotly embeds it: a list or a base64 typed array."""
    if isinstance(v, dict) and "bdata" in v:
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=v["dtype"])
    return np.asarray(v)


@pytest.fixture(scope="module")
def run_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("webreport")
    out = tmp / "out"
    proc = _cli("run", str(_short(tmp)), "--out", str(out), "--no-figures", "-q")
    assert proc.returncode == 0, proc.stderr
    proc = _cli("report", str(out))
    return proc, out


def test_report_prints_one_line_path_and_size(run_report):
    proc, out = run_report
    assert proc.returncode == 0, proc.stderr
    size = (out / REPORT).stat().st_size
    assert proc.stdout == f"# wrote {out / REPORT} ({size / 1e6:.1f} MB)\n"
    assert size < 8e6  # plotly.js (~4.8 MB) once, and a short run


def test_report_is_self_contained(run_report):
    from plotly.offline import get_plotlyjs

    text = (run_report[1] / REPORT).read_text(encoding="utf-8")
    bundle = get_plotlyjs()
    assert text.count(bundle) == 1  # plotly.js embedded, once
    ours = text.replace(bundle, "")
    assert not re.search(r"<script[^>]*\bsrc\s*=", ours, re.I)
    assert not re.search(r"<link[^>]*\bhref\s*=", ours, re.I)
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|file:|//)""", ours, re.I)
    markup = SPEC_RE.sub("", ours)  # the page without the data (base64 may spell anything)
    assert "cdn" not in markup.lower() and "http:" not in markup and "https:" not in markup
    assert not re.search(r"\bimport\s*\(|fetch\s*\(|XMLHttpRequest", markup)
    for div, spec in _specs(text).items():  # no URL in the figures either
        assert not re.search(r'"(https?:|file:|//)', json.dumps(spec)), div


def test_report_holds_the_tables_of_summary_json(run_report):
    out = run_report[1]
    text = (out / REPORT).read_text(encoding="utf-8")
    summary = json.loads((out / "summary.json").read_text())
    assert "short" in text and "SMC-RBFNN" in text
    for entry in summary["controllers"].values():
        for v in entry["rmse_deg"]:
            assert f"<td>{v:.4f}</td>" in text
        for v in entry["rmse_rad"]:
            assert f"<td>{v:.5f}</td>" in text
        for ph in entry["phases"]:
            for v in ph["rmse_deg"]:
                assert f"<td>{v:.4f}</td>" in text
    for label in ("[0, 1)", "[1, 2)", "[2, 3]"):
        assert f"<td>{label}</td>" in text
    assert "<summary>scenario.toml</summary>" in text and "duration = 3.0" in text


def test_time_plots_mark_the_fault_onsets_and_share_one_time_axis(run_report):
    specs = _specs((run_report[1] / REPORT).read_text(encoding="utf-8"))
    assert list(specs) == ["plot-time", "plot-task", "plot-3d"]
    fig, shared_x = specs["plot-time"]["fig"], _array(specs["plot-time"]["extra"]["x"])
    assert len(shared_x) == 301 and shared_x[-1] == pytest.approx(3.0)  # every sample
    n_subplots = 4 * 4  # rows (θ, error, τ, d) x joints
    xs = [s["x0"] for s in fig["layout"]["shapes"] if s["type"] == "line"]
    assert sorted(set(xs)) == [1.0, 2.0] and len(xs) == 2 * n_subplots
    axes = [k for k in fig["layout"] if k.startswith("xaxis")]
    assert len(axes) == n_subplots
    assert all(fig["layout"][a].get("matches") == "x" for a in axes)
    texts = [a.get("text", "") for a in fig["layout"]["annotations"]]
    assert "friction" in texts and "α = 0.5" in texts
    names = {tr["name"] for tr in fig["data"]}
    assert {"θd (reference)", "SMC", "SMC-RBFNN", "SMC-RBFNN: D̂"} <= names
    for tr in fig["data"]:  # the time axis is embedded once, for every trace
        assert "x" not in tr and len(_array(tr["y"])) == len(shared_x) <= MAX_POINTS + 1
    task = specs["plot-task"]["fig"]
    assert {tr["name"] for tr in task["data"]} == {"x_d (reference)", "SMC", "SMC-RBFNN"}


def test_the_3d_view_is_animated_over_time_with_the_active_faults(run_report):
    spec = _specs((run_report[1] / REPORT).read_text(encoding="utf-8"))["plot-3d"]
    fig, times = spec["fig"], spec["extra"]["frame_times"]
    frames = fig["frames"]
    assert 2 <= len(frames) <= MAX_FRAMES + 1 and len(frames) == len(times)
    assert times[0] == 0.0 and times[-1] == pytest.approx(3.0)
    assert np.all(np.diff(times) > 0)
    assert [f["name"] for f in frames] == [str(k) for k in range(len(frames))]
    for f, t in zip(frames, times, strict=True):
        title = f["layout"]["title"]["text"]
        assert title.startswith(f"t = {t:.2f} s")
        assert ("friction" in title) == (t >= 1.0) and ("α = 0.5" in title) == (t >= 2.0)
        assert f["traces"] == [0, 1] and len(f["data"]) == 2
        for tr in f["data"]:
            assert tr["type"] == "scatter3d" and len(_array(tr["x"])) == 4 + 2  # base..tool
    assert "active faults: none" in frames[0]["layout"]["title"]["text"]
    slider = fig["layout"]["sliders"][0]
    assert [s["args"][0] for s in slider["steps"]] == [[f["name"]] for f in frames]
    assert fig["layout"]["updatemenus"][0]["buttons"][0]["label"].endswith("play")


def test_manifest_lists_the_report(run_report):
    out = run_report[1]
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert {"report.html", "summary.json", "smc.csv", "smc_rbf.csv", "scenario.toml"} <= set(files)
    assert not [p for p in out.iterdir() if p.name.startswith(".ftcarm-staging-")]


def test_a_report_html_not_written_by_ftcarm_is_kept(run_report, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(run_report[1], folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["files"]["report.html"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    (folder / REPORT).write_text("mine")
    proc = _cli("report", str(folder))
    assert proc.returncode == 2 and "not written by ftcarm" in proc.stderr
    assert (folder / REPORT).read_text() == "mine"


def test_a_foreign_folder_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    for folder in (tmp_path, tmp_path / "missing"):
        proc = _cli("report", str(folder))
        assert proc.returncode == 2, proc.stdout
        assert proc.stderr.startswith("ftcarm: error: ") and len(proc.stderr.splitlines()) == 1
        assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_subsample_keeps_the_ends_and_bounds_the_points():
    for n in (1, 2, 300, 3000, 3001, 3002, 30001, 299_999):
        idx = subsample(n, MAX_POINTS)
        assert idx[0] == 0 and idx[-1] == n - 1 and len(idx) <= MAX_POINTS + 1
        assert np.all(np.diff(idx) > 0)
    assert len(subsample(3001, MAX_POINTS)) == 3001  # the paper's 30 s at 10 ms: all of it


SPEC = """
name = "tiny"
description = "a short sweep for the report"
scenario = "short.toml"
runs = 4
seed = 7
[parameters]
alpha = { dist = "uniform", low = 0.2, high = 1.0 }
friction_onset = { dist = "uniform", low = 0.3, high = 0.9 }
k_scale = 1.0
"""


def test_a_sweep_folder_gets_box_and_scatter_plots(tmp_path):
    _short(tmp_path)
    (tmp_path / "tiny.toml").write_text(SPEC)
    out = tmp_path / "out"
    proc = _cli("sweep", "tiny.toml", "--workers", "1", "--out", str(out), "--report", "-q",
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    size = (out / REPORT).stat().st_size
    assert proc.stdout.splitlines()[-1] == f"# wrote {out / REPORT} ({size / 1e6:.1f} MB)"
    assert REPORT in Store(load_sweep(out / "sweep.toml"), out).outputs()
    text = (out / REPORT).read_text(encoding="utf-8")
    specs = _specs(text)
    assert list(specs) == ["plot-box", "plot-phase-box", "plot-scatter"]
    box = specs["plot-box"]["fig"]["data"]
    assert [tr["type"] for tr in box] == ["box", "box"]
    assert [tr["name"] for tr in box] == ["SMC", "SMC-RBFNN"]
    assert sorted(set(box[0]["x"])) == ["joint 1", "joint 2", "joint 3", "joint 4"]
    assert len(_array(box[0]["y"])) == 4 * 4  # runs x joints
    scatter = specs["plot-scatter"]["fig"]
    assert {tr["type"] for tr in scatter["data"]} == {"scattergl"}
    assert len(scatter["data"]) == 2 * 2 * 4  # varied parameters x controllers x joints
    titles = {v["title"]["text"] for k, v in scatter["layout"].items() if k.startswith("xaxis")}
    assert titles == {"alpha", "friction_onset"}  # k_scale is constant: named, not plotted
    assert "Not varied: k_scale = 1." in text
    assert re.search(r"<td>SMC</td><td>4</td><td>0</td><td>0</td>", text)  # ok, diverged, ...
    # A second report replaces the first, atomically, and leaves no temporary file.
    proc = _cli("report", str(out))
    assert proc.returncode == 0, proc.stderr
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]


# ------------------------------------------------------------ tree arms, faults that end


def _run_and_report(scenario: Path, out: Path) -> Path:
    """``ftcarm run SCENARIO --out OUT --no-figures --report``, in this process."""
    from ftcarm.cli import main

    assert main(["-q", "run", str(scenario), "--out", str(out), "--no-figures", "--report"]) == 0
    return out / REPORT


def _columns(fig: dict, n: int, dash: str) -> dict[float, set[int]]:
    """The time plots' fault lines of one dash: time -> the columns (joints) it is in."""
    out: dict[float, set[int]] = {}
    for s in fig["layout"]["shapes"]:
        if s["type"] == "line" and s["line"]["dash"] == dash:
            k = int(s["xref"][1:] or 1)  # subplot k of a rows x n grid, row-major
            out.setdefault(s["x0"], set()).add((k - 1) % n + 1)
    return out


def test_a_tree_arm_has_a_report(tmp_path):
    """The UR5 (a tree ArmModel): written, names the arm, 6 joint columns, 8-point arms in
    the 3D frames. Before: 'ArmModel' object has no attribute 'link_points', exit 1, after
    the run's results were written."""
    report = _run_and_report(short_tree_scenario_file(tmp_path, "ur5"), tmp_path / "out")
    text = report.read_text(encoding="utf-8")
    assert (
        "<td>ur5 (6 joints)</td>" in text
        and "<td>friction from 0.5 s; α = 0.5 from 1 s</td>" in text
    )
    specs = _specs(text)
    fig = specs["plot-time"]["fig"]
    assert len([k for k in fig["layout"] if k.startswith("xaxis")]) == 4 * 6
    assert _columns(fig, 6, "dash") == {0.5: set(range(1, 7)), 1.0: set(range(1, 7))}
    frames = specs["plot-3d"]["fig"]["frames"]
    assert [len(_array(tr["x"])) for tr in frames[-1]["data"]] == [6 + 2]  # base, joints, tool
    assert "α = 0.5 from 1 s" in frames[-1]["layout"]["title"]["text"]


def test_faults_that_end_are_marked_by_interval_and_joints(tmp_path):
    """Biases on joint 2 for 0.5-1.5 s and on joints 1, 4 from 1 s: the scenario table says
    so, the time plots mark the onsets (dashed) and the end (dotted) only in those joints'
    columns, and each 3D frame's title names the faults with onset <= t < end (before:
    onsets only, in every column, and a fault active from its onset on for ever)."""
    text = _run_and_report(bias_scenario_file(tmp_path), tmp_path / "out").read_text("utf-8")
    first, second = "torque_bias on joint 2, 0.5-1.5 s", "torque_bias on joints 1, 4 from 1 s"
    assert f"<td>{first}; {second}</td>" in text
    specs = _specs(text)
    fig = specs["plot-time"]["fig"]
    assert _columns(fig, 4, "dash") == {0.5: {2}, 1.0: {1, 4}}
    assert _columns(fig, 4, "dot") == {1.5: {2}}
    labels = {(a["text"], a["x"]) for a in fig["layout"]["annotations"] if "x" in a}
    assert {("torque_bias", 0.5), ("torque_bias ends", 1.5), ("torque_bias", 1.0)} <= labels
    spec = specs["plot-3d"]
    for frame, t in zip(spec["fig"]["frames"], spec["extra"]["frame_times"], strict=True):
        active = [f for f, on in ((first, 0.5 <= t < 1.5), (second, t >= 1.0)) if on]
        assert frame["layout"]["title"]["text"].endswith(
            "active faults: " + ("; ".join(active) or "none")
        ), (t, frame["layout"]["title"]["text"])


def test_run_shows_progress_of_figures_and_report(tmp_path, capsys, monkeypatch):
    """`ftcarm run --report` says on stderr how far the figures and the report are (here a
    line per step; on a terminal a bar). The five paper figures are stand-ins: the wiring
    is tested, tests/test_plots.py draws them."""
    from ftcarm import feedback
    from ftcarm.cli import main
    from ftcarm.outputs import plot_panels, plots

    monkeypatch.setattr(feedback, "LINE_EVERY", 0.0)
    blank = {name: lambda: plot_panels.new_figure((1.0, 1.0), 20) for name in plots.FIGURE_FILES}
    monkeypatch.setattr(plots, "_figure_builders", lambda *args: dict(blank))
    argv = ["run", str(bias_scenario_file(tmp_path)), "--out", str(tmp_path / "out"), "--report"]
    assert main(argv) == 0
    err = [line.rsplit(", ", 1)[0] for line in capsys.readouterr().err.splitlines()]
    assert [line for line in err if line.startswith("ftcarm: figures")] == [
        f"ftcarm: figures: {100 * k / 6:.0f}% ({k} of 6 figures" for k in range(1, 7)
    ]  # the five and diagnosis.png
    assert [line for line in err if line.startswith("ftcarm: report")] == [
        f"ftcarm: report: {100 * k / 3:.0f}% ({k} of 3 plots" for k in range(1, 4)
    ]
