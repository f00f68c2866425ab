"""``eso``: the law against its formula, a closed-loop run replayed in NumPy, the observer's
discrete error dynamics, the estimate of d, its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import rules
from ftcarm.components.controllers.eso import ESOParams, gain_rule
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import (
    FAULT_KINDS,
    assert_chained_steps,
    assert_run_replays,
    short_scenario,
    short_scenario_with_controller,
)

TS = 0.01


def observer(omega_o: float, ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Φ, Γ and L of one joint's current-estimator ESO (Miklosovic, Radke & Gao 2006)."""
    b = np.exp(-omega_o * ts)
    phi = np.array([[1.0, ts, ts * ts / 2.0], [0.0, 1.0, ts], [0.0, 0.0, 1.0]])
    gam = np.array([ts * ts / 2.0, ts, 0.0])
    gain = np.array([1.0 - b**3, 1.5 * (1.0 - b) ** 2 * (1.0 + b) / ts, (1.0 - b) ** 3 / ts**2])
    return phi, gam, gain


class ByHand:
    """The law in NumPy, on the arm's own M, C, G: one 3-vector observer per joint, its
    prediction carried from sample to sample (None before the first)."""

    def __init__(self, arm, p: ESOParams, ts: float = TS):
        self.arm, self.p, self.ts = arm, p, ts
        self.obs = [observer(w, ts) for w in p.omega_o]
        self.z_bar: list[np.ndarray] | None = None

    def step(self, q, dq, qd, dqd, ddqd):
        n = len(q)
        if self.z_bar is None:
            self.z_bar = [np.array([q[i], dq[i], 0.0]) for i in range(n)]
        z_hat = [zb + L * (q[i] - zb[0]) for i, (zb, (_, _, L)) in
                 enumerate(zip(self.z_bar, self.obs, strict=True))]  # fmt: skip
        z3 = np.array([z[2] for z in z_hat])
        u = ddqd + np.asarray(self.p.kd) * (dqd - dq) + np.asarray(self.p.kp) * (qd - q) - z3
        M = self.arm.mass_matrix(q)
        tau = M @ u + self.arm.coriolis_matrix(q, dq) @ dq + self.arm.gravity(q)
        self.z_bar = [phi @ z + gam * u[i] for i, (z, (phi, gam, _)) in
                      enumerate(zip(z_hat, self.obs, strict=True))]  # fmt: skip
        return tau, -M @ z3

    def state(self) -> np.ndarray:
        zb = np.array(self.z_bar)  # (n, 3)
        return np.concatenate([zb[:, 0], zb[:, 1], zb[:, 2], [1.0]])


def test_step_is_the_formula(paper):
    """Five chained steps at random states, from the initial state, against :class:`ByHand`."""
    rng = np.random.default_rng(2)
    p = ESOParams(kp=(100.0, 200.0, 300.0, 50.0), kd=(10.0, 20.0, 5.0, 4.0),
                  omega_o=(30.0, 60.0, 100.0, 250.0))  # fmt: skip
    ctrl = make_controller("eso", paper.arm, p, fault_kinds=FAULT_KINDS)
    state = ctrl.initial_state()
    assert state.shape == (13,) and np.all(state == 0.0)
    assert_chained_steps(ctrl, ByHand(paper.arm, p), rng)


