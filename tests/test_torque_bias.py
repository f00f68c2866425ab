"""``torque_bias``: what it logs, two instances at different times, Radau, its TOML."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults.torque_bias import TorqueBias
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.oracles.radau import simulate_radau
from ftcarm.sim.run_inputs import run_inputs
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario_file


def _scenario(paper, faults, duration=1.0):
    sim = dataclasses.replace(paper.simulation, duration=duration, substeps=20)
    return paper.replace(simulation=sim, faults=tuple(faults), controllers={"pd": PDGParams()})


def test_two_biases_at_different_times_on_chosen_joints(paper):
    first = TorqueBias(bias=(0.0, 8.0, 0.0, 0.0), joints=(2,), onset=0.2, end=0.4)
    second = TorqueBias(bias=(-3.0, 5.0, 0.0, 2.0), joints=(1, 4), onset=0.6)
    res = simulate(_scenario(paper, [first, second]), "pd")
    assert res.success and res.fault_names == ("torque_bias.1", "torque_bias.2")
    t = res.t
    on1 = (t >= 0.2 - 1e-12) & (t < 0.4 - 1e-12)
    on2 = t >= 0.6 - 1e-12
    np.testing.assert_array_equal(res.fault_active[:, 0], on1)
    np.testing.assert_array_equal(res.fault_active[:, 1], on2)
    expected = np.zeros_like(res.d)
    expected[on1, 1] = -8.0  # d = -bias where it acts
    expected[on2, 0] = 3.0
    expected[on2, 3] = -2.0  # joint 2's 5 N·m of the second bias: not one of its joints
    np.testing.assert_allclose(res.d, expected, atol=1e-12)
    # the same biases never acting (onsets after the run: the same module, where no faults
    # would be one more to compile, ~25 s; idle faults are no faults bit for bit,
    # tests/test_diagnosis.py); an idle fault is no file's: not Scenario.replace
    idle = [dataclasses.replace(f, onset=2.0, end=np.inf) for f in (first, second)]
    quiet = simulate(dataclasses.replace(_scenario(paper, [first, second]),
                                         faults=tuple(idle)), "pd")  # fmt: skip
    np.testing.assert_array_equal(quiet.fault_active, 0)
    k = int(np.argmax(on1))
    np.testing.assert_array_equal(res.q[: k + 1], quiet.q[: k + 1])  # nothing before 0.2 s
    assert np.abs(res.q[k + 5 :] - quiet.q[k + 5 :]).max() > 1e-4


def test_onset_and_end_inside_hold_intervals_match_radau(paper):
    bias = TorqueBias(bias=(20.0, -20.0, 10.0, 5.0), onset=0.305, end=0.7075)
    sc = _scenario(paper, [bias])
    fast, radau = simulate(sc, "pd"), simulate_radau(sc, "pd", rtol=1e-9, atol=1e-11)
    assert fast.success and radau.success
    assert np.abs(fast.q - radau.q).max() < 2e-5
    np.testing.assert_allclose(fast.d, radau.d, atol=1e-12)


def test_toml(tmp_path):
    table = '[[faults]]\nkind = "torque_bias"\nonset = 1.5\nend = 2.5\nbias = 10.0\njoints = [2]\n'
    sc = load_scenario(short_scenario_file(tmp_path, {"[metrics]": table + "\n[metrics]"}))
    assert sc.faults[-1] == TorqueBias(bias=(10.0,) * 4, joints=(2,), onset=1.5, end=2.5)
    # What a run of it logs per fault instance (without compiling one more module here).
    assert run_inputs(sc, "smc").fault_names == ("friction.1", "efficiency.1", "torque_bias.1")
    bad = table.replace("end = 2.5", "end = 1.0")
    with pytest.raises(ConfigError) as info:
        load_scenario(short_scenario_file(tmp_path, {"[metrics]": bad + "\n[metrics]"}))
    assert info.value.key == "faults[3].end" and "after the onset" in info.value.message
    bad = table.replace("joints = [2]", "joints = [5]")
    with pytest.raises(ConfigError) as info:
        load_scenario(short_scenario_file(tmp_path, {"[metrics]": bad + "\n[metrics]"}))
    assert info.value.key == "faults[3].joints[1]" and "1..4" in info.value.message
