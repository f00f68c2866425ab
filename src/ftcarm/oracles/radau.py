"""The sampled closed loop with the plant integrated by scipy's Radau, as an oracle.

``simulate_radau(scenario, controller) -> SimResult`` runs the same sampled-data
loop as :func:`ftcarm.simulator.simulate` (docs/paper.md §3.6, :mod:`ftcarm._loop`):

    tau_k       = controller(t_k, q(t_k), dq(t_k), ref_k, W_k)      t_k = k Ts
    tau(t)      = tau_k  for t in [t_k, t_{k+1})                    (zero-order hold)
    plant       M(q) q'' + C(q, dq) dq + G(q) + tau_fric(t, dq) = alpha(t) tau(t)

with a fault acting for ``t >= onset`` and a hold interval that contains an
onset split there. Only the plant integration differs: each hold segment is
one ``solve_ivp(method="Radau")`` call at tight tolerances instead of
``substeps`` ROS2 steps. The controller is the same kernel
(:class:`ftcarm.controllers.SlidingModeController` calls
:func:`ftcarm._loop.smc_rbf_step`); the plant's right-hand side is written here
from the dynamics kernels of :mod:`ftcarm._dynamics` (``mass_matrix``,
``bias_forces``, tested against Pinocchio) and NumPy, sharing no code with
``_loop.plant_step``.

The Jacobian given to Radau is exact in its velocity block,
``d(ddq)/d(dq) = -M⁻¹ (2 C + D)`` with ``D = diag(b + c/psi sech²(dq/psi))``
the stiff friction slope (``∂(C(q, dq) dq)/∂dq = 2 C`` for the Christoffel-form
C), and central differences in its position block ``d(ddq)/dq``. It only steers
Radau's Newton iterations; the accuracy is set by ``rtol``/``atol``.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from .. import _loop
from .._dynamics import bias_forces, coriolis_matrix, mass_matrix
from ..arm import Arm
from ..controllers import SlidingModeController
from ..faults import fault_arrays
from ..reference import joint_reference
from ..simulator import STATUS_TEXT, SimResult, sample_count, snap_to_samples

Array = np.ndarray


@njit(cache=True)
def plant_rhs(dh, mass, com, inertia, armature, gvec, b, c, psi, friction_on, tau_eff, y):
    """``y' = (dq, M(q)⁻¹ (tau_eff - C(q, dq) dq - G(q) - tau_fric(dq)))``, ``y = (q, dq)``.

    ``tau_fric = b dq + c tanh(dq / psi)`` (eq. 5) when ``friction_on``, else 0.
    """
    n = dh.shape[0]
    q = y[:n].copy()
    dq = y[n:].copy()
    M = np.empty((n, n))
    h = np.empty(n)
    mass_matrix(dh, mass, com, inertia, armature, q, M)
    bias_forces(dh, mass, com, inertia, gvec, q, dq, h)
    F = tau_eff - h
    if friction_on:
        F -= b * dq + c * np.tanh(dq / psi)
    out = np.empty(2 * n)
    out[:n] = dq
    out[n:] = np.linalg.solve(M, F)
    return out


class PlantODE:
    """The plant with a held torque as ``fun(t, y)`` and ``jac(t, y)`` for ``solve_ivp``.

    Set ``tau_eff`` (= alpha tau) and ``friction_on`` before each hold segment.
    """

    def __init__(self, arm: Arm, b: Array, c: Array, psi: Array) -> None:
        self.n = n = arm.n
        self.arm_arrays = (arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, arm.gvec)
        self.b, self.c, self.psi = b, c, psi
        self.tau_eff = np.zeros(n)
        self.friction_on = False
        self._M = np.empty((n, n))
        self._C = np.empty((n, n))

    def __call__(self, t: float, y: Array) -> Array:
        return plant_rhs(
            *self.arm_arrays, self.b, self.c, self.psi, self.friction_on, self.tau_eff, y
        )

    def jacobian(self, t: float, y: Array) -> Array:
        n = self.n
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        for j in range(n):  # d(ddq)/dq by central differences
            step = 1e-6 * max(1.0, abs(y[j]))
            yp, ym = y.copy(), y.copy()
            yp[j] += step
            ym[j] -= step
            J[n:, j] = (self(t, yp)[n:] - self(t, ym)[n:]) / (2.0 * step)
        # d(ddq)/d(dq) = -M⁻¹ (2 C + D), exact
        dh, mass, com, inertia, armature, _ = self.arm_arrays
        q = np.ascontiguousarray(y[:n])
        dq = np.ascontiguousarray(y[n:])
        mass_matrix(dh, mass, com, inertia, armature, q, self._M)
        coriolis_matrix(dh, mass, com, inertia, q, dq, self._C)
        slope = np.zeros(n)
        if self.friction_on:
            th = np.tanh(dq / self.psi)
            slope = self.b + self.c / self.psi * (1.0 - th * th)
        J[n:, n:] = -np.linalg.solve(self._M, 2.0 * self._C + np.diag(slope))
        return J


def simulate_radau(
    scenario: Any,
    controller: str = "smc_rbf",
    rtol: float = 1e-9,
    atol: float = 1e-11,
    duration: float | None = None,
    check_divergence: bool = True,
) -> SimResult:
    """Run ``scenario`` under ``controller`` with the plant integrated by Radau.

    ``duration`` (s) overrides the scenario's. ``check_divergence`` applies the
    scenario's ``max_speed`` / ``max_error`` stop, as the fast path does.
    """
    sc = scenario
    if duration is not None:
        sc = sc.replace(simulation=dataclasses.replace(sc.simulation, duration=duration))
    if controller not in sc.controllers:
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r}")
    sim = sc.simulation
    ts = sim.sample_time
    N = sample_count(sim.duration, ts)
    n = sc.arm.n
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    fa = fault_arrays(sc.faults, n)
    fric_onset = snap_to_samples(fa.fric_onset, ts)
    eff_onset = snap_to_samples(fa.eff_onset, ts)
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ctrl = SlidingModeController(
        sc.arm, sc.controllers[controller], ts, q_range=q_range, seed=sc.seed
    )
    ode = PlantODE(sc.plant_arm, fa.b, fa.c, fa.psi)

    logs = {k: np.full((N, n), np.nan) for k in ("q", "dq", "tau", "d", "d_hat", "s")}
    W = ctrl.initial_state()
    q = ref.q[0].copy()
    dq = np.zeros(n)
    failure = ""
    for k in range(N):
        t = k * ts
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            failure = f"{STATUS_TEXT[_loop.NONFINITE]} at t = {t:.4g} s"
            break
        if check_divergence and (
            np.any(np.abs(dq) > sim.max_speed) or np.any(np.abs(q - ref.q[k]) > sim.max_error)
        ):
            failure = f"{STATUS_TEXT[_loop.DIVERGED]} at t = {t:.4g} s"
            break
        tau, W, info = ctrl.step(t, q, dq, (ref.q[k], ref.dq[k], ref.ddq[k]), W)
        # Lumped uncertainty, eq. (2), at t_k+: d = tau_fric(dq) - (alpha - 1) tau.
        d = np.zeros(n)
        if t >= fric_onset:
            d += fa.b * dq + fa.c * np.tanh(dq / fa.psi)
        if t >= eff_onset:
            d -= (fa.alpha - 1.0) * tau
        for key, val in (("q", q), ("dq", dq), ("tau", tau), ("d", d)):
            logs[key][k] = val
        logs["d_hat"][k] = info["d_hat"]
        logs["s"][k] = info["s"]
        if k == N - 1:
            break
        # Hold tau over [t_k, t_{k+1}), split at any fault onset inside it.
        t_end = (k + 1) * ts
        cuts = sorted({t, t_end} | {x for x in (fric_onset, eff_onset) if t < x < t_end})
        y = np.concatenate([q, dq])
        for a, b in itertools.pairwise(cuts):
            ode.friction_on = a >= fric_onset
            ode.tau_eff = fa.alpha * tau if a >= eff_onset else tau.copy()
            sol = solve_ivp(ode, (a, b), y, method="Radau", rtol=rtol, atol=atol, jac=ode.jacobian)
            if not sol.success:
                failure = f"Radau failed on [{a:.6g}, {b:.6g}] s: {sol.message}"
                break
            y = sol.y[:, -1]
        if failure:
            break
        q = y[:n].copy()
        dq = y[n:].copy()

    ok = not failure
    return SimResult(
        scenario=sc.name, controller=controller, t=ref.t, q_ref=ref.q, dq_ref=ref.dq,
        W_final=W, success=ok,
        message=f"completed {N} samples (Radau)" if ok else f"{controller}: {failure}",
        phases=sc.phases(), **logs,
    )  # fmt: skip
