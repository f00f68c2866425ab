"""Robustness sweeps: determinism across workers and a Dask cluster, resume after a kill,
diverging runs as rows, bad specs as one-line errors (docs/sweeps.md)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ftcarm.analysis.sweep import (
    Grid,
    columns,
    load_sweep,
    phase_edges,
    run_parameters,
    run_scenario,
    run_sweep,
)
from ftcarm.cli import main
from ftcarm.config.scenario import scenario_text
from ftcarm.errors import ConfigError
from tests.conftest import OWN_PD_MODULE

TIMEOUT = 120  # s: bound on every subprocess wait

SPEC = """
name = "tiny"
description = "a short sweep for the tests"
scenario = "short.toml"
runs = {runs}
seed = 7
{extra}
[parameters]
alpha = {{ dist = "uniform", low = 0.2, high = 1.0 }}
friction_scale = {{ dist = "loguniform", low = 0.5, high = 2.0 }}
friction_onset = {{ dist = "uniform", low = 0.3, high = 0.9 }}
efficiency_onset = {{ dist = "uniform", low = 1.0, high = 1.5 }}
mass_scale = {{ dist = "grid", values = [1.0, 1.25] }}
k_scale = 1.0
"""


def _short_scenario(folder: Path, substeps: int = 10) -> Path:
    """The paper scenario cut to 2 s, friction from 0.5 s, efficiency loss from 1.2 s."""
    text = scenario_text("paper")
    edits = {"duration = 30.0": "duration = 2.0", "onset = 10.0": "onset = 0.5",
             "onset = 20.0": "onset = 1.2", 'name = "paper"': 'name = "short"'}  # fmt: skip
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new, 1)
    text, count = re.subn(r"(?m)^substeps = \d+", f"substeps = {substeps}", text)
    assert count == 1
    path = folder / "short.toml"
    path.write_text(text)
    return path


def _spec(folder: Path, runs: int = 8, extra: str = "", substeps: int = 10) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    _short_scenario(folder, substeps)
    path = folder / "tiny.toml"
    path.write_text(SPEC.format(runs=runs, extra=extra))
    return path


def _assert_same(a: pa.Table, b: pa.Table) -> None:
    """Equal column by column, NaN equal to NaN, floats bit for bit."""
    assert a.schema.names == b.schema.names
    assert a.num_rows == b.num_rows
    for name in a.schema.names:
        x = a[name].to_numpy(zero_copy_only=False)
        y = b[name].to_numpy(zero_copy_only=False)
        np.testing.assert_array_equal(x, y, err_msg=name)


def _assert_complete(table: pa.Table, runs: int, controllers: tuple[str, ...]) -> None:
    keys = list(zip(table["run"].to_pylist(), table["controller"].to_pylist(), strict=True))
    assert len(keys) == len(set(keys)), "duplicate (run, controller) rows"
    assert keys == [(r, c) for r in range(runs) for c in controllers]


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", "sweep", *args],
        capture_output=True, text=True, cwd=cwd, timeout=TIMEOUT,
    )  # fmt: skip


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return _spec(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def reference(tiny, tmp_path_factory):
    """The tiny sweep run in this process (one worker), summary included."""
    out = tmp_path_factory.mktemp("ref") / "out"
    return run_sweep(load_sweep(tiny), out, workers=1, progress=False), out


# --------------------------------------------------------------------------- spec and runs


def test_builtin_paper_robustness_spec():
    spec = load_sweep("paper-robustness")
    assert spec.runs == 1000 and spec.controllers == ("smc", "smc_rbf")
    assert spec.base.name == "paper"
    assert dict(spec.parameters)["alpha"].low == 0.2
    p = run_parameters(spec, 3)
    assert set(p) == {"alpha", "friction_scale", "friction_onset", "efficiency_onset"}
    sc = run_scenario(spec, 3)
    fric, eff = sc.faults
    assert fric.onset == p["friction_onset"] and eff.onset == p["efficiency_onset"]
    assert fric.viscous == (5.0 * p["friction_scale"],) * 4
    assert fric.coulomb == (50.0 * p["friction_scale"],) * 4
    assert eff.alpha == (p["alpha"],) * 4
    # Phases follow the run's own onsets and are Scenario.phases() when those are distinct.
    edges = phase_edges(sc)
    assert edges == [0.0, p["friction_onset"], p["efficiency_onset"], 30.0]
    assert [(ph.t0, ph.t1, ph.closed) for ph in sc.phases()] == [
        (edges[i], edges[i + 1], i == 2) for i in range(3)
    ]
    names = [n for n, _ in columns(spec)]
    assert names[:2] == ["run", "controller"] and names[-1] == "message"
    assert "rmse_deg_j4" in names and "rmse_deg_phase3_j4" in names


def test_runs_depend_only_on_seed_and_index(tiny, tmp_path):
    spec = load_sweep(tiny)
    more = spec.replace(runs=100, name="other", description="x", chunk=3)
    assert more.hash == spec.hash  # runs, name, description and chunk do not change results
    first = [run_parameters(spec, i) for i in range(8)]
    assert first == [run_parameters(more, i) for i in range(8)]
    assert spec.replace(seed=8).hash != spec.hash
    assert run_parameters(spec.replace(seed=8), 0) != run_parameters(spec, 0)
    # Dropping a parameter leaves the other parameters' draws as they were.
    fewer = spec.replace(parameters=tuple(p for p in spec.parameters if p[0] != "alpha"))
    assert fewer.hash != spec.hash
    a, b = run_parameters(spec, 5), run_parameters(fewer, 5)
    assert all(a[k] == b[k] for k in b)
    # Grids: Cartesian product, last grid fastest, cycled over the runs.
    grids = spec.replace(
        parameters=(("mass_scale", Grid((1.0, 2.0))), ("k_scale", Grid((1.0, 1.1, 1.2))))
    )
    combos = [tuple(run_parameters(grids, i).values()) for i in range(7)]
    assert combos == [(1.0, 1.0), (1.0, 1.1), (1.0, 1.2), (2.0, 1.0), (2.0, 1.1), (2.0, 1.2),
                      (1.0, 1.0)]  # fmt: skip


# --------------------------------------------------------------------------- 1. determinism


def test_outputs_and_summary(reference, tiny):
    table, out = reference
    spec = load_sweep(tiny)
    _assert_complete(table, 8, spec.controllers)
    assert table.schema.names == [n for n, _ in columns(spec)]
    assert set(table["status"].to_pylist()) == {"ok"}
    assert table.schema.metadata[b"ftcarm.spec_hash"] == spec.hash.encode()
    _assert_same(pq.read_table(out / "results.parquet"), table)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec_hash"] == spec.hash and manifest["sweep"] == "tiny"
    assert len(list(out.glob(f"part-{spec.hash}-*.parquet"))) >= 1
    text = (out / "summary.md").read_text()
    assert "| J1 | SMC |" in text and "| J4 | SMC-RBFNN |" in text
    assert "SMC-RBFNN against SMC, paired by run" in text and "all joints" in text
    for name in ("rmse_boxplot.png", "rmse_phase_boxplot.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Metrics equal what SMC-independent code computes from a plain simulate() of run 3.
    from ftcarm.sim.simulator import simulate

    sc = run_scenario(spec, 3)
    res = simulate(sc, "smc_rbf")
    row = table.filter(pa.compute.equal(table["run"], 3)).to_pylist()[1]
    assert row["controller"] == "smc_rbf"
    assert [row[f"rmse_deg_j{j}"] for j in range(1, 5)] == res.rmse().tolist()
    t_f, t_e = row["friction_onset"], row["efficiency_onset"]
    assert [row[f"rmse_deg_phase2_j{j}"] for j in range(1, 5)] == res.rmse(t0=t_f, t1=t_e).tolist()
    assert [row[f"rmse_deg_phase3_j{j}"] for j in range(1, 5)] == res.rmse(t0=t_e).tolist()


def test_two_workers_give_the_same_table(reference, tiny, tmp_path):
    table = run_sweep(load_sweep(tiny), tmp_path / "out", workers=2, progress=False, summary=False)
    _assert_same(table, reference[0])


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    """A scheduler and one single-threaded worker on 127.0.0.1, as subprocesses."""
    pytest.importorskip("distributed")
    tmp = tmp_path_factory.mktemp("dask")
    file = tmp / "scheduler.json"
    procs: list[subprocess.Popen] = []

    def start(log: str, *args: str) -> Path:
        path = tmp / log
        with open(path, "wb") as fh:
            cmd = [sys.executable, "-m", "dask", *args]
            procs.append(subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=tmp))
        return path

    def wait_for(what: str, ready) -> None:
        deadline = time.monotonic() + 60
        while not ready():
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                logs = "\n".join(p.read_text()[-2000:] for p in tmp.glob("*.log"))
                pytest.fail(f"dask {what} did not start:\n{logs}")
            time.sleep(0.1)

    try:
        sched_log = start("scheduler.log", "scheduler", "--host", "127.0.0.1", "--port", "0",
                          "--scheduler-file", str(file), "--no-dashboard")  # fmt: skip
        wait_for("scheduler", lambda: file.exists() and file.stat().st_size > 0)
        address = json.loads(file.read_text())["address"]
        start("worker.log", "worker", "--scheduler-file", str(file), "--nthreads", "1",
              "--nworkers", "1", "--no-dashboard")  # fmt: skip
        wait_for("worker", lambda: "Register worker" in sched_log.read_text())
        yield address
    finally:
        for p in reversed(procs):  # the worker (its nanny ends its process), then the scheduler
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


def test_dask_cluster_gives_the_same_table(reference, tiny, tmp_path, dask_scheduler):
    out = tmp_path / "out"
    table = run_sweep(
        load_sweep(tiny), out, scheduler=dask_scheduler, progress=False, summary=False
    )
    _assert_same(table, reference[0])
    # The same command again finds everything done.
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("part-*.parquet")}
    again = run_sweep(load_sweep(tiny), out, scheduler=dask_scheduler, progress=False)
    _assert_same(again, table)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("part-*.parquet")} == before


# --------------------------------------------------------------------------- 2. resume


def test_killed_sweep_resumes_to_the_same_table(tmp_path):
    psutil = pytest.importorskip("psutil")
    spec_path = _spec(tmp_path / "spec", runs=24, extra="chunk = 1", substeps=100)
    out = tmp_path / "out"
    log = open(tmp_path / "killed.log", "wb")  # not a pipe: the pool's workers share it
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcarm", "sweep", str(spec_path), "--out", str(out),
         "--workers", "2"],
        stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    children = []
    try:
        deadline = time.monotonic() + TIMEOUT
        while len(list(out.glob("part-*.parquet"))) < 2:
            assert proc.poll() is None, (tmp_path / "killed.log").read_text()
            assert time.monotonic() < deadline, "no parts written"
            children = psutil.Process(proc.pid).children(recursive=True) or children
            time.sleep(0.005)
        children = psutil.Process(proc.pid).children(recursive=True) or children
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=TIMEOUT)
    finally:
        log.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        # The pool's worker processes lose their parent's pipes and end by themselves.
        _, alive = psutil.wait_procs(children, timeout=30)
        for child in alive:
            child.kill()
    assert not alive, "worker processes outlived the killed sweep"
    parts = {p.name: p.stat().st_mtime_ns for p in out.glob("part-*.parquet")}
    assert 2 <= len(parts) < 24, "the sweep was not interrupted mid-way"
    assert not (out / "results.parquet").exists()

    again = _cli(str(spec_path), "--out", str(out), "--workers", "2")
    assert again.returncode == 0, again.stderr
    assert "already done" in again.stderr and "Traceback" not in again.stderr
    for name, mtime in parts.items():  # what was done stays, untouched
        assert (out / name).stat().st_mtime_ns == mtime
    spec = load_sweep(spec_path)
    resumed = pq.read_table(out / "results.parquet")
    _assert_complete(resumed, 24, spec.controllers)
    whole = run_sweep(spec, tmp_path / "whole", workers=1, progress=False, summary=False)
    _assert_same(resumed, whole)


def test_edited_spec_is_refused_then_fresh(reference, tiny, tmp_path):
    out = tmp_path / "out"
    spec = load_sweep(tiny).replace(runs=2)
    run_sweep(spec, out, workers=1, progress=False, summary=False)
    edited = spec.replace(seed=99)
    with pytest.raises(ConfigError, match="different spec"):
        run_sweep(edited, out, workers=1, progress=False, summary=False)
    table = run_sweep(edited, out, workers=1, progress=False, summary=False, fresh=True)
    assert not list(out.glob(f"part-{spec.hash}-*"))
    assert table["alpha"].to_pylist()[0] == run_parameters(edited, 0)["alpha"]
    # More runs later keep the runs done; fewer runs are a prefix of them.
    more = run_sweep(spec.replace(runs=2), tmp_path / "grow", workers=1, progress=False,
                     summary=False)  # fmt: skip
    grown = run_sweep(spec.replace(runs=8), tmp_path / "grow", workers=1, progress=False,
                      summary=False)  # fmt: skip
    _assert_same(grown, reference[0])
    _assert_same(more, reference[0].slice(0, 4))


# --------------------------------------------------------------------------- 3. divergence


def test_diverging_run_is_a_row_with_its_status(tmp_path):
    path = _spec(tmp_path, runs=2)
    text = path.read_text().replace("k_scale = 1.0", 'k_scale = { dist = "grid", values = [1, 5] }')
    path.write_text(text)
    table = run_sweep(load_sweep(path), tmp_path / "out", workers=1, progress=False)
    _assert_complete(table, 2, ("smc", "smc_rbf"))
    rows = table.to_pylist()
    assert [r["status"] for r in rows] == ["ok", "ok", "diverged", "diverged"]
    for r in rows[2:]:
        assert r["k_scale"] == 5.0 and "diverged at t =" in r["message"]
        assert all(math.isnan(r[f"rmse_deg_j{j}"]) for j in range(1, 5))
        assert math.isnan(r["rmse_deg_phase1_j1"])
    for r in rows[:2]:
        assert all(np.isfinite(r[f"rmse_deg_j{j}"]) for j in range(1, 5))
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| SMC | 1 | 1 | 0 | 0 |" in summary


# --------------------------------------------------------------------------- 4. bad input

BAD = [
    ("unknown key", "seed = 7", "seed = 7\ncolour = 1", "colour"),
    ("unknown parameter", "k_scale = 1.0", "k_scales = 1.0", "parameters.k_scales"),
    ("wrong distribution", '"loguniform"', '"normal"', "parameters.friction_scale.dist"),
    ("low > high", "low = 0.2, high = 1.0", "low = 0.8, high = 0.3", "parameters.alpha.high"),
    ("alpha above 1", "low = 0.2, high = 1.0", "low = 0.2, high = 1.5", "parameters.alpha.high"),
    ("onset past the end", "low = 1.0, high = 1.5", "low = 1.0, high = 5",
     "parameters.efficiency_onset.high"),
    ("log-uniform from 0", "low = 0.5, high = 2.0", "low = 0, high = 2.0",
     "parameters.friction_scale.low"),
    ("negative runs", "runs = 8", "runs = -3", "runs"),
    ("fractional runs", "runs = 8", "runs = 2.5", "runs"),
    ("missing scenario", 'scenario = "short.toml"', 'scenario = "nope.toml"', "scenario"),
    ("no scenario key", 'scenario = "short.toml"', "", "scenario"),
    ("unknown controller", "seed = 7", 'seed = 7\ncontrollers = ["smc", "lqr"]',
     "controllers[2]"),
    ("empty grid", "values = [1.0, 1.25]", "values = []", "parameters.mass_scale.values"),
    ("bad grid value", "values = [1.0, 1.25]", "values = [1.0, -1]",
     "parameters.mass_scale.values[2]"),
    ("extra key in a distribution", "high = 1.0 }", "high = 1.0, step = 2 }",
     "parameters.alpha.step"),
    ("sample time not dividing", "k_scale = 1.0", "sample_time = 0.03",
     "parameters.sample_time"),
    ("random sample time", "k_scale = 1.0",
     'sample_time = { dist = "uniform", low = 0.005, high = 0.01 }',
     "parameters.sample_time.dist"),
    ("string for a number", "k_scale = 1.0", 'k_scale = "big"', "parameters.k_scale"),
    ("syntax error", "[parameters]", "[parameters", ""),
]  # fmt: skip


def _rewrite(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


def _bad(folder: Path, old: str, new: str) -> Path:
    return _rewrite(_spec(folder), old, new)


@pytest.mark.parametrize(("what", "old", "new", "key"), BAD, ids=[b[0] for b in BAD])
def test_bad_spec_names_file_and_key(tmp_path, capsys, what, old, new, key):
    path = _bad(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg
    assert info.value.key == key, msg
    # The CLI: exit 2, one line on stderr, nothing run.
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"ftcarm: error: {path}: "), err
    assert not out.exists()


def test_unreachable_base_scenario_names_its_file(tmp_path):
    path = _spec(tmp_path)
    scenario = tmp_path / "short.toml"
    scenario.write_text(scenario.read_text().replace("center = [0.38, 0.0, 0.4]",
                                                     "center = [0.9, 0.0, 0.4]"))  # fmt: skip
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert info.value.source == str(scenario) and info.value.key == "reference"


def test_cli_bad_input_one_line_no_traceback(tmp_path):
    path = _bad(tmp_path, "runs = 8", "runs = -3")
    proc = _cli(str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    expected = f"ftcarm: error: {path}: runs: must be >= 1, got -3"
    assert proc.stderr.splitlines() == [expected], proc.stderr
    good = _spec(tmp_path / "good")
    for args in (["--runs", "0"], ["--workers", "0"], ["--workers", "2", "--scheduler", "x"]):
        proc = _cli(str(good), "--out", str(tmp_path / "o2"), *args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr
    proc = _cli("no-such-sweep")
    assert proc.returncode == 2 and "paper-robustness" in proc.stderr
    assert len(proc.stderr.splitlines()) == 1


def test_unreachable_scheduler_is_one_line(tmp_path):
    pytest.importorskip("distributed")
    good = _spec(tmp_path)
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    proc = subprocess.run(
        [sys.executable, "-m", "ftcarm", "sweep", str(good), "--out", str(tmp_path / "o"),
         "--scheduler", "tcp://127.0.0.1:9"],
        capture_output=True, text=True, timeout=TIMEOUT, env=env,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines()[-1].startswith("ftcarm: error: --scheduler: tcp://127.0.0.1:9")
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()  # the cluster is reached before the folder is made


def test_any_registered_controller_joins_a_sweep(tmp_path):
    """A spec (or --controllers) may name registered controllers the base scenario lacks;
    they run with their defaults, and an unknown name is refused naming the key."""
    from ftcarm.components.controllers.pd_g import PDGParams

    path = _spec(tmp_path, runs=1, extra='controllers = ["smc", "pd_g"]')  # 1 run: 1-lane kernels
    path = _rewrite(path, "k_scale = 1.0", "")  # pd_g has no k
    spec = load_sweep(path)
    assert spec.controllers == ("smc", "pd_g")
    assert spec.base.controllers["pd_g"] == PDGParams()
    assert load_sweep(path, ["pd_g", "smc_rbf"]).controllers == ("pd_g", "smc_rbf")
    with pytest.raises(ConfigError) as info:
        load_sweep(path, ["smc", "lqr"])
    assert info.value.source == "--controllers" and "'lqr' is neither" in info.value.message
    bad = _rewrite(path, '"pd_g"]', '"lqr"]')
    with pytest.raises(ConfigError) as info:
        load_sweep(bad)
    assert info.value.key == "controllers[2]" and "registered controller" in info.value.message
    table = run_sweep(spec, tmp_path / "out", progress=False)
    assert table["controller"].to_pylist() == ["smc", "pd_g"]
    assert set(table["status"].to_pylist()) == {"ok"}
    # the chattering index separates them: SMC switches, PD + G does not
    tv = dict(
        zip(table["controller"].to_pylist(), table["tv_rate_Nm_s_j1"].to_pylist(), strict=True)
    )
    assert tv["smc"] > 100 * tv["pd_g"]


def test_wilson_intervals_by_hand():
    from ftcarm.analysis.sweep_report import wilson

    lo, hi = wilson(0, 10)  # the textbook value: [0, 0.2775]
    assert lo == 0.0 and abs(hi - 0.2775) < 1e-4
    lo, hi = wilson(5, 10)
    assert abs(lo - 0.2366) < 1e-4 and abs(hi - 0.7634) < 1e-4
    lo, hi = wilson(990, 1000)
    assert 0.98 < lo < 0.99 < hi < 1.0
    assert all(np.isnan(wilson(0, 0)))


# --------------------------------------------------------------- 5. workers and the folder

UNGUARDED = """\
from ftcarm.analysis.sweep import load_sweep, run_sweep

