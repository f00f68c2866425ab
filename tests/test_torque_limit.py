"""Actuator torque limits: the plant gets the clipped command, the TOML, the saturation share."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.analysis.resolved import scenario_files
from ftcarm.config.scenario import load_scenario, scenario_from_dict
from ftcarm.errors import ConfigError
from ftcarm.model.toml import parse
from ftcarm.sim.simulator import plant_stepper, simulate
from tests.conftest import short_scenario, short_scenario_file

LIMIT = 20.0  # N·m: SMC's switching term alone is ±39-42 N·m


@pytest.fixture(scope="module")
def limited(paper):
    sc = short_scenario(paper, 1.0, friction=5.0, eff=5.0)  # faults after the run
    sc = dataclasses.replace(sc, torque_limit=(LIMIT,) * 4)  # idle faults: no file's
    return sc, simulate(sc, "smc")


def test_the_plant_gets_the_clipped_command(limited):
    """Replaying each hold interval with the clipped torque reproduces the logged states."""
    sc, res = limited
    assert res.success and np.abs(res.tau).max() > 2 * LIMIT  # the limit acts
    step = plant_stepper(sc.plant_arm)
    ts, sub = sc.simulation.sample_time, sc.simulation.substeps
    for k in range(len(res.t) - 1):
        q, dq = res.q[k], res.dq[k]
        u = np.clip(res.tau[k], -LIMIT, LIMIT)
        for _ in range(sub):
            q, dq, ok = step(q, dq, u, res.t[k], ts / sub)
            assert ok
        np.testing.assert_allclose(q, res.q[k + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(dq, res.dq[k + 1], rtol=0, atol=1e-10)


def test_saturation_is_in_the_lumped_uncertainty_and_the_metrics(limited):
    _, res = limited
    # no fault acts: d = tau - sat(tau), what the drive did not deliver
    np.testing.assert_array_equal(res.d, res.tau - np.clip(res.tau, -LIMIT, LIMIT))
    m = res.metrics()
    share = np.mean(np.abs(res.tau) > LIMIT, axis=0)
    np.testing.assert_allclose(m["overall"]["saturated"], share)
    assert max(share) > 0.0


def test_no_limit_is_the_unlimited_run(paper):
    sc = short_scenario(paper, 0.5)
    free = simulate(sc, "smc")
    high = simulate(dataclasses.replace(sc, torque_limit=(1e6,) * 4), "smc")  # idle faults
    np.testing.assert_array_equal(free.tau, high.tau)
    assert "saturated" not in free.metrics()["overall"]
    assert high.metrics()["overall"]["saturated"] == [0.0] * 4


def _plant(tmp_path, line: str):
    return short_scenario_file(tmp_path, {"[plant]\n": f"[plant]\n{line}\n"})


def test_toml(tmp_path):
    assert load_scenario(_plant(tmp_path, "torque_limit = 150")).torque_limit == (150.0,) * 4
    sc = load_scenario(_plant(tmp_path, "torque_limit = [150, 150, 80, 40]"))
    assert sc.torque_limit == (150.0, 150.0, 80.0, 40.0)
    assert load_scenario(_plant(tmp_path, 'torque_limit = "none"')).torque_limit is None
    assert load_scenario("paper").torque_limit is None  # the paper has none
    text = scenario_files(sc)["scenario.toml"]  # the written scenario.toml keeps it
    assert "torque_limit = [150.0, 150.0, 80.0, 40.0]" in text
    assert scenario_from_dict(parse("s.toml", text), "s.toml").torque_limit == sc.torque_limit


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("torque_limit = 0", "must be > 0"),
        ("torque_limit = [150, -1, 80, 40]", "must be > 0"),
        ("torque_limit = [150, 150]", "expected 4 numbers"),
        ('torque_limit = "max"', '"arm"'),
        ('torque_limit = "arm"', "no effort limit for joint(s) 1, 2, 3, 4"),
        ("torque_limit = true", "expected a number or one per joint"),
    ],
)
def test_bad_limits(tmp_path, line, message):
    with pytest.raises(ConfigError) as info:
        load_scenario(_plant(tmp_path, line))
    assert info.value.key.startswith("plant.torque_limit") and message in info.value.message


def test_real_arms_take_their_effort_limits():
    sc = load_scenario("ur5-faults")
    assert sc.torque_limit == (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
