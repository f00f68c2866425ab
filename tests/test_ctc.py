"""``ctc``: the law against its formula, a closed-loop run replayed in NumPy, its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import rules
from ftcarm.components.controllers.ctc import CTCParams, gain_rule
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_with_controller


def by_hand(arm, p: CTCParams, q, dq, qd, dqd, ddqd):
    """τ = M(q)(q̈d + Kd (q̇d - q̇) + Kp (qd - q)) + C(q, q̇) q̇ + G(q), in NumPy on the arm's
    own M, C, G (ftcarm.model.dh's kernels, not the generated module's)."""
    a = ddqd + np.asarray(p.kd) * (dqd - dq) + np.asarray(p.kp) * (qd - q)
    return arm.mass_matrix(q) @ a + arm.coriolis_matrix(q, dq) @ dq + arm.gravity(q)


def test_step_is_the_formula(paper):
    rng = np.random.default_rng(2)
    p = CTCParams(kp=(100.0, 200.0, 300.0, 50.0), kd=(1.0, 2.0, 3.0, 4.0))
    ctrl = make_controller("ctc", paper.arm, p, fault_kinds=FAULT_KINDS)
    assert ctrl.initial_state().shape == (0,)
    for _ in range(20):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        tau, state, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), ctrl.initial_state())
        np.testing.assert_allclose(tau, by_hand(paper.arm, p, q, dq, qd, dqd, ddqd),
                                   rtol=1e-12, atol=1e-10)  # fmt: skip
        assert info == {} and state.shape == (0,)


def test_exact_model_makes_the_error_dynamics_linear(paper):
    """On the nominal arm the commanded acceleration is q̈d + Kd ė + Kp e: M⁻¹(τ - C q̇ - G)."""
    rng = np.random.default_rng(4)
    ctrl = make_controller("ctc", paper.arm, fault_kinds=FAULT_KINDS)
    arm = paper.arm
    q, dq, qd, dqd, ddqd = (rng.uniform(-1.0, 1.0, 4) for _ in range(5))
    tau, _, _ = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), ctrl.initial_state())
    ddq = np.linalg.solve(arm.mass_matrix(q), tau - arm.bias_forces(q, dq))
    np.testing.assert_allclose(ddq, ddqd + 40.0 * (dqd - dq) + 400.0 * (qd - q), rtol=1e-10)


def test_closed_loop_replays_in_numpy(paper):
    """Every logged torque of a faulty closed-loop run is the law at the logged state."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    sc = sc.replace(controllers={"ct": CTCParams()})
    res = simulate(sc, "ct")
    assert res.success, res.message
    ts = sc.simulation.sample_time
    ref = joint_reference(sc.arm, sc.reference, np.arange(len(res.t)) * ts)
    np.testing.assert_array_equal(ref.q, res.q_ref)
    expected = np.array([by_hand(sc.arm, CTCParams(), res.q[k], res.dq[k], ref.q[k], ref.dq[k],
                                 ref.ddq[k]) for k in range(len(res.t))])  # fmt: skip
    np.testing.assert_allclose(res.tau, expected, rtol=1e-9, atol=1e-9)
    assert np.all(np.isnan(res.s)) and np.all(res.d_hat == 0.0)  # no sliding variable, no D̂
    # The exact model before the friction onset: the linear error dynamics track closely.
    before, after = res.rmse(t1=0.5), res.rmse(t0=1.0)
    assert np.all(before < 0.01) and np.all(after > 10 * before)


def _with_ctc(tmp_path, table: str):
    """The short paper scenario with ``[controllers.ct]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "ct", "ctc", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_ctc(tmp_path, "kp = 100.0\nkd = [10, 20, 30, 40]\n"))
    assert sc.controllers["ct"] == CTCParams(kp=(100.0,) * 4, kd=(10.0, 20.0, 30.0, 40.0))
    assert load_scenario(_with_ctc(tmp_path, "")).controllers["ct"] == CTCParams()
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_ctc(tmp_path, "kd = -1\n"))
    assert info.value.key == "controllers.ct.kd[1]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers") as info:
        load_scenario(_with_ctc(tmp_path, "kp = [1, 2]\n"))
    assert info.value.key == "controllers.ct.kp"


def test_gain_rule():
    """Any arm: Kp = ω², Kd = 2ω with the rule's ω, whatever the inertias."""
    scale = rules.ArmScale(m=np.array([2.0, 0.5, 0.01]), rho=3.0, omega=12.5, ts=0.01)
    assert gain_rule(scale) == CTCParams(kp=(156.25,) * 3, kd=(25.0,) * 3)