spec = load_sweep({spec!r})
table = run_sweep(spec, {out!r}, workers=2, progress=False, summary=False)  # no main guard
print(table.num_rows, "rows")
"""


def test_a_script_without_main_guard_fails_at_once(tmp_path):
    """With workers > 1, the spawned workers import the script again and reach its
    run_sweep: the workers end quietly and the script's run_sweep raises one ConfigError
    saying what to do, instead of restarting workers for ever (the pool's default)."""
    spec = _spec(tmp_path / "spec", runs=2)  # 2 chunks: a pool of 2 workers
    out = tmp_path / "out"
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED.format(spec=str(spec), out=str(out)))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=90)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.splitlines()[-1]
    assert last.startswith(f"ftcarm.errors.ConfigError: {script}: run_sweep with workers > 1")
    assert 'put the call under `if __name__ == "__main__":`' in last
    # one traceback, the script's own: none from the workers, no RuntimeError of theirs
    assert proc.stderr.count("Traceback") == 1 and "RuntimeError" not in proc.stderr
    assert not list(out.glob("part-*"))


def test_a_worker_that_dies_ends_the_sweep(tmp_path):
    """A worker killed with its chunk in hand (the OOM killer, say) ends the sweep with
    one line, exit 2, instead of a pool waiting for ever for that chunk; the parts done stay."""
    psutil = pytest.importorskip("psutil")
    spec_path = _spec(tmp_path / "spec", runs=24, extra="chunk = 1", substeps=100)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcarm", "sweep", str(spec_path), "--out", str(out),
         "--workers", "2", "-q"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + TIMEOUT
        while not list(out.glob("part-*.parquet")):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no parts written"
            time.sleep(0.01)
        workers = [p for p in psutil.Process(proc.pid).children()
                   if "--multiprocessing-fork" in p.cmdline()]  # fmt: skip
        assert len(workers) == 2
        workers[0].kill()
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 2, err
    assert err.splitlines() == [
        "ftcarm: error: a sweep worker process ended (killed by signal 9; out of memory?) "
        "with a chunk of runs in hand; the finished parts are kept: the same command runs "
        "the rest"
    ]
    assert list(out.glob("part-*.parquet")) and not (out / "results.parquet").exists()


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_only_its_own_files_are_deleted(tiny, tmp_path):
    """A file that merely looks like a part file (or like a temporary one) is not the
    sweep's: it does not block the folder, and neither a resume nor --fresh touches it."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "part-deadbeef-000000-000001.parquet").write_bytes(b"not ftcarm's \x00\x01")
    (out / "part-0123456789abcdef-000000-000001.parquet").write_bytes(b"nor this")
    pq.write_table(pa.table({"run": [0], "controller": ["smc"]}),  # Parquet, not ftcarm's
                   out / "part-fedcba9876543210-000000-000000.parquet")  # fmt: skip
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / f".notes.txt.tmp-{dead.pid}").write_text("mine")  # a dead pid, a foreign name
    foreign = _bytes(out)
    spec = load_sweep(tiny).replace(runs=2)
    run_sweep(spec, out, workers=1, progress=False, summary=False)
    ours = {p.name for p in out.glob(f"part-{spec.hash}-*")}
    assert ours and (out / "manifest.json").exists()
    run_sweep(spec, out, workers=1, progress=False, summary=False)  # a resume: all done
    assert {k: v for k, v in _bytes(out).items() if k in foreign} == foreign
    # --fresh (here for an edited spec) removes the parts a sweep wrote, and nothing else
    edited = spec.replace(seed=8)
    run_sweep(edited, out, workers=1, progress=False, summary=False, fresh=True)
    after = _bytes(out)
    assert {k: v for k, v in after.items() if k in foreign} == foreign
    assert not ours & set(after) and list(out.glob(f"part-{edited.hash}-*"))


def test_results_of_an_older_format_are_one_clear_line(tiny, tmp_path):
    """A folder written by an ftcarm with other column names (results format 2) is not
    resumed into: one line says so, and nothing is written."""
    out = tmp_path / "out"
    out.mkdir()
    old = {"sweep": "tiny", "spec_hash": "0123456789abcdef", "identity": {"format": 2}}
    (out / "manifest.json").write_text(json.dumps(old))
    before = _bytes(out)
    with pytest.raises(ConfigError) as info:
        run_sweep(load_sweep(tiny), out, workers=1, progress=False)
    msg = str(info.value)
    assert "\n" not in msg and "older ftcarm (results format 2; this one writes format 3" in msg
    assert "--fresh" in msg and _bytes(out) == before


def test_every_per_joint_column_ends_in_its_joint_number(tiny):
    """One convention (docs/sweeps.md, Numbering): per-joint columns end in _j<k>, phases
    and faults are phase<p>, fault<p>, all counted from 1."""
    spec = load_sweep(tiny)
    names = [n for n, _ in columns(spec)]
    numbered = [n for n in names if re.search(r"\d$", n) and not re.fullmatch(r"phase\d_t0", n)]
    assert numbered and all(re.search(r"_j[1-4]$", n) for n in numbered), numbered
    stems = ("rmse_deg", "max_error_deg", "tau_rms_Nm", "tv_rate_Nm_s", "saturated",
             "rmse_deg_phase1",
             "rmse_deg_phase3", "peak_error_deg_fault2", "recovery_s_fault1")  # fmt: skip
    for stem in stems:
        found = [n for n in names if n.startswith(f"{stem}_j")]
        assert found == [f"{stem}_j{j}" for j in range(1, 5)], stem
    assert "rmse_deg_phase4_j1" not in names and "peak_error_deg_fault3_j1" not in names


def test_a_phase_that_ends_at_the_end_keeps_the_last_sample(tiny):
    """An onset at T (or after it) gives an empty phase, not a one-sample phase that takes
    the final sample from the phase before it."""
    from ftcarm.analysis.sweep import windows
    from ftcarm.components.metrics import Phase

    sc = run_scenario(load_sweep(tiny), 0)
    fric, eff = sc.faults
    # a run's scenario (named tiny#0, no file's name): dataclasses.replace, not Scenario.replace
    at_end = dataclasses.replace(sc, faults=(fric, dataclasses.replace(eff, onset=2.0)))
    edges = phase_edges(at_end)
    assert edges == [0.0, fric.onset, 2.0, 2.0]
    assert windows(edges) == [Phase(0.0, fric.onset), Phase(fric.onset, 2.0, closed=True), None]
    assert windows([0.0, 1.0]) == [Phase(0.0, 1.0, closed=True)]


def test_fault_paths_count_from_1(tmp_path):
    """faults.1 is the base scenario's first [[faults]] table; faults.0 is refused, saying so."""
    path = _rewrite(_spec(tmp_path), "k_scale = 1.0", '"faults.1.onset" = 0.4')
    assert run_scenario(load_sweep(path), 0).faults[0].onset == 0.4  # the friction
    _rewrite(path, '"faults.1.onset"', '"faults.0.onset"')
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert info.value.key == 'parameters."faults.0.onset"'
    assert "faults.1 .. faults.2 (counted from 1, in file order); got 0" in info.value.message


