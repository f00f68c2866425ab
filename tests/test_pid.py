"""``pid``: the law against its formula with its integral carried, a closed-loop run
replayed in NumPy, its gain rule and its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import rules
from ftcarm.components.controllers.pid import PIDParams, gain_rule
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_with_controller

TS = 0.01


class ByHand:
    """τ = Kp e + Ki z + Kd ė + G(q), z_next = z + Ts e, e = qd - q, in NumPy."""

    def __init__(self, arm, p: PIDParams, n: int = 4) -> None:
        self.arm, self.p, self.z = arm, p, np.zeros(n)

    def step(self, q, dq, qd, dqd):
        p, e = self.p, qd - q
        tau = (np.asarray(p.kp) * e + np.asarray(p.ki) * self.z
               + np.asarray(p.kd) * (dqd - dq) + self.arm.gravity(q))  # fmt: skip
        self.z = self.z + TS * e
        return tau


def test_step_is_the_formula(paper):
    rng = np.random.default_rng(3)
    p = PIDParams(kp=(100.0, 200.0, 300.0, 50.0), ki=(7.0, 8.0, 9.0, 10.0), kd=(1.0, 2.0, 3.0, 4.0))
    ctrl = make_controller("pid", paper.arm, p, sample_time=TS, fault_kinds=FAULT_KINDS)
    slow = ByHand(paper.arm, p)
    state = ctrl.initial_state()
    assert state.shape == (4,) and not state.any()
    for _ in range(5):  # chained: the integral carries from step to step
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        tau, state, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), state)
        np.testing.assert_allclose(tau, slow.step(q, dq, qd, dqd), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(state, slow.z, rtol=1e-12, atol=1e-14)
        assert info == {}


def test_closed_loop_replays_in_numpy(paper):
    """Every logged torque of a faulty closed-loop run is the law at the logged state, the
    integral carried through the samples."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0).replace(controllers={"pid": PIDParams()})
    res = simulate(sc, "pid")
    assert res.success
    slow = ByHand(sc.arm, PIDParams())
    for k in range(len(res.t)):
        tau = slow.step(res.q[k], res.dq[k], res.q_ref[k], res.dq_ref[k])
        np.testing.assert_allclose(res.tau[k], tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.state_final, slow.z, rtol=1e-9, atol=1e-12)
    assert np.all(np.isnan(res.s)) and np.all(res.d_hat == 0.0)  # no sliding variable, no D̂


def test_gain_rule(paper):
    ref = paper.reference
    from ftcarm.components.reference import joint_reference

    q = joint_reference(paper.arm, ref, np.arange(0.0, 10.0, TS)).q
    scale = rules.arm_scale(paper.arm, q, TS)
    p = gain_rule(scale)
    w, m = scale.omega, scale.m
    np.testing.assert_allclose(p.kp, w * w * m)
    np.testing.assert_allclose(p.kd, 2.0 * w * m)
    np.testing.assert_allclose(p.ki, 0.1 * w * w * w * m)
    assert all(np.asarray(p.ki) < np.asarray(p.kd) * np.asarray(p.kp) / m)  # Routh: stable


def _with_pid(tmp_path, table: str):
    return short_scenario_with_controller(tmp_path, "mine", "pid", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_pid(tmp_path, "kp = 300.0\nki = [1, 2, 3, 4]\n"))
    assert sc.controllers["mine"] == PIDParams(kp=(300.0,) * 4, ki=(1.0, 2.0, 3.0, 4.0))
    for key in ("kp", "ki", "kd"):  # every gain positive: zero is refused too
        with pytest.raises(ConfigError) as info:
            load_scenario(_with_pid(tmp_path, f"{key} = 0\n"))
        assert info.value.key == f"controllers.mine.{key}[1]" and "> 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers"):
        load_scenario(_with_pid(tmp_path, "kd = [1, 2]\n"))
