"""ftcarm/Arm-v0 (ftcarm.gym): Gymnasium's checker passes, a zero residual is the base
controller's run bit for bit, the vector environment steps its lanes in one call, and a
randomized reset is reproducible from its seed."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="ftcarm[gym] is not installed")

import ftcarm.gym  # noqa: E402, F401  (registers ftcarm/Arm-v0)
from ftcarm.gym.env import ArmEnv, observation_names  # noqa: E402
from ftcarm.sim.simulator import simulate  # noqa: E402
from tests.conftest import short_scenario  # noqa: E402

LANES = 32  # the lanes of tests/test_lanes.py's module: the vector tests compile nothing new


@pytest.fixture(scope="module")
def short(paper):
    return short_scenario(paper, duration=0.8, friction=0.2, eff=0.4)


# An angle or a rate has no bound before the run stops, as in Gymnasium's MuJoCo tasks
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum):UserWarning")
def test_gymnasiums_checker_passes(short) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("ftcarm/Arm-v0", scenario=short, mode="residual", base="smc_rbf")
    check_env(env.unwrapped)
    assert env.observation_space.shape == (7 * 4 + 1,) == (len(observation_names(4)),)
    assert env.action_space.shape == (4,)


def test_a_zero_residual_is_the_base_controller_bit_for_bit(short) -> None:
    env = ArmEnv(scenario=short, mode="residual", base="smc_rbf")
    obs, info = env.reset(seed=0)
    ref = simulate(short, "smc_rbf")
    k, done = 0, False
    while not done:
        # the observation: the measured state and the reference sample, nothing true
        np.testing.assert_array_equal(obs[8:12], ref.q[k])  # no sensor fault: measured = true
        np.testing.assert_array_equal(obs[16:20], ref.q_ref[k])
        assert obs[-1] == pytest.approx(k / (len(ref.t) - 1))
        np.testing.assert_array_equal(info["q_true"], ref.q[k])
        np.testing.assert_array_equal(info["fault_active"], ref.fault_active[k].astype(bool))
        obs, reward, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
        assert np.isfinite(reward) and not term
        done = trunc
        k = min(k + 1, len(ref.t) - 1)
    res = env.result()
    for name in ("q", "dq", "tau", "d", "fault_active"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))


def test_the_vector_environment_steps_every_lane_as_simulate(short) -> None:
    envs = gym.make_vec("ftcarm/Arm-v0", num_envs=LANES, vectorization_mode="vector_entry_point",
                        scenario=short, mode="residual", base="smc_rbf")  # fmt: skip
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (LANES, 29)
    ref = simulate(short, "smc_rbf")
    for _ in range(len(ref.t)):
        obs, _, term, trunc, info = envs.step(np.zeros((LANES, 4), dtype=np.float32))
        assert not term.any()
    assert trunc.all()
    inner = envs.unwrapped if hasattr(envs, "unwrapped") else envs
    for lane in (0, LANES - 1):
        np.testing.assert_array_equal(inner.result(lane).q, ref.q)
    _, _, term, trunc, info = envs.step(np.zeros((LANES, 4), dtype=np.float32))
    assert info["k"] == 0 and not (term | trunc).any()  # the next step started new episodes


def test_a_randomized_reset_is_drawn_from_its_seed(short) -> None:
    """``randomize="paper-robustness"``: each lane's episode is a run of the sweep (other
    friction, efficiency and onsets), drawn from the seed: the same seed, the same runs."""
    kw = dict(num_envs=LANES, vectorization_mode="vector_entry_point", mode="residual",
              base="smc_rbf", randomize="paper-robustness", duration=0.8)  # fmt: skip
    envs = gym.make_vec("ftcarm/Arm-v0", **kw)
    _, first = envs.reset(seed=7)
    steps = [envs.step(np.zeros((LANES, 4), dtype=np.float32))[0] for _ in range(30)]
    _, again = envs.reset(seed=7)
    np.testing.assert_array_equal(first["run_index"], again["run_index"])
    for before in steps:
        np.testing.assert_array_equal(before, envs.step(np.zeros((LANES, 4), np.float32))[0])
    _, chosen = envs.reset(options={"run_index": first["run_index"]})  # held-out runs: by index
    np.testing.assert_array_equal(chosen["run_index"], first["run_index"])
    np.testing.assert_array_equal(steps[0], envs.step(np.zeros((LANES, 4), np.float32))[0])
    _, other = envs.reset(seed=8)
    assert len(set(first["run_index"])) == LANES
    assert not np.array_equal(first["run_index"], other["run_index"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"mode": "open"}, "mode"), ({"error_scale": -1.0}, "error_scale"),
     ({"duration": 99.0}, "duration"), ({"action_scale": 0.0}, "action_scale")],
)  # fmt: skip
def test_bad_arguments_are_one_error_naming_them(short, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        ArmEnv(scenario=short, **kwargs)
