"""``sta``: the law against its formula, a closed-loop run replayed in NumPy with its own
integral state, the gains, its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import rules
from ftcarm.components.controllers.sta import STAParams, gain_rule, levant_gains
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_with_controller


def by_hand(arm, p: STAParams, v, q, dq, qd, dqd, ddqd, ts):
    """One sample in NumPy on the arm's own M, C, G, e = q - qd, s = ė + λ e:
    τ = M(q)(q̈d - λ ė - k1 |s|^½ sign(s) + v) + C(q, q̇)(q̇d - λ e) + G(q),
    v' = v - Ts k2 sign(s), D̂ = M(q) v; returns (τ, v', s, D̂)."""
    lam, k1, k2 = (np.asarray(x) for x in (p.lam, p.k1, p.k2))
    e, de = q - qd, dq - dqd
    s = de + lam * e
    M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, dq), arm.gravity(q)
    w = -k1 * np.sqrt(np.abs(s)) * np.sign(s) + v
    tau = M @ (ddqd - lam * de + w) + C @ (dqd - lam * e) + G
    return tau, v - ts * k2 * np.sign(s), s, M @ v


P = STAParams(lam=(5.0, 6.0, 7.0, 8.0), k1=(10.0, 20.0, 30.0, 40.0),
              k2=(100.0, 200.0, 300.0, 400.0))  # fmt: skip


def test_step_is_the_formula(paper):
    rng = np.random.default_rng(8)
    ctrl = make_controller("sta", paper.arm, P, sample_time=0.01, fault_kinds=FAULT_KINDS)
    np.testing.assert_array_equal(ctrl.initial_state(), np.zeros(4))
    for _ in range(20):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        v = rng.normal(scale=20.0, size=4)
        v_before = v.copy()
        tau, v_next, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), v)
        tau_ref, v_ref, s_ref, d_hat_ref = by_hand(paper.arm, P, v, q, dq, qd, dqd, ddqd, 0.01)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(v_next, v_ref, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(info["s"], s_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["d_hat"], d_hat_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_array_equal(v, v_before)  # the step does not mutate its state


def test_on_the_reference_it_is_the_equivalent_control(paper):
    """q = qd, q̇ = q̇d: s = 0 (sign(0) = 0), so no twisting term and v is kept:
    τ = M(q)(q̈d + v) + C(q, q̇) q̇d + G(q)."""
    arm = paper.arm
    ctrl = make_controller("sta", arm, P, fault_kinds=FAULT_KINDS)
    q, dq = np.array([0.2, 0.8, -1.0, 0.2]), np.array([0.1, -0.2, 0.3, 0.0])
    ddqd, v = np.array([0.5, 0.0, -0.5, 1.0]), np.array([1.0, -2.0, 3.0, -4.0])
    tau, v_next, info = ctrl.step(0.0, q, dq, (q, dq, ddqd), v)
    assert np.all(info["s"] == 0.0)
    np.testing.assert_array_equal(v_next, v)
    expected = arm.mass_matrix(q) @ (ddqd + v) + arm.coriolis_matrix(q, dq) @ dq + arm.gravity(q)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-10)


def test_closed_loop_replays_in_numpy(paper):
    """Every logged τ, s and D̂ of a faulty closed-loop run is the law at the logged state,
    the replay carrying its own v from v(0) = 0 through the samples."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    p = STAParams()
    sc = sc.replace(controllers={"st": p})
    res = simulate(sc, "st")
    assert res.success, res.message
    ts = sc.simulation.sample_time
    ref = joint_reference(sc.arm, sc.reference, np.arange(len(res.t)) * ts)
    np.testing.assert_array_equal(ref.q, res.q_ref)
    v = np.zeros(4)
    tau, s, d_hat = (np.empty_like(res.q) for _ in range(3))
    for k in range(len(res.t)):
        tau[k], v, s[k], d_hat[k] = by_hand(sc.arm, p, v, res.q[k], res.dq[k], ref.q[k],
                                            ref.dq[k], ref.ddq[k], ts)  # fmt: skip
    np.testing.assert_allclose(res.tau, tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.s, s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.d_hat, d_hat, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.state_final, v, rtol=1e-12, atol=1e-9)
    # The integral term takes up the friction (onset mid-motion: d jumps by up to 44 N·m)
    # and the actuator loss: the error stays below 2° throughout, and D̂ follows d.
    assert np.abs(res.error).max() < np.radians(2.0)
    late = res.t >= 1.2
    err = np.sqrt(np.mean((res.d - res.d_hat)[late] ** 2, axis=0))
    assert np.all(err < 0.2 * np.sqrt(np.mean(res.d[late] ** 2, axis=0)))


def test_gains():
    k1, k2 = levant_gains([100.0, 400.0])
    np.testing.assert_allclose(k1, [15.0, 30.0])
    np.testing.assert_allclose(k2, [110.0, 440.0])
    p = STAParams()
    L = np.array([1500.0, 1600.0, 6000.0, 750.0])  # the paper arm's bound, rad/s³
    np.testing.assert_allclose(p.k1, 1.5 * np.sqrt(L), atol=5e-4)
    np.testing.assert_allclose(p.k2, 1.1 * L, atol=5e-4)
    scale = rules.ArmScale(m=np.array([1.0, 0.1, 0.01]), rho=2.0, omega=12.5, ts=0.005)
    r = gain_rule(scale)
    L = 0.5 * 12.5 / 0.005
    assert r.lam == (12.5,) * 3 and r.k2 == (1.1 * L,) * 3 and r.k1 == (1.5 * np.sqrt(L),) * 3


def _with_sta(tmp_path, table: str):
    """The short paper scenario with ``[controllers.st]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "st", "sta", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_sta(tmp_path, "k1 = 30.0\nk2 = [1, 2, 3, 4]\n"))
    assert sc.controllers["st"] == STAParams(k1=(30.0,) * 4, k2=(1.0, 2.0, 3.0, 4.0))
    assert load_scenario(_with_sta(tmp_path, "")).controllers["st"] == STAParams()
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_sta(tmp_path, "k2 = [1, 1, -1, 1]\n"))
    assert info.value.key == "controllers.st.k2[3]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_sta(tmp_path, "lambda = 0\n"))
    assert info.value.key == "controllers.st.lambda[1]" and "> 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers") as info:
        load_scenario(_with_sta(tmp_path, "k1 = [1, 2, 3]\n"))
    assert info.value.key == "controllers.st.k1"
