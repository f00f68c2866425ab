"""The plant integrator (ROSW2 W-method in ftcarm.codegen.template) against scipy's Radau.

The full 30 s convergence study is benchmarks/check_convergence.py
(docs/integrator.md); here: a short window of the closed loop, the order of
convergence of the plant step, stiff stability at a 10 ms step, and a fault
onset inside a hold interval.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ftcarm.components.faults import Efficiency, Friction
from ftcarm.config.scenario import load_scenario
from ftcarm.model.dh import dh_arm
from ftcarm.oracles.radau import PlantODE, simulate_radau
from ftcarm.sim.sampled_loop import FaultSchedule
from ftcarm.sim.simulator import plant_stepper, simulate
from tests.conftest import short_scenario

# Radau settings for the closed-loop checks: at rtol 1e-8 Radau agrees with
# rtol 1e-10 to ~1e-11 rad over the full 30 s (docs/integrator.md).
RTOL, ATOL = 1e-8, 1e-10
# The short-window convergence check runs at 20 plant steps per hold interval:
# there this 2 s window (faults from 0.5 s) is within 0.3% of Radau. At the scenario
# default of 10 (docs/integrator.md §6: the full 30 s study meets every tolerance of
# the paper issue) its SMC RMSE is 1.8% off, too close to 2% to be a stable test; the
# window is mostly fault phase, and test_short_window_default_substeps holds the
# default to the fault-phase tolerance of 5%.
SUBSTEPS = 20
# Before the friction onset the fast path follows Radau to ~1e-4 rad (its own
# O(h²) error). After it the sampled sign(s) chatters: a tiny difference flips
# sign(s) at a sample and the two runs separate at the chattering scale (about
# 1e-2 rad: a ±80 N·m torque alternating every 10 ms), while statistics such as
# the RMSE still agree.
Q_TOL_SMOOTH = 2e-4  # rad
Q_TOL_CHATTER = 1.5e-2  # rad


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


# ---------------------------------------------------------------- (a) short window


@pytest.fixture(scope="module")
def window_runs(paper):
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0, substeps=SUBSTEPS)
    runs = {}
    for name in ("smc", "smc_rbf"):
        runs[name] = (simulate(sc, name), simulate_radau(sc, name, rtol=RTOL, atol=ATOL))
    return sc, runs


@pytest.mark.parametrize("controller", ["smc", "smc_rbf"])
def test_short_window_matches_radau(window_runs, controller):
    _, runs = window_runs
    fast, radau = runs[controller]
    assert fast.success and radau.success, (fast.message, radau.message)
    rel = np.abs(fast.rmse() / radau.rmse() - 1.0)
    assert rel.max() < 0.02, f"per-joint RMSE differs by {rel} from Radau"
    dev = np.abs(fast.q - radau.q).max(axis=1)
    assert dev[fast.t < 0.5].max() < Q_TOL_SMOOTH
    assert dev.max() < Q_TOL_CHATTER
    # The loop is the same: the first sample's torque and estimate agree exactly.
    np.testing.assert_array_equal(fast.tau[0], radau.tau[0])
    np.testing.assert_array_equal(fast.d_hat[:2], radau.d_hat[:2])


@pytest.mark.parametrize("controller", ["smc", "smc_rbf"])
def test_short_window_default_substeps(paper, controller):
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    assert sc.simulation.substeps == 10
    fast = simulate(sc, controller)
    radau = simulate_radau(sc, controller, rtol=RTOL, atol=ATOL)
    rel = np.abs(fast.rmse() / radau.rmse() - 1.0)
    assert rel.max() < 0.05, f"per-joint RMSE differs by {rel} from Radau"
    dev = np.abs(fast.q - radau.q).max(axis=1)
    assert dev[fast.t < 0.5].max() < Q_TOL_SMOOTH


def test_short_window_logs_consistent(window_runs):
    """d_t at t_k+ is computed from the same state by both: compare it where states agree."""
    _, runs = window_runs
    fast, radau = runs["smc"]
    k = np.searchsorted(fast.t, 0.5)  # friction acts from this sample on
    assert np.all(fast.d[:k] == 0.0) and np.all(radau.d[:k] == 0.0)
    assert np.all(radau.d[k] != 0.0)
    np.testing.assert_allclose(fast.d[k], radau.d[k], rtol=1e-3)


# ---------------------------------------------------------------- (b) order


class _Fric:
    """The paper's friction fault acting from t = 0, and its b, c, psi as arrays."""

    def __init__(self, paper):
        self.fault = dataclasses.replace(
            next(f for f in paper.faults if isinstance(f, Friction)), onset=0.0
        )
        self.b, self.c, self.psi = (np.array(x) for x in (self.fault.viscous,
                                    self.fault.coulomb, self.fault.psi))  # fmt: skip


