"""Controllers: the step function against the paper's formulas and against the loop's logs."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.controllers import REGISTRY, rbf_centers
from ftcarm.config.scenario import load_scenario
from ftcarm.sim.controller import make_controller
from tests.conftest import FAULT_KINDS


@pytest.fixture(scope="module")
def arm():
    return load_scenario("paper").arm


def _by_hand(arm, params, W, q, dq, qd, dqd, ddqd, ts, mu):
    """Eqs. (10), (13)-(15), (21) and the consistent law, in plain NumPy."""
    lam, eta, k = (np.asarray(x) for x in (params.lam, params.eta, params.k))
    e, de = q - qd, dq - dqd
    s = de + lam * e
    M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, dq), arm.gravity(q)
    u = M @ (ddqd - lam * de) + C @ (dqd - lam * e) - k * s + G - eta * np.sign(s)
    if params.rbf is None:
        return u, W, s
    rbf = params.rbf
    n = q.size
    H = np.exp(
        -(np.sum((q - mu[:, :n]) ** 2, axis=1) + np.sum((qd - mu[:, n:]) ** 2, axis=1))
        / rbf.width**2
    )
    u = u + W.T @ H
    W_next = W - ts * rbf.gain * (np.outer(H, s) + rbf.leakage * np.linalg.norm(s) * W)
    return u, W_next, s


@pytest.mark.parametrize("kind", ["smc", "smc_rbf"])
def test_step_equals_paper_formulas(arm, kind):
    rng = np.random.default_rng(3)
    params = REGISTRY[kind]
    q_range = (np.full(4, -1.0), np.full(4, 1.0))
    ctrl = make_controller(kind, arm, sample_time=0.01, q_range=q_range, fault_kinds=FAULT_KINDS)
    mu = rbf_centers(params.rbf, 4, q_range, 0) if params.rbf else np.zeros((0, 8))
    for _ in range(20):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, 4) for _ in range(5))
        W = rng.normal(size=ctrl.initial_state().shape)
        W_before = W.copy()
        tau, W_next, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), W)
        u, W_ref, s = _by_hand(arm, params, W, q, dq, qd, dqd, ddqd, 0.01, mu)
        np.testing.assert_allclose(tau, u, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(W_next, W_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["s"], s, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(W, W_before)  # the step does not mutate its state


def test_printed_law_flips_the_gradient_term_only(arm):
    from ftcarm.components.controllers import RBFParams, SMCParams

    rng = np.random.default_rng(5)
    q, dq, qd, dqd, ddqd = (rng.uniform(-1, 1, 4) for _ in range(5))
    W = rng.normal(size=(100, 4))
    out = {}
    for law in ("consistent", "printed"):
        ctrl = make_controller(
            "smc_rbf", arm, SMCParams(rbf=RBFParams(law=law)), fault_kinds=FAULT_KINDS
        )
        out[law] = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), W)
    (t1, W1, i1), (t2, W2, _) = out["consistent"], out["printed"]
    np.testing.assert_array_equal(t1, t2)  # same torque this sample
    leak = -0.01 * 0.4 * 0.15 * np.linalg.norm(i1["s"]) * W
    # consistent: W - Ts Δ H sᵀ + leak ; printed: W + Ts Δ H sᵀ + leak
    np.testing.assert_allclose((W1 + W2) / 2, W + leak, atol=1e-12)


def test_sign_of_zero_is_zero(arm):
    ctrl = make_controller("smc", arm, fault_kinds=FAULT_KINDS)
    q = np.array([0.2, 0.8, -1.0, 0.2])
    tau, _, info = ctrl.step(
        0.0, q, np.zeros(4), (q, np.zeros(4), np.zeros(4)), ctrl.initial_state()
    )
    assert np.all(info["s"] == 0.0)
    np.testing.assert_allclose(tau, arm.gravity(q), atol=1e-12)  # s = 0: no switching term


def test_step_replays_the_simulated_loop(paper_runs, paper):
    """The Python-callable step is the loop's controller: replay the logs bit for bit."""
    res = paper_runs["smc_rbf"]
    q_range = (res.q_ref.min(axis=0), res.q_ref.max(axis=0))
    ctrl = make_controller(
        "smc_rbf",
        paper.arm,
        paper.controllers["smc_rbf"],
        0.01,
        q_range=q_range,
        fault_kinds=FAULT_KINDS,
    )
    from ftcarm.components.reference import joint_reference

    ref = joint_reference(paper.arm, paper.reference, res.t)
    W = ctrl.initial_state()
    for k in range(0, 1200):
        tau, W, info = ctrl.step(
            res.t[k], res.q[k], res.dq[k], (ref.q[k], ref.dq[k], ref.ddq[k]), W
        )
        np.testing.assert_array_equal(tau, res.tau[k])
        np.testing.assert_array_equal(info["d_hat"], res.d_hat[k])


def test_paper_centres_are_all_equal_and_spread_ones_are_not():
    from ftcarm.components.controllers import RBFParams

    lo, hi = np.zeros(4), np.ones(4)
    paper = rbf_centers(RBFParams(), 4, (lo, hi), seed=0)
    assert paper.shape == (100, 8) and np.all(paper == 0.5)
    for layout in ("grid", "lhs"):
        mu = rbf_centers(RBFParams(centers=layout), 4, (lo, hi), seed=0)
        assert mu.shape == (100, 8)
        assert np.ptp(mu[:, :4], axis=0).min() > 1.0  # spread over range + 2 * 0.3
        assert np.all(mu >= -0.3 - 1e-12) and np.all(mu <= 1.3 + 1e-12)
    a = rbf_centers(RBFParams(centers="lhs"), 4, (lo, hi), seed=1)
    b = rbf_centers(RBFParams(centers="lhs"), 4, (lo, hi), seed=1)
    np.testing.assert_array_equal(a, b)