def test_a_controller_of_your_own_joins_a_sweep(tmp_path, monkeypatch):
    """``controllers = ["pd_g", "my_pd:PDG"]``: a module:attribute controller, made for each
    run's scenario, gives the rows the registered pd_g gives, to 1e-9 (the same law in
    NumPy); one that does not load is refused at load naming the key."""
    (tmp_path / "my_pd.py").write_text(OWN_PD_MODULE)
    monkeypatch.chdir(tmp_path)
    path = _spec(tmp_path / "spec", runs=2, extra='controllers = ["pd_g", "my_pd:PDG"]')
    path = _rewrite(path, "k_scale = 1.0", "")  # pd_g has no k
    spec = load_sweep(path)
    assert spec.controllers == ("pd_g", "my_pd:PDG")
    table = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert table["controller"].to_pylist() == ["pd_g", "my_pd:PDG"] * 2
    assert set(table["status"].to_pylist()) == {"ok"}
    rows = table.to_pylist()
    for mine, theirs in ((rows[1], rows[0]), (rows[3], rows[2])):
        for key in ("rmse_deg_j1", "rmse_deg_phase3_j4", "tau_rms_Nm_j2", "max_error_deg_j3"):
            assert mine[key] == pytest.approx(theirs[key], rel=1e-9), key
    bad = _rewrite(path, '"my_pd:PDG"]', '"my_pd:Nope"]')
    with pytest.raises(ConfigError) as info:
        load_sweep(bad)
    assert info.value.key == "controllers[2]" and "no 'Nope'" in info.value.message
