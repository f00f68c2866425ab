"""The ur5-faults and panda-faults scenarios: derived gains, the written scenario.toml,
short closed loops of every controller, and `ftcarm arm list|show`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.analysis.resolved import derived_gains_text, scenario_files
from ftcarm.cli import main
from ftcarm.components.controllers import rules
from ftcarm.config.scenario import load_scenario
from ftcarm.sim.simulator import simulate


@pytest.mark.parametrize("name", ["ur5-faults", "panda-faults"])
def test_scenario_gains_are_derived_and_said(name):
    sc = load_scenario(name)
    assert set(sc.derived_gains) == {"smc", "smc_rbf", "pd_g"}
    assert sc.derived_gains["smc_rbf"] == ("lambda", "eta", "k", "rbf.gain")
    ts = sc.simulation.sample_time
    t = np.arange(0, 3001, 10) * ts
    q = sc.reference.joint(t)[0]
    scale = rules.arm_scale(sc.arm, q, ts)
    assert scale.omega <= rules.OMEGA_MAX and 2 * scale.omega * ts * scale.rho <= 1.0 + 1e-12
    pd = sc.controllers["pd_g"]
    np.testing.assert_allclose(pd.kd, 2 * scale.omega * scale.m, rtol=1e-2)
    assert "controllers.pd_g.kp = [" in derived_gains_text(sc)


@pytest.mark.parametrize("name", ["ur5-faults", "panda-faults"])
def test_written_scenario_reloads_the_same(tmp_path, name):
    sc = load_scenario(name)
    files = scenario_files(sc)
    assert set(files) == {"scenario.toml"}  # the built-in arm is named, not copied
    assert "derived by the default-gain rule" in files["scenario.toml"]
    (tmp_path / "scenario.toml").write_text(files["scenario.toml"])
    again = load_scenario(tmp_path / "scenario.toml")
    assert again.controllers == sc.controllers and again.reference == sc.reference
    assert again.derived_gains == {}  # every gain is written out


def test_short_ur5_faults_runs_every_controller():
    sc = load_scenario("ur5-faults")
    faults = tuple(dataclasses.replace(f, onset=f.onset / 10) for f in sc.faults)
    sim = dataclasses.replace(sc.simulation, duration=3.0)
    short = sc.replace(simulation=sim, faults=faults)
    for ctrl in short.controllers:
        res = simulate(short, ctrl)
        assert res.success, res.message
        if ctrl != "pd_g":  # PD + G has nothing against friction: it only has to stay up
            assert np.abs(res.q - res.q_ref).max() < 0.3


def test_arm_list_and_show(capsys):
    assert main(["arm", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[:3] for line in lines] == [
        ["paper", "4", "joints"], ["ur5", "6", "joints"], ["panda", "7", "joints"]]  # fmt: skip
    for name, n in (("paper", 4), ("ur5", 6), ("panda", 7)):
        assert main(["arm", "show", name]) == 0
        assert f"# joints: {n}" in capsys.readouterr().out
    assert main(["arm", "show", "nosuch"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "nosuch" in err
