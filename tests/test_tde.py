"""``tde``: the law against its formula, a closed-loop run replayed in NumPy, the TDE
stability condition of the defaults, its TOML."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import rules
from ftcarm.components.controllers.tde import TDEParams, gain_rule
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


class ByHand:
    """The law in NumPy, on the arm's own M, C, G, carrying τ_{k-1} and q̇_{k-1} (None
    before the first sample)."""

    def __init__(self, arm, p: TDEParams, ts: float = TS):
        self.arm, self.ts = arm, ts
        self.kp, self.kd, self.mbar = (np.asarray(v, dtype=float) for v in (p.kp, p.kd, p.mbar))
        self.prev: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, q, dq, qd, dqd, ddqd):
        bias = self.arm.coriolis_matrix(q, dq) @ dq + self.arm.gravity(q)
        if self.prev is None:
            h, d_hat = bias, np.zeros(len(q))  # the nominal arm at rest
        else:
            tau_prev, dq_prev = self.prev
            acc = (dq - dq_prev) / self.ts  # mean acceleration under τ_{k-1}
            h = tau_prev - np.diag(self.mbar) @ acc
            d_hat = tau_prev - (self.arm.mass_matrix(q) @ acc + bias)
        tau = np.diag(self.mbar) @ (ddqd + self.kd * (dqd - dq) + self.kp * (qd - q)) + h
        self.prev = (tau, np.array(dq, dtype=float))
        return tau, d_hat

    def state(self) -> np.ndarray:
        return np.concatenate([*self.prev, [1.0]])


def test_step_is_the_formula(paper):
    """Five chained steps at random states, from the initial state, against :class:`ByHand`."""
    rng = np.random.default_rng(3)
    p = TDEParams(kp=(100.0, 200.0, 300.0, 50.0), kd=(10.0, 20.0, 5.0, 4.0),
                  mbar=(0.3, 0.2, 0.1, 0.05))  # fmt: skip
    ctrl = make_controller("tde", paper.arm, p, fault_kinds=FAULT_KINDS)
    state = ctrl.initial_state()
    assert state.shape == (9,) and np.all(state == 0.0)
    assert_chained_steps(ctrl, ByHand(paper.arm, p), rng)


def joint_loop(lam: float, kp: float, kd: float) -> np.ndarray:
    """One joint of unit inertia under the zero-order hold with TDE, ``λ = M̄ / m``: state
    ``(q, q̇, τ_{k-1}, q̇_{k-1})``, a constant reference and H at zero."""
    tau = np.array([-lam * kp, -lam * kd - lam / TS, 1.0, lam / TS])
    A = np.zeros((4, 4))
    A[0] = np.array([1.0, TS, 0.0, 0.0]) + TS * TS / 2.0 * tau
    A[1] = np.array([0.0, 1.0, 0.0, 0.0]) + TS * tau
    A[2] = tau
    A[3] = [0.0, 1.0, 0.0, 0.0]
    return A


def test_default_inertia_meets_the_tde_condition(paper):
    """Along the paper reference the eigenvalues λ of M(q)⁻¹ M̄ lie in [0.49, 0.98]
    (``ρ(I - M⁻¹ M̄) < 0.51``), and with the efficiency loss (λ α, α = 0.5) still inside
    the sampled loop's window ``2 Kp Ts / (Kp Ts + 2 Kd) < λ < 2 / (1 + Kd Ts / 2)``,
    (0.095, 1.67) at the default gains, which one joint's loop shows: stable inside,
    unstable just outside either end."""
    p = TDEParams()
    t = np.arange(0.0, 30.0 + TS / 2, TS)
    ref = joint_reference(paper.arm, paper.reference, t)
    M = paper.arm.mass_matrix(np.ascontiguousarray(ref.q[::5]))
    lam = np.linalg.eigvals(np.linalg.solve(M, np.diag(p.mbar)[None]))
    assert np.all(np.abs(lam.imag) < 1e-9)
    lam = lam.real
    assert lam.min() > 0.49 and lam.max() < 0.99, (lam.min(), lam.max())
    assert np.abs(1.0 - lam).max() < 0.51
    kp, kd = p.kp[0], p.kd[0]
    lo, hi = 2.0 * kp * TS / (kp * TS + 2.0 * kd), 2.0 / (1.0 + kd * TS / 2.0)
    assert (lo, hi) == pytest.approx((2.0 / 21.0, 5.0 / 3.0))
    assert lo < 0.5 * lam.min() and lam.max() < hi
    for x in np.geomspace(1.02 * lo, 0.99 * hi, 40):
        assert np.abs(np.linalg.eigvals(joint_loop(x, kp, kd))).max() < 1.0, x
    for x in (0.98 * lo, 1.01 * hi):
        assert np.abs(np.linalg.eigvals(joint_loop(x, kp, kd))).max() > 1.0, x


def test_rule_on_the_paper_arm(paper):
    """The rule for any arm (``M̄ = m / ρ``, ``Kp = ω²``, ``Kd = 2 ω``) gives the paper
    arm's defaults, up to their rounding."""
    t = np.arange(0.0, 30.0 + TS / 2, TS)
    ref = joint_reference(paper.arm, paper.reference, t)
    rule = gain_rule(rules.arm_scale(paper.arm, ref.q, TS))
    p = TDEParams()
    np.testing.assert_allclose(rule.kp, p.kp)
    np.testing.assert_allclose(rule.kd, p.kd)
    np.testing.assert_allclose(rule.mbar, p.mbar, atol=0.005)


