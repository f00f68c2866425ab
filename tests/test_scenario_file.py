"""Scenario files: the paper's values load; bad files fail with one clear line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftcarm.errors import ConfigError
from ftcarm.faults import Efficiency, Friction
from ftcarm.scenario import list_scenarios, load_scenario, scenario_text


def test_paper_scenario_has_the_papers_values(paper):
    assert "paper" in list_scenarios()
    fric = next(f for f in paper.faults if isinstance(f, Friction))
    eff = next(f for f in paper.faults if isinstance(f, Efficiency))
    assert fric.onset == 10.0 and eff.onset == 20.0
    np.testing.assert_array_equal(fric.viscous, [5.0] * 4)
    np.testing.assert_array_equal(fric.coulomb, [50.0] * 4)
    np.testing.assert_allclose(fric.psi, 0.05 * np.array([1, 1, 0.5, 7]))
    np.testing.assert_array_equal(eff.alpha, [0.5] * 4)
    for name in ("smc", "smc_rbf"):
        c = paper.controllers[name]
        np.testing.assert_allclose(c.lam, 6.5 * np.array([6.5, 6.5, 6, 6]))
        np.testing.assert_allclose(c.eta, 6.5 * np.array([6.5, 6.5, 6, 6]))
        np.testing.assert_allclose(c.k, 3.5 * np.array([3, 3, 3, 2]))
    rbf = paper.controllers["smc_rbf"].rbf
    assert (rbf.neurons, rbf.width, rbf.gain, rbf.leakage, rbf.center_value) == (
        100, 10.0, 0.4, 0.15, 0.5,
    )  # fmt: skip
    assert rbf.law == "consistent" and rbf.centers == "paper"
    assert paper.controllers["smc"].rbf is None
    assert paper.simulation.sample_time == 0.01 and paper.simulation.duration == 30.0
    assert [(p.t0, p.t1) for p in paper.phases()] == [(0, 10), (10, 20), (20, 30)]


def _write(tmp_path: Path, old: str, new: str) -> Path:
    text = scenario_text("paper")
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


BAD = [
    ("unknown key", "seed = 0 ", "seeed = 0 ", "seeed"),
    ("wrong type", "duration = 30.0", 'duration = "long"', "simulation.duration"),
    ("alpha above 1", "\nalpha = 0.5", "\nalpha = 1.5", "faults[2].alpha[1]"),
    ("alpha below 0", "\nalpha = 0.5", "\nalpha = [0.5, -0.1, 0.5, 0.5]", "faults[2].alpha[2]"),
    ("negative gain", "k = [10.5, 10.5, 10.5, 7.0]", "k = [10.5, -1.0, 10.5, 7.0]",
     "controllers.smc.k[2]"),
    ("zero lambda", "lambda = [42.25, 42.25, 39.0, 39.0]", "lambda = 0.0",
     "controllers.smc.lambda[1]"),
    ("zero sample time", "sample_time = 0.01", "sample_time = 0.0", "simulation.sample_time"),
    ("negative sample time", "sample_time = 0.01", "sample_time = -0.01", "simulation.sample_time"),
    ("unreachable", "center = [0.38, 0.0, 0.4]", "center = [0.9, 0.0, 0.4]", "reference"),
    ("syntax error", "[simulation]", "[simulation", ""),
    ("unknown law", 'law = "consistent"', 'law = "backwards"', "controllers.smc_rbf.rbf.law"),
    ("unknown fault kind", 'kind = "friction"', 'kind = "backlash"', "faults[1].kind"),
    ("wrong vector length", "psi = [0.05, 0.05, 0.025, 0.35]", "psi = [0.05, 0.05]",
     "faults[1].psi"),
    ("negative psi", "psi = [0.05, 0.05, 0.025, 0.35]", "psi = -0.05", "faults[1].psi[1]"),
    ("unknown controller type", "[controllers.smc]", "[controllers.lqr]", "controllers.lqr.type"),
    ("non-integer substeps", "substeps = 10", "substeps = 2.5", "simulation.substeps"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "old", "new", "key"), BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_names_file_and_key(tmp_path, what, old, new, key):
    path = _write(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert "\n" not in msg
    if key:
        assert info.value.key == key, msg
        assert f": {key}: " in msg


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", *args], capture_output=True, text=True, cwd=cwd
    )


@pytest.mark.parametrize("case", [BAD[0], BAD[2], BAD[6], BAD[8], BAD[9]], ids=lambda b: b[0])
def test_cli_bad_scenario_exit_2_one_line(tmp_path, case):
    _, old, new, key = case
    path = _write(tmp_path, old, new)
    out = tmp_path / "results"
    proc = _cli("run", str(path), "--out", str(out), "--no-figures")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"ftcarm: error: {path}")
    assert key in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_cli_missing_scenario_file(tmp_path):
    proc = _cli("run", str(tmp_path / "missing.toml"))
    assert proc.returncode == 2
    assert "missing.toml" in proc.stderr and "Traceback" not in proc.stderr


def test_scenario_show_round_trips(tmp_path):
    proc = _cli("scenario", "show", "paper")
    assert proc.returncode == 0
    path = tmp_path / "copy.toml"
    path.write_text(proc.stdout)
    sc = load_scenario(path)
    assert sc.name == "paper" and set(sc.controllers) == {"smc", "smc_rbf"}
    listed = _cli("scenario", "list")
    assert listed.returncode == 0
    names = [line.split()[0] for line in listed.stdout.splitlines()]
    assert names == ["panda-faults", "paper", "paper-tuned", "ur5-faults"]
