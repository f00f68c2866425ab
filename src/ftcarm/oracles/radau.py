"""The plant integrated by scipy's Radau, as an oracle: :class:`RadauPlant`, a plant of the
sampled loop (:func:`ftcarm.sim.sampled_loop.sampled_loop`).

``simulate_radau(scenario, controller) -> SimResult`` runs the one Python sampled loop,
the same sampled-data semantics as :func:`ftcarm.sim.simulator.simulate` (docs/integrator.md §2,
:mod:`ftcarm.codegen.integrators`):

    tau_k       = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)      t_k = k Ts
    tau(t)      = tau_k  for t in [t_k, t_{k+1})                        (zero-order hold)
    plant       M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = actuators(t, tau(t))

with a fault acting for ``onset <= t < end`` and a hold interval that contains an
onset or end split there (:class:`~ftcarm.sim.sampled_loop.FaultSchedule`). Only the plant
integration differs: each piece of a hold interval is one ``solve_ivp(method="Radau")``
call at tight tolerances instead of ``substeps`` ROSW2 steps. The controller is the same
compiled law (:class:`ftcarm.sim.controller.Controller`); the plant's right-hand side is
written here from the arm's own :class:`~ftcarm.model.tree.ArmModel` methods (``mass_matrix``,
``bias_forces``, ``coriolis_matrix``, tested against Pinocchio), the fault
components' laws and NumPy, sharing no code with the loop template of
:mod:`ftcarm.codegen.integrators`. A failed Radau call ends the run with status ``"plant failed"``.

The Jacobian given to Radau is exact in its velocity block,
``d(ddq)/d(dq) = -M⁻¹ (2 C + D)`` with ``D`` the fault forces' slope (for friction
``diag(b + c/psi sech²(dq/psi))``) (``∂(C(q, dq) dq)/∂dq = 2 C`` for the Christoffel-form
C), and central differences in its position block ``d(ddq)/dq``. It only steers
Radau's Newton iterations; the accuracy is set by ``rtol``/``atol``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ftcarm.components.faults.payload import loaded_arm
from ftcarm.model.tree import ArmModel
from ftcarm.sim.result import SimResult
from ftcarm.sim.sampled_loop import FaultSchedule, PlantFailure, sampled_loop

Array = np.ndarray


class PlantODE:
    """The plant with a held torque as ``fun(t, y)`` and ``jac(t, y)`` for ``solve_ivp``.

    Set ``tau_eff`` (the applied torque) and ``active`` (the fault instances acting,
    :meth:`FaultSchedule.active`; at ``t`` to begin with) before each piece.
    """

    def __init__(self, arm: ArmModel, faults: FaultSchedule, t: float = 0.0) -> None:
        self.n = n = arm.n
        self.faults = faults
        self.active = faults.active(t)
        self.tau_eff = np.zeros(n)
        self.mass_matrix = arm.mass_matrix  # the model's own (Pinocchio-tested) methods
        self.bias_forces = arm.bias_forces
        self.coriolis_matrix = arm.coriolis_matrix

    def __call__(self, t: float, y: Array) -> Array:
        """``y' = (dq, M(q)⁻¹ (tau_eff - C(q, dq) dq - G(q) - fault forces))``, ``y = (q, dq)``."""
        n = self.n
        q = np.ascontiguousarray(y[:n])
        dq = np.ascontiguousarray(y[n:])
        M = self.mass_matrix(q)
        h = self.bias_forces(q, dq)
        f, _ = self.faults.force(self.active, q, dq)
        out = np.empty(2 * n)
        out[:n] = dq
        out[n:] = np.linalg.solve(M, self.tau_eff - h - f)
        return out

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
        q = np.ascontiguousarray(y[:n])
        dq = np.ascontiguousarray(y[n:])
        _, slope = self.faults.force(self.active, q, dq)
        C = self.coriolis_matrix(q, dq)
        J[n:, n:] = -np.linalg.solve(self.mass_matrix(q), 2.0 * C + np.diag(slope))
        return J


class RadauPlant:
    """The plant for :func:`~ftcarm.sim.sampled_loop.sampled_loop`: ``arm`` (a payload's
    ``loaded`` arm while one acts) integrated over each piece of a hold interval by one
    ``solve_ivp(method="Radau", rtol, atol)`` call with the exact-velocity Jacobian of
    :class:`PlantODE`."""

    name = "Radau"

    def __init__(self, arm: ArmModel, loaded: ArmModel | None = None,
                 rtol: float = 1e-9, atol: float = 1e-11) -> None:  # fmt: skip
        self.arm = arm
        self.loaded_arm = loaded
        self.rtol = rtol
        self.atol = atol
        self.faults = FaultSchedule((), arm.n, 1.0)
        self.odes = (PlantODE(arm, self.faults),) * 2
        self.y = np.zeros(2 * arm.n)

    def reset(self, q0: Array, dq0: Array, faults: FaultSchedule) -> None:
        self.faults = faults
        ode = PlantODE(self.arm, faults)
        self.odes = (ode, ode if self.loaded_arm is None else PlantODE(self.loaded_arm, faults))
        self.y = np.concatenate([q0, dq0])

    def advance(self, u: Array, t0: float, t1: float) -> None:
        active = self.faults.active(t0)
        ode = self.odes[self.faults.loaded(active)]
        ode.active = active
        ode.tau_eff = u
        sol = solve_ivp(ode, (t0, t1), self.y, method="Radau", rtol=self.rtol, atol=self.atol,
                        jac=ode.jacobian)  # fmt: skip
        if not sol.success:
            raise PlantFailure(f"Radau: {sol.message}")
        self.y = sol.y[:, -1]

    def state(self) -> tuple[Array, Array]:
        n = self.arm.n
        return self.y[:n].copy(), self.y[n:].copy()


def simulate_radau(
    scenario: Any,
    controller: str = "smc_rbf",
    rtol: float = 1e-9,
    atol: float = 1e-11,
    duration: float | None = None,
    check_divergence: bool = True,
) -> SimResult:
    """Run ``scenario`` under ``controller`` with the plant integrated by Radau
    (:class:`RadauPlant` in :func:`~ftcarm.sim.sampled_loop.sampled_loop`).

    ``duration`` (s) overrides the scenario's. ``check_divergence`` applies the
    scenario's ``max_speed`` / ``max_error`` stop, as the fast path does.
    """
    plant = RadauPlant(scenario.plant_arm, loaded_arm(scenario.plant_arm, scenario.faults),
                       rtol, atol)  # fmt: skip
    return sampled_loop(scenario, controller, plant, duration=duration,
                        check_divergence=check_divergence)  # fmt: skip
