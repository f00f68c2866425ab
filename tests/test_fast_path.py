"""The compiled fast path against a slow, obvious loop; same-seed determinism; batch = single.

The slow loop (:func:`slow_run`) is plain Python + NumPy on independent code
paths: Pinocchio (the oracle) for M, C, G and ``h = C dq + G``, ``np.linalg``
for every solve, the full 8x8 W matrix of the state ``x = (q, dq)`` instead of
the kernel's block elimination. It implements the same algorithm as
:func:`ftcarm.codegen.template.run_chunk`:

- controller at ``t_k = k Ts`` (eqs. 10, 13-15, 6-9, 21, consistent law),
  torque held until ``t_{k+1}``;
- plant ``M q'' + C q' + G + tau_fric = alpha tau``, each hold interval split
  at a fault onset inside it, ``substeps`` ROSW2 steps per piece
  (Verwer et al. 1999, gamma = 1 + 1/sqrt(2)):
  ``W = I - gamma h J``, ``J = [[0, I], [0, -M0^-1 D0]]``,
  ``D0 = diag(b + c/psi sech^2(dq/psi))`` (0 without friction),
  ``k1 = W^-1 f(x)``, ``k2 = W^-1 (f(x + h k1) - 2 k1)``,
  ``x' = x + h (1.5 k1 + 0.5 k2)``;
- a fault acts for ``t >= onset``; the logged lumped uncertainty is
  ``d = tau_fric(dq_k) - (alpha - 1) tau_k`` at ``t_k+``.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from ftcarm.components.controllers import LAWS
from ftcarm.components.faults import Efficiency, Friction
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import Scenario
from ftcarm.oracles.pinocchio_model import pinocchio_arm
from ftcarm.sim.simulator import simulate, simulate_batch
from tests.conftest import short_scenario

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)
TOL = 1e-9
LOGS = ("q", "dq", "tau", "d", "d_hat", "s")


def _snap(t_on: float, ts: float) -> float:
    """An onset within 1e-9 Ts of a sample is on it (the simulator's documented rule)."""
    if not np.isfinite(t_on):
        return t_on
    k = round(t_on / ts)
    return k * ts if abs(t_on / ts - k) < 1e-9 else t_on


def _faults(sc: Scenario) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    n = sc.arm.n
    fric = [f for f in sc.faults if isinstance(f, Friction)]
    eff = [f for f in sc.faults if isinstance(f, Efficiency)]
    assert len(fric) <= 1 and len(eff) <= 1, "the slow loop takes one fault of each kind"
    b, c, psi, t_fric = np.zeros(n), np.zeros(n), np.ones(n), np.inf
    if fric:
        f = fric[0]
        b, c = np.broadcast_to(f.viscous, n) * 1.0, np.broadcast_to(f.coulomb, n) * 1.0
        psi, t_fric = np.broadcast_to(f.psi, n) * 1.0, f.onset
    alpha, t_eff = np.ones(n), np.inf
    if eff:
        alpha, t_eff = np.broadcast_to(eff[0].alpha, n) * 1.0, eff[0].onset
    ts = sc.simulation.sample_time
    return _snap(t_fric, ts), b, c, psi, _snap(t_eff, ts), alpha


def slow_run(sc: Scenario, controller: str) -> dict[str, np.ndarray]:
    """The closed loop in plain Python + NumPy + Pinocchio; logs at every sample."""
    plant, nom = pinocchio_arm(sc.plant_arm), pinocchio_arm(sc.arm)
    sim = sc.simulation
    ts, substeps = sim.sample_time, sim.substeps
    assert sim.integrator == "rosw2"
    N = round(sim.duration / ts) + 1
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    t_fric, b, c, psi, t_eff, alpha = _faults(sc)
    params = sc.controllers[controller]
    lam, k_gain, eta = (np.asarray(x, dtype=float) for x in (params.lam, params.k, params.eta))
    rbf = params.rbf
    n = sc.arm.n
    if rbf is not None:
        assert rbf.centers == "paper"
        mu1 = mu2 = np.full((rbf.neurons, n), rbf.center_value)
        W = np.zeros((rbf.neurons, n))

    def fric(v: np.ndarray) -> np.ndarray:
        return b * v + c * np.tanh(v / psi)

    def f(x: np.ndarray, tau_eff: np.ndarray, fric_on: bool) -> np.ndarray:
        q, v = x[:n], x[n:]
        rhs = tau_eff - plant.bias_forces(q, v) - (fric(v) if fric_on else 0.0)
        return np.concatenate([v, np.linalg.solve(plant.mass_matrix(q), rhs)])

    def rosw2(x: np.ndarray, tau_eff: np.ndarray, fric_on: bool, h: float) -> np.ndarray:
        v = x[n:]
        D0 = b + c / psi / np.cosh(v / psi) ** 2 if fric_on else np.zeros(n)
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:, n:] = -np.linalg.solve(plant.mass_matrix(x[:n]), np.diag(D0))
        W_mat = np.eye(2 * n) - GAMMA * h * J
        k1 = np.linalg.solve(W_mat, f(x, tau_eff, fric_on))
        k2 = np.linalg.solve(W_mat, f(x + h * k1, tau_eff, fric_on) - 2.0 * k1)
        return x + h * (1.5 * k1 + 0.5 * k2)

    logs = {name: np.empty((N, n)) for name in LOGS}
    x = np.concatenate([ref.q[0], np.zeros(n)])
    for k in range(N):
        t = k * ts
        q, dq = x[:n].copy(), x[n:].copy()
        qd, dqd, ddqd = ref.q[k], ref.dq[k], ref.ddq[k]
        # controller, eqs. (10), (13)-(15) with the nominal M, C, G
        e, de = q - qd, dq - dqd
        s = de + lam * e
        M, C, G = nom.mass_matrix(q), nom.coriolis_matrix(q, dq), nom.gravity(q)
        tau = M @ (ddqd - lam * de) + C @ (dqd - lam * e) - k_gain * s + G - eta * np.sign(s)
        d_hat = np.zeros(n)
        if rbf is not None:  # eqs. (6)-(9), (21), Ŵ' = -Δ (H sᵀ + ρ |s| Ŵ), forward Euler
            H = np.exp(-(np.sum((q - mu1) ** 2, 1) + np.sum((qd - mu2) ** 2, 1)) / rbf.width**2)
            d_hat = W.T @ H
            tau = tau + d_hat
            law = LAWS[rbf.law]
            W = W - ts * rbf.gain * (law * np.outer(H, s) + rbf.leakage * np.linalg.norm(s) * W)
        d = (fric(dq) if t >= t_fric else 0.0) - ((alpha - 1.0) * tau if t >= t_eff else 0.0)
        for name, val in zip(LOGS, (q, dq, tau, d, d_hat, s), strict=True):
            logs[name][k] = val
        if k == N - 1:
            break
        # plant over [t_k, t_{k+1}), split at an onset inside it
        t_end = (k + 1) * ts
        cuts = sorted({t, t_end} | {t_on for t_on in (t_fric, t_eff) if t < t_on < t_end})
        for t0, t1 in itertools.pairwise(cuts):
            tau_eff = alpha * tau if t0 >= t_eff else tau
            h = (t1 - t0) / substeps
            for _ in range(substeps):
                x = rosw2(x, tau_eff, t0 >= t_fric, h)
    return logs