def _rosw2(arm, fa, q0, dq0, tau, h, T):
    step = plant_stepper(arm, [fa.fault])
    q, dq = q0.copy(), dq0.copy()
    for _ in range(round(T / h)):
        q, dq, ok = step(q, dq, tau, 0.0, h)
        assert ok
    return np.concatenate([q, dq])


def _ode(arm, fa):
    return PlantODE(arm, FaultSchedule([fa.fault], arm.n, 0.01), t=0.0)


def _radau_plant(arm, fa, q0, dq0, tau, T):
    ode = _ode(arm, fa)
    ode.tau_eff = tau
    y0 = np.concatenate([q0, dq0])
    sol = solve_ivp(ode, (0.0, T), y0, method="Radau", rtol=1e-12, atol=1e-14, jac=ode.jacobian)
    assert sol.success
    return sol.y[:, -1]


Q0 = np.array([0.3, 0.4, -0.8, 0.4])


@pytest.mark.parametrize(
    ("case", "h0", "which"),
    [
        # Friction on, joints sliding at 1-2 rad/s: outside the tanh band.
        ("sliding", 0.2 / 40, slice(None)),
        # Friction on, creeping inside the tanh band (slope c/psi up to 2000):
        # stiff. Order 2 shows once h·lambda is O(1) (lambda = max eig M⁻¹D ~ 1.2e4 1/s); at
        # practical steps (h·lambda >> 1) ROSW2 shows the stiff order reduction
        # of Rosenbrock methods (about first order, with tiny constants; see
        # docs/integrator.md). The position is checked, the velocity is
        # quasi-static.
        ("creep", 0.2 / 1280, slice(0, 4)),
    ],
)
def test_rosw2_second_order(paper, case, h0, which):
    arm = paper.plant_arm
    fa = _Fric(paper)
    G = arm.gravity(Q0)
    if case == "sliding":
        tau = G + np.array([60.0, -60.0, 55.0, -55.0])
        dq0 = np.array([1.0, -1.0, 1.0, -1.0])
    else:
        tau = G + 20.0  # below the Coulomb level c = 50 N·m
        dq0 = fa.psi * np.arctanh(20.0 / 50.0)
    T = 0.2
    ref = _radau_plant(arm, fa, Q0, dq0, tau, T)
    errs = [
        np.abs(_rosw2(arm, fa, Q0, dq0, tau, h, T) - ref)[which].max() for h in (h0, h0 / 2, h0 / 4)
    ]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.7) & (orders < 2.5)), f"errors {errs}, orders {orders}"


def test_rosw2_stiff_error_small_at_practical_step(paper):
    """At the default step (1 ms) in the stiff creep regime the error is tiny."""
    arm = paper.plant_arm
    fa = _Fric(paper)
    tau = arm.gravity(Q0) + 20.0
    dq0 = np.zeros(arm.n)
    ref = _radau_plant(arm, fa, Q0, dq0, tau, 0.2)
    err = np.abs(_rosw2(arm, fa, Q0, dq0, tau, 1e-3, 0.2) - ref)
    assert err.max() < 1e-5


# ---------------------------------------------------------------- (c) stiff stability


