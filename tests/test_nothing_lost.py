"""Nothing lost (issue 9): a test per defect found on the old main, each failing there.

Results folders hold only what ftcarm owns; sizes are bounded before they are
allocated; Ctrl-C stops work within a second; closed pipes and OS errors are
one line; long work says what it does; results folders are re-runnable.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftcarm import feedback, limits, outdir
from ftcarm.config.scenario import scenario_from_dict, scenario_text
from ftcarm.errors import ConfigError
from ftcarm.sim.simulator import simulate, simulate_batch
from tests.conftest import short_scenario_file as _short

PAPER_TOML = scenario_text("paper")


def ftcarm(*args: str, cwd: Path | None = None, env: dict | None = None, **kw):
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", *args], capture_output=True, text=True, cwd=cwd,
        env={**os.environ, **(env or {})}, **kw,
    )  # fmt: skip


def one_error_line(proc: subprocess.CompletedProcess, *words: str) -> str:
    """The run failed with exit 2 and exactly one error line (notes aside), no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("ftcarm: error:")]
    assert len(errors) == 1, proc.stderr
    for w in words:
        assert w in errors[0], errors[0]
    return errors[0]


def edited(text: str, **subs: str) -> str:
    for old, new in subs.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def scenario_error(text: str) -> ConfigError:
    import tomllib

    with pytest.raises(ConfigError) as info:
        scenario_from_dict(tomllib.loads(text), "bad.toml")
    return info.value


# ------------------------------------------------------------------ 1. results folders


def test_run_into_a_folder_of_the_users_keeps_every_file_of_theirs(tmp_path):
    thesis = tmp_path / "thesis"
    (thesis / "data").mkdir(parents=True)
    (thesis / "chapter1.tex").write_text("my thesis")
    (thesis / "data" / "raw.csv").write_text("1,2")
    proc = ftcarm("run", str(_short(tmp_path)), "--out", str(thesis), "--no-figures", "-q")
    assert proc.returncode == 0, proc.stderr
    assert (thesis / "chapter1.tex").read_text() == "my thesis"
    assert (thesis / "data" / "raw.csv").read_text() == "1,2"
    manifest = json.loads((thesis / "manifest.json").read_text())
    assert manifest["ftcarm"]["kind"] == "run"
    assert set(manifest["files"]) == {"summary.json", "metrics.csv", "smc.csv", "smc_rbf.csv",
                                      "scenario.toml"}  # fmt: skip
    assert sorted(p.name for p in thesis.iterdir()) == sorted(
        ["chapter1.tex", "data", "manifest.json", *manifest["files"]]
    )


def test_a_foreign_file_with_an_outputs_name_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("mine")
    proc = ftcarm("run", str(_short(tmp_path)), "--out", str(out), "--no-figures", "-q")
    one_error_line(proc, "summary.json", "not written by ftcarm")
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    assert (out / "summary.json").read_text() == "mine"


