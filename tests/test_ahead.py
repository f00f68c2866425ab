"""Compile ahead (ftcarm.sim.ahead): the later kernel modules of a run compile in a helper
process while the first compiles in the caller; same results, nothing when warm or
disabled, and the helper stops when the caller stops."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftcarm.analysis.compare import comparison_scenario
from ftcarm.codegen import compile_times
from ftcarm.config.scenario import load_scenario
from ftcarm.sim import ahead
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario_with_controller


def test_controllers_are_grouped_by_kernel_module() -> None:
    sc = comparison_scenario("paper", ["smc", "smc_rbf", "pd_g", "smc_bl"])
    assert ahead.modules(sc, ["smc", "pd_g", "smc_rbf"]) == [["smc", "smc_rbf"], ["pd_g"]]


@pytest.mark.parametrize(("setting", "cached"), [("0", False), ("1", True)])
def test_disabled_or_warm_starts_no_helper(
    monkeypatch: pytest.MonkeyPatch, setting: str, cached: bool
) -> None:
    """``FTCARM_COMPILE_AHEAD=0``, or every module already compiled: no helper."""
    monkeypatch.setenv("FTCARM_COMPILE_AHEAD", setting)
    monkeypatch.setattr(ahead, "_is_compiled", lambda parts: cached)
    sc = comparison_scenario("paper", ["smc", "pd_g"])
    with ahead.compiled_ahead(sc, ["smc", "pd_g"]) as ready:
        ready("smc")
        ready("pd_g")
        assert multiprocessing.active_children() == []


def test_an_interrupt_stops_the_helper_within_a_second(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FTCARM_COMPILE_AHEAD", "1")
    monkeypatch.setattr(ahead, "_is_compiled", lambda parts: False)
    sc = comparison_scenario("paper", ["smc", "pd_g"])
    with pytest.raises(KeyboardInterrupt), ahead.compiled_ahead(sc, ["smc", "pd_g"]) as ready:
        ready("smc")  # the caller's: returns at once
        assert [p.name for p in multiprocessing.active_children()] == ["ftcarm-compile-ahead"]
        t0 = time.perf_counter()
        raise KeyboardInterrupt
    assert multiprocessing.active_children() == []
    assert time.perf_counter() - t0 < 1.0


def test_cold_run_compiles_in_two_processes_with_the_same_results(tmp_path: Path) -> None:
    """`ftcarm run` on a fresh kernel cache, a scenario of two kernel modules (SMC and
    PD + G): the helper compiles one, the results equal this process's runs bit for bit.
    The command says so in one line (the helper, the runs and the diagnosis' runs say
    nothing), keeps the compile times for the next estimate, and a warm run says nothing."""
    path = short_scenario_with_controller(tmp_path, "pd", "pd_g", "")
    cache = tmp_path / "cache"
    env = dict(os.environ, FTCARM_CACHE_DIR=str(cache), FTCARM_COMPILE_AHEAD="1")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftcarm", "run", str(path), "--out", str(out), "--no-figures",
           "--controllers", "smc,pd"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    about = compile_times._about(compile_times.DEFAULT_COMPILE_SECONDS["dh"][1])
    assert [line for line in res.stderr.splitlines() if "compil" in line] == [
        f"ftcarm: compiling the kernels of smc, pd for the 4-joint arm paper (about {about} s, "
        f"in 2 processes, once; cached in {cache / 'kernels'})"
    ]
    times = [
        json.loads(line) for line in (cache / compile_times.COMPILE_TIMES).read_text().splitlines()
    ]
    assert [t["kind"] for t in times] == ["dh/4", "dh/4"]  # both modules, both processes
    assert min(t["seconds"] for t in times) > 0
    summary = json.loads((out / "summary.json").read_text())["controllers"]
    sc = load_scenario(path)
    for name in ("smc", "pd"):
        assert summary[name]["rmse_deg"] == simulate(sc, name).rmse().tolist()
    warm = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert warm.returncode == 0 and warm.stderr == "", warm.stderr
