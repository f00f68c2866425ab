"""Scenario files: the paper's values load; bad files fail with one clear line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftcarm import codegen, feedback
from ftcarm.cli import main
from ftcarm.components.faults import Efficiency, Friction
from ftcarm.config.scenario import Simulation, list_scenarios, load_scenario, scenario_text
from ftcarm.errors import ConfigError
from tests.conftest import short_scenario_file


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
    ("unknown integrator", 'integrator = "rosw2"', 'integrator = "ros3"', "simulation.integrator"),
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
    assert names == ["panda-bench", "panda-faults", "paper", "paper-tuned", "ur5-bench",
                     "ur5-faults"]  # fmt: skip


OLD_NAME = 'integrator = "ros2"'


def _renamed_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if 'is now "rosw2"' in line]


def test_old_integrator_name_reads_as_rosw2_with_one_note(tmp_path, capsys):
    """ "ros2" (the integrator's old name) in a scenario file runs as "rosw2": one note on
    stderr naming the file and key, the same results bit for bit, "rosw2" written back."""
    old_dir, new_dir = tmp_path / "old", tmp_path / "new"
    old_dir.mkdir()
    new_dir.mkdir()
    old = short_scenario_file(old_dir, {'integrator = "rosw2"': OLD_NAME})
    new = short_scenario_file(new_dir)
    assert OLD_NAME in old.read_text() and OLD_NAME not in new.read_text()
    assert main(["run", str(old), "--out", str(old_dir / "out"), "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert _renamed_lines(err) == [
        f'ftcarm: {old}: [simulation] integrator = "ros2" is now "rosw2" (the old name still works)'
    ], err
    assert main(["run", str(new), "--out", str(new_dir / "out"), "--no-figures"]) == 0
    assert _renamed_lines(capsys.readouterr().err) == []
    written = sorted(p.name for p in (new_dir / "out").iterdir())
    assert sorted(p.name for p in (old_dir / "out").iterdir()) == written
    assert "smc.csv" in written and "smc_rbf.csv" in written
    for name in ("smc.csv", "smc_rbf.csv"):
        assert (old_dir / "out" / name).read_bytes() == (new_dir / "out" / name).read_bytes()
    for out in (old_dir / "out", new_dir / "out"):
        text = (out / "scenario.toml").read_text()
        assert 'integrator = "rosw2"' in text and "ros2" not in text


def test_old_integrator_name_in_the_python_api(tmp_path, capsys):
    """Simulation, Scenario.replace and Parts read "ros2" as "rosw2" (one kernel module for
    both names); inside one command the note is given once."""
    sc = load_scenario(short_scenario_file(tmp_path, {'integrator = "rosw2"': OLD_NAME}))
    assert sc.simulation.integrator == "rosw2"
    assert Simulation(integrator="ros2") == Simulation(integrator="rosw2") == Simulation()
    again = sc.replace(simulation=Simulation(duration=3.0, integrator="ros2"))
    assert again.simulation == sc.simulation
    st = codegen.model_structure(sc.arm)
    old, new = (codegen.Parts(st, st, "ftcarm.components.controllers.smc", (), name, 1)
                for name in ("ros2", "rosw2"))  # fmt: skip
    assert old == new and old.integrator == "rosw2"
    assert codegen.module_path(old) == codegen.module_path(new)
    err = capsys.readouterr().err
    assert len(_renamed_lines(err)) == 4, err  # outside a command: every time
    assert 'Simulation(integrator="ros2") is now "rosw2"' in err
    assert 'Parts(integrator="ros2") is now "rosw2"' in err
    with feedback.command():
        load_scenario(short_scenario_file(tmp_path, {'integrator = "rosw2"': OLD_NAME}))
        Simulation(integrator="ros2")
    assert len(_renamed_lines(capsys.readouterr().err)) == 1