@pytest.fixture(scope="module")
def run_with_figures(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("figs")
    out = tmp / "out"
    proc = ftcarm("run", str(_short(tmp)), "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    return tmp, out


def test_no_figures_keeps_the_figures_of_an_earlier_run(run_with_figures):
    tmp, out = run_with_figures
    figs = {p.name: p.read_bytes() for p in out.glob("*.png")}
    assert len(figs) == 6  # fig4..fig8 and diagnosis.png
    before = json.loads((out / "manifest.json").read_text())["files"]
    proc = ftcarm("run", str(_short(tmp)), "--out", str(out), "--no-figures", "-q")
    assert proc.returncode == 0, proc.stderr
    assert {p.name: p.read_bytes() for p in out.glob("*.png")} == figs
    after = json.loads((out / "manifest.json").read_text())["files"]
    assert set(after) == set(before)  # the figures stay listed as ftcarm's, with their run's time
    assert all(after[f] == before[f] for f in figs)


@pytest.mark.parametrize("name", [".", "", "..", "../../x", "/abs/path", ".hidden", "a/b"])
def test_scenario_names_are_safe_slugs(name):
    err = scenario_error(edited(PAPER_TOML, **{'name = "paper"': f"name = {json.dumps(name)}"}))
    assert err.key == "name" and "not a valid name" in str(err)


def test_an_out_path_that_is_a_file_is_refused_and_kept(tmp_path):
    important = tmp_path / "important.txt"
    important.write_text("keep")
    proc = ftcarm("run", str(_short(tmp_path)), "--out", str(important), "--no-figures", "-q")
    one_error_line(proc, "important.txt", "is a file")
    assert important.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["important.txt", "short.toml"]


def test_controllers_option_naming_nothing(tmp_path):
    out = tmp_path / "out"
    proc = ftcarm("run", str(_short(tmp_path)), "--controllers", " , ", "--no-figures",
                  "--out", str(out))  # fmt: skip
    one_error_line(proc, "--controllers", "names no controller")
    assert not out.exists()


def test_stale_staging_folder_of_a_killed_run_is_cleaned(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # its pid is free now
    stale = out / f"{outdir.STAGING_PREFIX}{dead.pid}-abc"
    stale.mkdir()
    (stale / "smc.csv").write_bytes(b"0" * 1000)
    mine = out / f"{outdir.STAGING_PREFIX}{os.getpid()}-live"  # a live process's: kept
    mine.mkdir()
    proc = ftcarm("run", str(_short(tmp_path)), "--out", str(out), "--no-figures", "-q")
    assert proc.returncode == 0, proc.stderr
    assert not stale.exists() and mine.exists()


def test_out_dot_writes_into_the_working_folder(tmp_path):
    scenario = _short(tmp_path)
    proc = ftcarm("run", str(scenario), "--out", ".", "--no-figures", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "summary.json").exists() and scenario.read_text() == _short(
        tmp_path
    ).read_text()


def test_unwritable_out_is_one_line(tmp_path):
    # Root ignores permission bits, so use a place nobody can create folders in.
    proc = ftcarm("run", str(_short(tmp_path)), "--out", "/proc/ftcarm-test/x", "--no-figures")
    one_error_line(proc, "/proc")


def test_a_run_folder_is_not_a_sweep_folder_and_back(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"spec_hash": "abc"}))
    proc = ftcarm("run", str(_short(tmp_path)), "--out", str(out), "--no-figures", "-q")
    one_error_line(proc, "sweep's results folder")


# ------------------------------------------------------------------ 2. bounded inputs


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("sample_time = 0.01", "sample_time = 1e-9", "simulation.sample_time"),
        ("duration = 30.0", "duration = 1e12", "simulation.duration"),
        ("duration = 30.0", "duration = 1e300", "simulation.duration"),
        ("substeps = 10 ", "substeps = 1000000000 ", "simulation.substeps"),
        ("neurons = 100 ", "neurons = 100000000 ", "controllers.smc_rbf.rbf.neurons"),
    ],
)
def test_sizes_are_bounded_before_allocation(old, new, key):
    err = scenario_error(edited(PAPER_TOML, **{old: new}))
    assert err.key == key
    assert "limit" in err.message or "far too many" in err.message
    if "limit" in err.message:
        assert limits.MEMORY_ENV in err.message or limits.SECONDS_ENV in err.message


def test_limits_are_settings(monkeypatch):
    text = edited(PAPER_TOML, **{"substeps = 10 ": "substeps = 5000 "})
    monkeypatch.setenv(limits.SECONDS_ENV, "10")
    assert scenario_error(text).key == "simulation.substeps"
    monkeypatch.setenv(limits.SECONDS_ENV, "1e6")
    import tomllib

    assert scenario_from_dict(tomllib.loads(text), "ok.toml").simulation.substeps == 5000
    monkeypatch.setenv(limits.MEMORY_ENV, "1M")
    assert scenario_error(text).key == "simulation.substeps"  # 3001 samples x 2 runs > 1 MB
    monkeypatch.setenv(limits.MEMORY_ENV, "lots")
    with pytest.raises(ConfigError, match="FTCARM_MAX_MEMORY"):
        limits.max_memory()


def test_huge_runs_is_refused_at_once(tmp_path):
    t0 = time.monotonic()
    proc = ftcarm("sweep", "paper-robustness", "--runs", "10000000000000", "--out",
                  str(tmp_path / "s"), timeout=60)  # fmt: skip
    one_error_line(proc, "--runs", limits.MEMORY_ENV)
    assert time.monotonic() - t0 < 30 and not (tmp_path / "s").exists()