@pytest.fixture(scope="module")
def faulty_run(paper):
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    sc = sc.replace(controllers={"x": TDEParams()})
    return sc, simulate(sc, "x")


def test_closed_loop_replays_in_numpy(faulty_run):
    """Every logged torque and d̂ of a faulty closed-loop run is the law at the logged state,
    τ_{k-1} and q̇_{k-1} carried through the samples in NumPy."""
    sc, res = faulty_run
    assert_run_replays(sc, res, ByHand(sc.arm, TDEParams(), sc.simulation.sample_time))


def test_estimate_tracks_d(faulty_run):
    """d̂, the previous interval's inverse-dynamics residual, estimates the logged d: 0.1 s
    after each onset (friction at 0.5 s, efficiency 0.5 at 1 s) within 5 % of the
    joint's largest |d|."""
    _, res = faulty_run
    before = res.t < 0.5
    assert np.all(res.d[before] == 0.0) and np.abs(res.d_hat[before]).max() < 1e-3
    settled = ((res.t >= 0.6) & (res.t < 1.0)) | (res.t >= 1.1)
    err = np.abs(res.d_hat - res.d)[settled].max(axis=0)
    scale = np.abs(res.d[settled]).max(axis=0)
    assert np.all(scale > 10.0)
    assert np.all(err < 0.05 * scale), (err, scale)


def _with_tde(tmp_path, table: str):
    """The short paper scenario with ``[controllers.x]`` (``table``) before its smc."""
    return short_scenario_with_controller(tmp_path, "x", "tde", table)


def test_toml(tmp_path):
    sc = load_scenario(_with_tde(tmp_path, "kd = 30.0\nmbar = [0.2, 0.2, 0.1, 0.1]\n"))
    assert sc.controllers["x"] == TDEParams(kd=(30.0,) * 4, mbar=(0.2, 0.2, 0.1, 0.1))
    for bad, key in (("mbar = 0.0", "mbar[1]"), ("mbar = [0.2, 0.2, -0.1, 0.1]", "mbar[3]")):
        with pytest.raises(ConfigError) as info:
            load_scenario(_with_tde(tmp_path, bad + "\n"))
        assert info.value.key == f"controllers.x.{key}" and "> 0" in info.value.message
    with pytest.raises(ConfigError) as info:
        load_scenario(_with_tde(tmp_path, "kp = -1\n"))
    assert info.value.key == "controllers.x.kp[1]" and ">= 0" in info.value.message
    with pytest.raises(ConfigError, match="expected 4 numbers") as info:
        load_scenario(_with_tde(tmp_path, "mbar = [0.1, 0.2, 0.3]\n"))
    assert info.value.key == "controllers.x.mbar"
