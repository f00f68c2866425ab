"""``pd_g``: the law against its formula, a closed-loop run replayed in NumPy, its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_with_controller


def by_hand(arm, p: PDGParams, q, dq, qd, dqd):
    """τ = Kp (qd - q) + Kd (q̇d - q̇) + G(q), in NumPy on the arm's own gravity."""
    return np.asarray(p.kp) * (qd - q) + np.asarray(p.kd) * (dqd - dq) + arm.gravity(q)


def test_step_is_the_formula(paper):
    rng = np.random.default_rng(1)
    p = PDGParams(kp=(100.0, 200.0, 300.0, 50.0), kd=(1.0, 2.0, 3.0, 4.0))
    ctrl = make_controller("pd_g", paper.arm, p, fault_kinds=FAULT_KINDS)
    assert ctrl.initial_state().shape == (0,)
    for _ in range(20):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        tau, state, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), ctrl.initial_state())
        np.testing.assert_allclose(tau, by_hand(paper.arm, p, q, dq, qd, dqd), rtol=1e-12,
                                   atol=1e-10)  # fmt: skip
        assert info == {} and state.shape == (0,)


def test_closed_loop_replays_in_numpy(paper):
    """Every logged torque of a faulty closed-loop run is the law at the logged state."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    sc = sc.replace(controllers={"pd": PDGParams()})
    res = simulate(sc, "pd")
    assert res.success
    expected = np.array([by_hand(sc.arm, PDGParams(), res.q[k], res.dq[k], res.q_ref[k],
                                 res.dq_ref[k]) for k in range(len(res.t))])  # fmt: skip
    np.testing.assert_allclose(res.tau, expected, rtol=1e-9, atol=1e-9)
    assert np.all(np.isnan(res.s)) and np.all(res.d_hat == 0.0)  # no sliding variable, no D̂
    # Friction from 0.5 s: PD + G has no term against it, so tracking gets worse.
    before, after = res.rmse(t1=0.5), res.rmse(t0=1.0)
    assert np.all(after > before)


def _with_pd(tmp_path, table: str):
    """The short paper scenario with ``[controllers.pd]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "pd", "pd_g", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_pd(tmp_path, "kp = 300.0\nkd = [10, 20, 30, 40]\n"))
    assert sc.controllers["pd"] == PDGParams(kp=(300.0,) * 4, kd=(10.0, 20.0, 30.0, 40.0))
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_pd(tmp_path, "kd = -1\n"))
    assert info.value.key == "controllers.pd.kd[1]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers"):
        load_scenario(_with_pd(tmp_path, "kp = [1, 2]\n"))