def test_observer_error_poles():
    """The default observer's error dynamics ``ε_k = (I - L [1 0 0]) Φ ε_{k-1}``: all three
    eigenvalues at β = exp(-ω_o Ts) = 0.37, the continuous poles -ω_o mapped; and one joint's
    whole loop (ZOH double integrator with input gain b, PD, observer) stable for b from
    0.2 to 4.5, with the spectrum at b = 1 the PD's poles and the observer's."""
    wo = ESOParams().omega_o[0]
    phi, gam, L = observer(wo, TS)
    err = (np.eye(3) - np.outer(L, [1.0, 0.0, 0.0])) @ phi
    beta = np.exp(-wo * TS)
    assert beta == pytest.approx(np.exp(-1.0))
    np.testing.assert_allclose(np.poly(err), np.poly([beta] * 3), atol=1e-12)
    kp, kd = ESOParams().kp[0], ESOParams().kd[0]

    def loop(b: float) -> np.ndarray:
        """State (q, q̇, z̄1, z̄2, z̄3); u = -Kp q - Kd q̇ - ẑ3, q̈ = b u."""
        z_hat = np.hstack([L[:, None], np.zeros((3, 1)), np.eye(3) - np.outer(L, [1, 0, 0])])
        u = np.array([-kp, -kd, 0.0, 0.0, 0.0]) - z_hat[2]
        A = np.zeros((5, 5))
        A[0] = np.array([1.0, TS, 0, 0, 0]) + TS * TS / 2 * b * u
        A[1] = np.array([0.0, 1.0, 0, 0, 0]) + TS * b * u
        A[2:] = phi @ z_hat + np.outer(gam, u)
        return A

    pd = np.array([[1.0, TS], [0.0, 1.0]]) - np.outer([TS * TS / 2, TS], [kp, kd])
    expect = np.poly(np.concatenate([np.linalg.eigvals(pd), [beta] * 3]))
    np.testing.assert_allclose(np.poly(loop(1.0)), expect, atol=1e-9)
    for b in (0.2, 0.5, 1.0, 2.0, 4.5):
        assert np.abs(np.linalg.eigvals(loop(b))).max() < 1.0, b
    assert np.abs(np.linalg.eigvals(loop(5.5))).max() > 1.0  # the PD's own b Kd Ts < 2


def test_rule_on_the_paper_arm(paper):
    """The rule for any arm (``Kp = ω²``, ``Kd = 2 ω``, ``ω_o = min(5 ω, 1 / Ts)``) gives
    the paper arm's defaults (ω = 20 rad/s there)."""
    t = np.arange(0.0, 30.0 + TS / 2, TS)
    ref = joint_reference(paper.arm, paper.reference, t)
    assert gain_rule(rules.arm_scale(paper.arm, ref.q, TS)) == ESOParams()


@pytest.fixture(scope="module")
def faulty_run(paper):
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    sc = sc.replace(controllers={"x": ESOParams()})
    return sc, simulate(sc, "x")


def test_closed_loop_replays_in_numpy(faulty_run):
    """Every logged torque and D̂ of a faulty closed-loop run is the law at the logged state,
    the observer carried through the samples in NumPy."""
    sc, res = faulty_run
    assert_run_replays(sc, res, ByHand(sc.arm, ESOParams(), sc.simulation.sample_time))


def test_estimate_tracks_d(faulty_run):
    """D̂ = -M ẑ3 estimates the logged d: nothing to estimate before the friction (0.5 s);
    0.1 s after each onset (friction at 0.5 s, efficiency 0.5 at 1 s) it is within 10 % of
    the largest |d| of the joint."""
    _, res = faulty_run
    before = res.t < 0.5
    assert np.all(res.d[before] == 0.0) and np.abs(res.d_hat[before]).max() < 1e-3
    settled = ((res.t >= 0.6) & (res.t < 1.0)) | (res.t >= 1.1)
    err = np.abs(res.d_hat - res.d)[settled].max(axis=0)
    scale = np.abs(res.d[settled]).max(axis=0)
    assert np.all(scale > 10.0)  # d is there to estimate: Coulomb friction 50 N·m, α = 0.5
    assert np.all(err < 0.1 * scale), (err, scale)


def _with_eso(tmp_path, table: str):
    """The short paper scenario with ``[controllers.x]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "x", "eso", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_eso(tmp_path, "kp = 300.0\nomega_o = [50, 60, 70, 80]\n"))
    assert sc.controllers["x"] == ESOParams(kp=(300.0,) * 4,
                                            omega_o=(50.0, 60.0, 70.0, 80.0))  # fmt: skip
    for bad in ("omega_o = 0.0", "omega_o = [100, -1, 100, 100]"):
        with pytest.raises(ConfigError) as info:
            load_scenario(_with_eso(tmp_path, bad + "\n"))
        assert info.value.key.startswith("controllers.x.omega_o[") and "> 0" in info.value.message
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_eso(tmp_path, "kd = -1\n"))
    assert info.value.key == "controllers.x.kd[1]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers") as info:
        load_scenario(_with_eso(tmp_path, "kp = [1, 2]\n"))
    assert info.value.key == "controllers.x.kp"