def _with_faults(sc: Scenario, t_fric: float, t_eff: float, duration: float) -> Scenario:
    """The paper scenario shortened to ``duration``, onsets moved into it, 10 substeps."""
    return short_scenario(sc, duration, friction=t_fric, eff=t_eff, substeps=10)


@pytest.mark.parametrize("controller", ["smc", "smc_rbf"])
@pytest.mark.parametrize(
    ("t_fric", "t_eff"), [(0.2, 0.4), (0.2049, 0.4033)], ids=["onsets-on-samples", "off-samples"]
)
def test_fast_path_equals_slow_loop(paper, controller, t_fric, t_eff):
    """q, dq, tau, d, d_hat, s at every sample of a 0.6 s run with both faults inside it."""
    sc = _with_faults(paper, t_fric, t_eff, duration=0.6)
    fast = simulate(sc, controller)
    assert fast.success, fast.message
    slow = slow_run(sc, controller)
    # s(t_0) = 0 exactly on both paths (q = qd, dq = dqd = 0), and sign(0) = 0; after that
    # the smallest |s| says how close the run came to a legitimate sign(s) flip.
    s_min = float(np.min(np.abs(slow["s"][1:])))
    for name in LOGS:
        err = np.abs(getattr(fast, name) - slow[name])
        k, j = np.unravel_index(np.argmax(err), err.shape)
        assert err[k, j] <= TOL, (
            f"{name}: |fast - slow| = {err[k, j]:.3g} at t = {fast.t[k]:.2f} s, joint {j + 1} "
            f"(min |s| for t > 0 = {s_min:.3g}; below ~1e-12 a sign(s) flip is legitimate)"
        )


def test_same_scenario_twice_is_bit_identical(paper):
    sc = _with_faults(paper, 0.2, 0.4, duration=1.0)
    for controller in ("smc", "smc_rbf"):
        a, b = simulate(sc, controller), simulate(sc, controller)
        for name in (*LOGS, "W_final", "t", "q_ref"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert a.message == b.message


def test_batch_equals_single_runs_bit_for_bit(paper):
    """Differing faults, friction, gains, durations and plant mass, in one batch."""
    base = _with_faults(paper, 0.2, 0.4, duration=1.0)
    fric, eff = base.faults
    ctrl = base.controllers["smc_rbf"]
    variants = [
        base,
        base.replace(faults=(dataclasses.replace(fric, onset=0.137), eff)),
        base.replace(
            faults=(
                dataclasses.replace(fric, viscous=(9.0,) * 4, coulomb=(20.0,) * 4),
                dataclasses.replace(eff, alpha=(0.3,) * 4, onset=0.5031),
            )
        ),
        base.replace(controllers={"smc_rbf": dataclasses.replace(ctrl, k=(5.0, 5.0, 5.0, 3.0))}),
        base.replace(simulation=dataclasses.replace(base.simulation, duration=0.7)),
        base.replace(mass_scale=1.3),
        base.replace(faults=()),
    ]
    batch = simulate_batch(variants, "smc_rbf")
    assert len(batch) == len(variants)
    for i, (sc, got) in enumerate(zip(variants, batch, strict=True)):
        want = simulate(sc, "smc_rbf")
        assert got.success == want.success and got.message == want.message
        for name in (*LOGS, "W_final", "t"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), f"{i} {name}")
