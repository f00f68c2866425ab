"""A scenario's ``[initial]`` state off the reference: read, checked and written back; where
every engine starts; and the zero default bit for bit the start on the reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.config.scenario import Initial, load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.sampled_loop import sampled_loop
from ftcarm.sim.simulator import CompiledPlant, simulate, simulate_batch
from ftcarm.sim.stepping import Simulation
from tests.conftest import short_scenario_with
from tests.test_sampled_loop import assert_same_result, paper_short

OFFSET = (0.02, -0.03, 0.01, 0.04)  # rad
SPEED = (0.1, 0.0, -0.2, 0.0)  # rad/s


def test_the_file_reads_back(tmp_path):
    path = short_scenario_with(tmp_path, "[initial]\nq_offset = [0.02, -0.03, 0.01, 0.04]\n"
                                         "dq = [0.1, 0, -0.2, 0]")  # fmt: skip
    sc = load_scenario(path)
    assert sc.initial == Initial(OFFSET, SPEED)
    # a number is one per joint; the default is the start on the reference
    path = short_scenario_with(tmp_path, "[initial]\nq_offset = 0.01")
    assert load_scenario(path).initial == Initial((0.01,) * 4, ())
    assert load_scenario("paper").initial.at_rest_on_reference
    # through the file form and back, as `ftcarm run` writes it to scenario.toml
    assert sc.replace(seed=1).initial == sc.initial


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ("q_offset = 7.0", "initial.q_offset[1]", "max_error"),
        ("dq = [0, 0, 200, 0]", "initial.dq[3]", "max_speed"),
        ("q_offset = [0.1, 0.1]", "initial.q_offset", "expected 4 numbers"),
        ("offset = 0.1", "initial.offset", "unknown key"),
        ('dq = "fast"', "initial.dq", "list of numbers"),
    ],
)
def test_bad_initial_names_the_key(tmp_path, table, key, words):
    path = short_scenario_with(tmp_path, f"[initial]\n{table}")
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert key in str(err.value) and words in str(err.value) and str(path) in str(err.value)


def _off(sc):
    return dataclasses.replace(sc, initial=Initial(OFFSET, SPEED))


def test_every_engine_starts_there(paper):
    """The compiled run, the Python loop on the compiled step (bit for bit), a stepped run
    and a lane of a batch all start at the reference's first sample plus the offset, at
    the given speed; the error then shrinks (the reaching phase: 40 mrad to 0.6 in 0.2 s)."""
    sc = _off(paper_short(paper))
    fast = simulate(sc, "smc_rbf")
    np.testing.assert_array_equal(fast.q[0], fast.q_ref[0] + np.array(OFFSET))
    np.testing.assert_array_equal(fast.dq[0], np.array(SPEED))
    err = np.abs(fast.q - fast.q_ref).max(axis=1)
    assert fast.success and err[20] < 0.05 * err[0]  # at 0.2 s, before the friction acts
    assert_same_result(fast, sampled_loop(sc, "smc_rbf", CompiledPlant(sc)))
    stepped = Simulation(sc, base="smc_rbf")
    stepped.reset()
    obs = stepped.observe()
    np.testing.assert_array_equal(obs.q[0], fast.q[0])
    np.testing.assert_array_equal(obs.dq[0], fast.dq[0])
    batch = simulate_batch([paper_short(paper), sc], "smc_rbf")
    np.testing.assert_array_equal(batch[1].q, fast.q)


def test_zero_offset_is_the_start_on_the_reference(paper):
    sc = paper_short(paper)
    a = simulate(sc, "smc")
    b = simulate(dataclasses.replace(sc, initial=Initial((0.0,) * 4, (0.0,) * 4)), "smc")
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.q[0], a.q_ref[0])
