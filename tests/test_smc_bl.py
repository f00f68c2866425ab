"""``smc_bl``: the law against its formula, outside the layer it is smc, a closed-loop run
replayed in NumPy, its TOML."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers import SMCParams, rules
from ftcarm.components.controllers.smc import gain_rule as smc_rule
from ftcarm.components.controllers.smc_bl import SMCBLParams, gain_rule
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import load_scenario, scenario_text
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_with_controller


def by_hand(arm, p: SMCBLParams, q, dq, qd, dqd, ddqd):
    """τ = M(q)(q̈d - λ ė) + C(q, q̇)(q̇d - λ e) + G(q) - k s - η sat(s/φ), e = q - qd, in
    NumPy on the arm's own M, C, G; returns (τ, s)."""
    lam, eta, k, phi = (np.asarray(x) for x in (p.lam, p.eta, p.k, p.phi))
    e, de = q - qd, dq - dqd
    s = de + lam * e
    M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, dq), arm.gravity(q)
    tau = M @ (ddqd - lam * de) + C @ (dqd - lam * e) + G - k * s - eta * np.clip(s / phi, -1, 1)
    return tau, s


P = SMCBLParams(lam=(5.0, 6.0, 7.0, 8.0), eta=(10.0, 20.0, 30.0, 40.0), k=(1.0, 2.0, 3.0, 4.0),
                phi=(0.5, 1.0, 2.0, 4.0))  # fmt: skip


def test_step_is_the_formula(paper):
    rng = np.random.default_rng(6)
    ctrl = make_controller("smc_bl", paper.arm, P, fault_kinds=FAULT_KINDS)
    assert ctrl.initial_state().size == 0  # no state: an empty (0, n) block of neurons
    inside = 0
    for _ in range(40):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        qd = q + rng.uniform(-0.1, 0.1, 4)  # s within a few φ: inside the layer and out
        tau, state, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), ctrl.initial_state())
        tau_ref, s_ref = by_hand(paper.arm, P, q, dq, qd, dqd, ddqd)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(info["s"], s_ref, rtol=1e-12, atol=1e-12)
        assert state.size == 0 and np.all(info["d_hat"] == 0.0)
        inside += int(np.sum(np.abs(s_ref) < np.asarray(P.phi)))
    assert 20 < inside < 140  # both sides of the layer were visited


def test_outside_the_layer_it_is_smc(paper):
    """|s_i| ≥ φ_i on every joint: sat is ±1 exactly, so the torque is smc's, bit for bit."""
    rng = np.random.default_rng(7)
    bl = make_controller("smc_bl", paper.arm, P, fault_kinds=FAULT_KINDS)
    smc = make_controller(
        "smc", paper.arm, SMCParams(lam=P.lam, eta=P.eta, k=P.k), fault_kinds=FAULT_KINDS
    )
    checked = 0
    for _ in range(40):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        t1, _, i1 = bl.step(0.0, q, dq, (qd, dqd, ddqd), bl.initial_state())
        t2, _, _ = smc.step(0.0, q, dq, (qd, dqd, ddqd), smc.initial_state())
        if np.all(np.abs(i1["s"]) >= np.asarray(P.phi)):
            np.testing.assert_array_equal(t1, t2)
            checked += 1
    assert checked >= 10


def test_closed_loop_replays_in_numpy(paper):
    """Every logged torque and s of a faulty closed-loop run is the law at the logged state."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    sc = sc.replace(controllers={"bl": SMCBLParams()})
    res = simulate(sc, "bl")
    assert res.success, res.message
    ts = sc.simulation.sample_time
    ref = joint_reference(sc.arm, sc.reference, np.arange(len(res.t)) * ts)
    np.testing.assert_array_equal(ref.q, res.q_ref)
    out = [by_hand(sc.arm, SMCBLParams(), res.q[k], res.dq[k], ref.q[k], ref.dq[k], ref.ddq[k])
           for k in range(len(res.t))]  # fmt: skip
    np.testing.assert_allclose(res.tau, np.array([o[0] for o in out]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.s, np.array([o[1] for o in out]), rtol=1e-9, atol=1e-9)
    assert np.all(res.d_hat == 0.0)
    # Before the friction onset the layer keeps the loop off SMC's limit cycle: s stays on
    # the surface, deep inside the layer, and the torque moves little from sample to sample.
    early = (res.t > 0.1) & (res.t < 0.5)
    assert np.abs(res.s[early]).max() < 1e-3  # rad/s; smc's s cycles through ±2
    assert np.abs(np.diff(res.tau[early], axis=0)).max() < 0.1  # N·m; smc's jumps by ~180


def _with_bl(tmp_path, table: str):
    """The short paper scenario with ``[controllers.bl]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "bl", "smc_bl", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_bl(tmp_path, "phi = 2.0\nlambda = [1, 2, 3, 4]\n"))
    assert sc.controllers["bl"] == SMCBLParams(phi=(2.0,) * 4, lam=(1.0, 2.0, 3.0, 4.0))
    assert load_scenario(_with_bl(tmp_path, "")).controllers["bl"] == SMCBLParams()
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_bl(tmp_path, "phi = [1, 1, 0, 1]\n"))
    assert info.value.key == "controllers.bl.phi[3]" and "> 0" in info.value.message
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_bl(tmp_path, "eta = -1\n"))
    assert info.value.key == "controllers.bl.eta[1]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers") as info:
        load_scenario(_with_bl(tmp_path, "phi = [1, 2]\n"))
    assert info.value.key == "controllers.bl.phi"


def test_gain_rule():
    """Any arm: smc's rule and φ_i = ρ η_i Ts / m_i, which is 0.5 rad/s · ρ on every joint."""
    scale = rules.ArmScale(m=np.array([2.0, 0.5, 0.01]), rho=3.0, omega=12.5, ts=0.01)
    p, smc = gain_rule(scale), smc_rule(scale)
    assert (p.lam, p.eta, p.k) == (smc.lam, smc.eta, smc.k)
    np.testing.assert_allclose(p.phi, 1.5, rtol=1e-12)


def test_ur5_with_the_rule_does_not_chatter(tmp_path):
    """ur5-faults, 3 s with the faults at 1 s and 2 s, smc_bl with its rule's gains next to
    smc with its own (one compiled law: smc's ur5 kernels serve both): smooth where smc
    chatters, before the faults, and it keeps track after them."""
    text = scenario_text("ur5-faults") + '\n[controllers.bl]\ntype = "smc_bl"\n'
    (tmp_path / "ur5.toml").write_text(text)
    sc = load_scenario(tmp_path / "ur5.toml")
    assert sc.derived_gains["bl"] == ("lambda", "eta", "k", "phi")
    faults = tuple(dataclasses.replace(f, onset=f.onset / 10) for f in sc.faults)
    sim = dataclasses.replace(sc.simulation, duration=3.0)
    sc = sc.replace(simulation=sim, faults=faults)
    res = {name: simulate(sc, name) for name in ("bl", "smc")}
    assert res["bl"].success and res["smc"].success
    tv = {name: np.abs(np.diff(r.tau[r.t < 1.0], axis=0)).sum() for name, r in res.items()}
    assert tv["bl"] < 1e-3 * tv["smc"]
    assert np.abs(res["bl"].error).max() < 0.3