def test_stiff_friction_10ms_step_settles(paper):
    """One ROSW2 step per 10 ms sample settles where friction balances tau.

    The step is stiff: h·lambda ~ 120, with lambda = max eig M⁻¹D ~ 1.2e4 1/s.

    Gravity (nearly) off, a constant torque below the Coulomb level: the joints creep at
    the dq solving ``b dq + c tanh(dq / psi) = tau`` (Coriolis terms are
    O(dq²), negligible). Explicit Heun at the same step is wrong by orders of
    magnitude: the stiff friction makes it oscillate until tanh saturates.

    The gravity is the paper arm's times 1e-12 (G below 1e-10 N·m against torques of
    2-10 N·m), not zero: a zero vector is another arm structure, so another generated
    module (SymPy's work and a compile of its own, ~15 s), while this one is the paper
    arm's with friction that tests/test_sampled_loop.py steps too.
    """
    base = paper.plant_arm
    tiny = tuple(1e-12 * g for g in base.gravity_vector)
    arm = dh_arm(base.name + "-faint-gravity", list(base.dh.joints), tiny, base.dh.tool)
    assert np.abs(arm.gravity(Q0)).max() < 1e-10
    fa = _Fric(paper)
    tau = np.array([10.0, -10.0, 5.0, 2.0])
    expected = np.array(
        [
            brentq(lambda v, i=i: fa.b[i] * v + fa.c[i] * np.tanh(v / fa.psi[i]) - tau[i], -1, 1)
            for i in range(arm.n)
        ]
    )
    h, steps = 0.01, 200
    step = plant_stepper(arm, [fa.fault])
    q, dq = Q0.copy(), np.zeros(arm.n)
    peak = 0.0
    for _ in range(steps):
        q, dq, ok = step(q, dq, tau, 0.0, h)
        assert ok
        peak = max(peak, np.abs(dq).max())
    assert peak < 2 * np.abs(expected).max()
    np.testing.assert_allclose(dq, expected, rtol=1e-4)

    y = np.concatenate([Q0, np.zeros(arm.n)])
    ode = _ode(arm, fa)
    ode.tau_eff = tau
    worst = 0.0
    for _ in range(steps):
        f1 = ode(0.0, y)
        y = y + 0.5 * h * (f1 + ode(0.0, y + h * f1))
        worst = max(worst, np.abs(y[arm.n :] - expected).max())
    assert not np.isfinite(worst) or worst > 100 * np.abs(expected).max()


# ---------------------------------------------------------------- (d) onset mid-hold


@pytest.mark.parametrize("fault", [Friction, Efficiency])
def test_onset_inside_hold_interval(paper, fault):
    """An onset at 0.505 s (Ts = 0.01) splits the hold interval [0.50, 0.51) there.

    (The same as 10.005 s in the paper's timeline, without 10 s of run-up.) Only
    that fault acts, so the comparison is not blurred by the other, which is kept idle
    (onset after the end: the paper's kernel module, compiled once for the suite).
    """

    def with_onset(onset):
        faults = tuple(dataclasses.replace(f, onset=onset if isinstance(f, fault) else 99.0)
                       for f in paper.faults)  # fmt: skip
        sim = dataclasses.replace(paper.simulation, duration=0.8, substeps=SUBSTEPS)
        # an idle fault (onset after the end) is no file's: not Scenario.replace
        return dataclasses.replace(paper, simulation=sim, faults=faults)

    sc = with_onset(0.505)
    fast = simulate(sc, "smc")
    radau = simulate_radau(sc, "smc", rtol=RTOL, atol=ATOL)
    assert fast.success and radau.success
    k = 51  # the first sample after the onset, t = 0.51
    (f,) = (f for f in sc.faults if isinstance(f, fault))
    for res in (fast, radau):
        assert np.all(res.d[:k] == 0.0)  # t_k < 0.505: the fault is not acting at t_k+
        if fault is Friction:
            b, c, psi = (np.array(x) for x in (f.viscous, f.coulomb, f.psi))
            expected = b * res.dq[k] + c * np.tanh(res.dq[k] / psi)
        else:
            expected = -(np.array(f.alpha) - 1.0) * res.tau[k]
        # Equal up to rounding: NumPy's vectorized tanh and the libm tanh of the compiled
        # loop may differ in the last bit.
        np.testing.assert_allclose(res.d[k], expected, rtol=1e-14, atol=0)
    diff = np.abs(fast.q - radau.q).max(axis=1)
    assert diff[:k].max() < Q_TOL_SMOOTH
    # Switching friction on mid-step is a jump in the force; ROSW2 crosses it at
    # reduced order, so the first interval after the onset may add ~1e-4 rad.
    assert diff[k] < 2 * Q_TOL_SMOOTH
    # The split matters: the onset at 0.50 or 0.51 instead puts the state at
    # t = 0.51 much farther from Radau's than the fast path's is.
    for moved in (0.50, 0.51):
        other = simulate(with_onset(moved), "smc")
        assert np.abs(other.q[k] - radau.q[k]).max() > 10 * diff[k]
    assert diff.max() < Q_TOL_CHATTER