def test_sweep_runs_and_chunk_in_the_spec_are_bounded(tmp_path):
    from ftcarm.analysis.sweep import load_sweep

    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "paper"\nruns = 10000000000000\n')
    with pytest.raises(ConfigError) as info:
        load_sweep(spec)
    assert info.value.key == "runs"
    spec.write_text('scenario = "paper"\nruns = 10\nchunk = 100000000\n')
    with pytest.raises(ConfigError) as info:
        load_sweep(spec)
    assert info.value.key == "chunk"
    spec.write_text(
        'scenario = "paper"\nruns = 4\n[parameters]\nsample_time = { dist = "grid", values = '
        "[0.01, 1e-9] }\n"
    )
    with pytest.raises(ConfigError) as info:
        load_sweep(spec)
    assert info.value.key == "parameters.sample_time.values[2]"


# ------------------------------------------------------------------ 3. Ctrl-C


def _long_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "long.toml"
    path.write_text(edited(PAPER_TOML, **{"duration = 30.0": "duration = 600.0",
                                          "substeps = 10 ": "substeps = 100 "}))  # fmt: skip
    return path


def _default_sigint() -> None:
    """In a child: Ctrl-C as a terminal gives it, even when the tests run where SIGINT is
    ignored (a background job of a non-interactive shell), which children inherit and in
    which Python installs no KeyboardInterrupt handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def sigint_raises():
    """KeyboardInterrupt on SIGINT in this process for the test, whatever it inherited."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def _interrupt_after(proc: subprocess.Popen, ready: str, stream: str = "stdout") -> float:
    """Wait for a line containing ``ready``, then a second, then SIGINT; the seconds to exit."""
    pipe = getattr(proc, stream)
    while ready not in pipe.readline():
        assert proc.poll() is None, proc.communicate()
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=30)
    return time.monotonic() - t0


def test_ctrl_c_stops_a_compiled_run_within_a_second(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcarm", "run", str(_long_scenario(tmp_path)), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint,
    )  # fmt: skip
    with proc:
        seconds = _interrupt_after(proc, "# scenario")
        err = proc.communicate()[1]
    assert proc.returncode == 130 and seconds < 1.0, (seconds, err)
    assert err.strip().splitlines()[-1] == "ftcarm: interrupted" and "Traceback" not in err
    assert not out.exists()


def test_ctrl_c_stops_a_batch_within_a_second(paper, sigint_raises):
    sc = paper.replace(simulation=replace(paper.simulation, duration=300.0, substeps=50))
    short = replace(sc, simulation=replace(sc.simulation, duration=0.1))  # faults never act
    simulate_batch([short] * 2, "smc")  # warm: the kernel a batch of several runs uses
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        simulate_batch([sc] * 4, "smc")
    assert time.monotonic() - t0 < 0.5 + 1.0
    timer.join()


def test_ctrl_c_stops_a_sweep_and_keeps_its_finished_parts(tmp_path):
    spec = tmp_path / "s.toml"
    # Runs of about a second each, in chunks of one: the interrupt lands inside a compiled run.
    long = {"duration = 3.0": "duration = 300.0", "substeps = 10 ": "substeps = 40 "}
    scenario = _short(tmp_path, long)
    spec.write_text(f'scenario = "{scenario.name}"\nruns = 400\nchunk = 1\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftcarm", "sweep", str(spec), "--out", str(out), "--workers", "1"]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          preexec_fn=_default_sigint) as proc:  # fmt: skip
        deadline = time.monotonic() + 120
        while len(list(out.glob("part-*.parquet"))) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
        time.sleep(0.3)  # into the next chunk's runs
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        seconds = time.monotonic() - t0
        err = proc.communicate()[1]
    assert proc.returncode == 130 and seconds < 1.0, (seconds, err)
    assert "ftcarm: interrupted" in err and "Traceback" not in err
    parts = list(out.glob("part-*.parquet"))
    assert len(parts) >= 2 and not list(out.glob(".*tmp*"))


# ------------------------------------------------------------------ 4. pipes, OS errors


@pytest.mark.parametrize("unbuffered", [False, True], ids=["buffered", "unbuffered"])
@pytest.mark.parametrize("args", [["run", "--no-figures", "-q"], ["arm", "show", "paper"]])
def test_closed_stdout_is_quiet(tmp_path, args, unbuffered):
    """`ftcarm run | head -1`: the reader is gone before ftcarm writes (made certain here by
    closing the pipe's read end first): no BrokenPipeError traceback, exit 141. Both with a
    buffered stdout (a user's shell) and with PYTHONUNBUFFERED set (these machines' CI): with
    a buffered stdout the text is written when it is flushed, which must happen inside the
    CLI's handler, not at interpreter exit."""
    if args[0] == "run":
        args = [*args, str(_short(tmp_path)), "--out", str(tmp_path / "out")]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "ftcarm", *args], stdout=w, env=env,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path)  # fmt: skip
    finally:
        os.close(w)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""
    if args[0] == "run":
        assert (tmp_path / "out" / "summary.json").exists()  # the results were written first


