"""`ftcarm run` end to end: outputs per the contract, and a failed run loses nothing."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ftcarm.outputs.report import csv_columns
from tests.conftest import short_scenario_file as _short


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", "run", "--quiet", *args], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    out = tmp / "out"
    proc = _run(str(_short(tmp)), "--out", str(out))
    return proc, out


def test_run_writes_the_contract(short_run):
    proc, out = short_run
    assert proc.returncode == 0, proc.stderr
    assert "SMC-RBFNN" in proc.stdout and "[2, 3]" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "short"
    for name in ("smc", "smc_rbf"):
        entry = summary["controllers"][name]
        assert len(entry["rmse_deg"]) == 4 and len(entry["rmse_rad"]) == 4
        np.testing.assert_allclose(np.degrees(entry["rmse_rad"]), entry["rmse_deg"])
        assert [(p["t0"], p["t1"]) for p in entry["phases"]] == [(0, 1), (1, 2), (2, 3)]
        for p in entry["phases"]:
            assert len(p["rmse_deg"]) == 4
        data = np.genfromtxt(out / f"{name}.csv", delimiter=",", names=True)
        assert list(data.dtype.names) == csv_columns(4)
        assert len(data) == 301
        np.testing.assert_allclose(data["t_s"], np.arange(301) * 0.01, atol=1e-12)
        # The CSV is the run: recompute RMSE of joint 1 from it (eq. 31).
        e = data["q_rad_j1"] - data["q_ref_rad_j1"]
        assert np.degrees(np.sqrt(np.mean(e**2))) == pytest.approx(entry["rmse_deg"][0], rel=1e-8)
    for fig in ("fig4_tracking", "fig5_error", "fig6_estimate", "fig7_estimation_error",
                "fig8_torque", "diagnosis"):  # fmt: skip
        assert (out / f"{fig}.png").stat().st_size > 10_000
    # The diagnosis of each controller, thresholds from its fault-free run (docs/diagnosis.md)
    diag = summary["diagnosis"]
    assert "fault-free" in diag["calibration"]
    for name in ("smc", "smc_rbf"):
        entry = diag["controllers"][name]
        assert entry["true_onsets"] == [1.0, 2.0] and entry["false_alarms_per_hour"] == 1.0
        first = entry["residuals"]["momentum"]["threshold"][0]
        assert first["detected"] and 1.0 < first["time"] < 1.2 and first["joints"] == [1, 2, 3, 4]
        assert first["evaluation"]["faults"] == ["friction.1"]
    assert set(diag["controllers"]["smc_rbf"]["residuals"]) == {"momentum", "d_hat"}
    assert "Fault diagnosis" in proc.stdout


def test_failed_run_leaves_existing_results_as_they_were(tmp_path):
    out = tmp_path / "keep"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    # A run that diverges (every joint speed limit exceeded at once) must not touch `out`.
    bad = _short(tmp_path, {"max_speed = 100.0": "max_speed = 0.001"})
    proc = _run(str(bad), "--out", str(out), "--no-figures")
    assert proc.returncode == 2
    assert "diverged at t = " in proc.stderr and "joint" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".keep")]  # no temp left


def test_successful_run_replaces_its_own_results_and_no_others(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ("--out", str(out), "--no-figures", "--controllers", "smc")
    assert _run(str(_short(tmp_path)), *args).returncode == 0
    first = (out / "smc.csv").read_text()
    longer = _short(tmp_path, {"duration = 3.0": "duration = 4.0"})
    proc = _run(str(longer), *args)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "metrics.csv", "notes.txt", "scenario.toml", "smc.csv", "summary.json"
    ]  # fmt: skip
    assert (out / "notes.txt").read_text() == "mine"
    assert len((out / "smc.csv").read_text()) > len(first)  # the new run's, 401 samples
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging left


def test_unknown_controller_option(tmp_path):
    proc = _run(str(_short(tmp_path)), "--controllers", "lqr", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "lqr" in proc.stderr and "Traceback" not in proc.stderr