def test_malformed_scheduler_is_one_line_at_once(tmp_path):
    t0 = time.monotonic()
    proc = ftcarm("sweep", "paper-robustness", "--runs", "2", "--scheduler", "notaurl",
                  "--out", str(tmp_path / "s"), timeout=60)  # fmt: skip
    one_error_line(proc, "--scheduler", "notaurl")
    assert time.monotonic() - t0 < 20


@pytest.mark.parametrize("kind", ["file", "unwritable"])
def test_sweep_out_that_cannot_be_used(tmp_path, kind):
    out = tmp_path / "f.txt" if kind == "file" else Path("/proc/ftcarm-test")
    if kind == "file":
        out.write_text("keep")
    proc = ftcarm("sweep", "paper-robustness", "--runs", "2", "--out", str(out))
    one_error_line(proc, str(out) if kind == "file" else "/proc")
    if kind == "file":
        assert out.read_text() == "keep"


def test_sweep_into_a_folder_with_someone_elses_summary(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / "summary.md").write_text("my notes")
    (out / "other.txt").write_text("x")
    proc = ftcarm("sweep", "paper-robustness", "--runs", "2", "--out", str(out))
    one_error_line(proc, "summary.md", "not written by ftcarm")
    assert sorted(p.name for p in out.iterdir()) == ["other.txt", "summary.md"]


# ------------------------------------------------------------------ 5. feedback, exit codes


def test_sweep_whose_every_run_failed_exits_1(tmp_path):
    scenario = _short(tmp_path, {"max_speed = 100.0": "max_speed = 0.001"})
    spec = tmp_path / "s.toml"
    spec.write_text(f'scenario = "{scenario.name}"\nruns = 2\n')
    proc = ftcarm("sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "99")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert "is more than the" in proc.stderr  # --workers capped, with a warning
    header = [i for i, ln in enumerate(lines) if ln.startswith("ftcarm: sweep 's': 2 runs")]
    assert header and header[0] < len(lines) - 1  # the header comes before the work
    assert lines[-1].startswith("ftcarm: error: every run of sweep 's' failed")
    assert "Traceback" not in proc.stderr


def test_a_grid_larger_than_the_runs_is_said(tmp_path, capsys):
    from ftcarm.analysis.sweep import load_sweep, run_sweep

    scenario = _short(tmp_path)
    spec = tmp_path / "g.toml"
    spec.write_text(
        f'scenario = "{scenario.name}"\nruns = 2\ncontrollers = ["smc"]\n[parameters]\n'
        'alpha = { dist = "grid", values = [0.5, 0.6, 0.7] }\n'
    )
    run_sweep(load_sweep(spec), tmp_path / "out", workers=1, summary=False)
    assert "the grids have 3 combinations and 2 runs take only the first" in capsys.readouterr().err


def test_progress_lines_when_not_a_terminal(monkeypatch, capsys):
    monkeypatch.setattr(feedback, "LINE_EVERY", 0.0)
    with feedback.Progress(10, "work", unit="run") as p:
        p.set(5)
        p.set(10)
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "ftcarm: work: 50% (5 of 10 runs, 0 s)",
        "ftcarm: work: 100% (10 of 10 runs, 0 s)",
    ]
    feedback.set_quiet(True)
    try:
        with feedback.Progress(10, "work") as p:
            p.set(10)
        feedback.note("hidden")
    finally:
        feedback.set_quiet(False)
    assert capsys.readouterr().err == ""


def test_simulate_reports_progress_to_its_bar(paper, monkeypatch, capsys):
    monkeypatch.setattr(feedback, "LINE_EVERY", 0.0)
    sc = paper.replace(simulation=replace(paper.simulation, duration=20.0))
    simulate(sc, "smc", progress=True)
    assert "of 2001 samples" in capsys.readouterr().err


def test_win_rates_have_a_tolerance():
    import pyarrow as pa

    from ftcarm.analysis.sweep_report import win_rates

    table = pa.table({
        "run": [0, 0, 1, 1, 2, 2], "controller": ["a", "b"] * 3, "status": ["ok"] * 6,
        "x": [1.0, 1.001, 1.0, 0.5, 1.0, 2.0],
    })  # fmt: skip
    w = win_rates(table, "b", "a", ["x"])
    assert w["n"] == 3 and w["per_column"] == [pytest.approx(1 / 3)]
    assert w["ties_per_column"] == [pytest.approx(1 / 3)] and w["tolerance"] == 0.01


# ------------------------------------------------------------------ 6. reproducible


def test_the_saved_scenario_reruns_bit_for_bit(run_with_figures, tmp_path):
    _, out = run_with_figures
    summary = json.loads((out / "summary.json").read_text())
    run = summary["run"]
    assert run["ftcarm_version"] and run["platform"] and run["time"]
    assert run["command"].startswith("ftcarm run ")
    again = tmp_path / "again"
    proc = ftcarm("run", "scenario.toml", "--out", str(again), "--no-figures", "-q", cwd=out)
    assert proc.returncode == 0, proc.stderr
    for name in ("smc.csv", "smc_rbf.csv"):
        assert (again / name).read_bytes() == (out / name).read_bytes()
    assert json.loads((again / "summary.json").read_text())["controllers"] == summary["controllers"]
    np.testing.assert_array_equal(
        np.loadtxt(again / "smc.csv", delimiter=",", skiprows=1),
        np.loadtxt(out / "smc.csv", delimiter=",", skiprows=1),
    )


# ------------------------------------------------------------------ 7. docs that stand alone


def test_scenario_show_lists_every_setting():
    """`ftcarm scenario show paper` claims "every setting": each key the reader takes."""
    import dataclasses as dc
    import re as re_

    from ftcarm.components.controllers import RBFParams
    from ftcarm.config.scenario import Simulation

    keys = set(re_.findall(r"^#?\s*([a-z_]+)\s*=", PAPER_TOML, flags=re_.MULTILINE))
    names = {f.name for f in dc.fields(RBFParams)} | {f.name for f in dc.fields(Simulation)}
    names |= {"name", "description", "arm", "seed", "mass_scale", "phases"}
    assert names <= keys, names - keys
    assert "[metrics]" in PAPER_TOML


def test_shipped_files_cite_no_file_outside_the_package():
    import ftcarm

    root = Path(ftcarm.__file__).parent
    docs = Path(__file__).resolve().parents[1] / "docs"
    readme = docs.parent / "README.md"
    for path in [*root.rglob("*.py"), *root.rglob("*.toml"), *docs.glob("*.md"), readme]:
        text = path.read_text(encoding="utf-8")
        assert "shared/" not in text and "design.md" not in text, path


def test_a_results_folder_reads_back(run_with_figures, tmp_path):
    from ftcarm.outputs.report import read_results

    _, out = run_with_figures
    folder = read_results(out)
    assert list(folder.logs) == ["smc", "smc_rbf"] and folder.scenario.name == "short"
    for name, log in folder.logs.items():
        rmse = folder.summary["controllers"][name]["rmse_deg"]
        np.testing.assert_allclose(log.rmse(), rmse, rtol=1e-8)  # the CSV holds 10 digits
    with pytest.raises(ConfigError, match="not a results folder"):
        read_results(tmp_path)
