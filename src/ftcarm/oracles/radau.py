"""The sampled closed loop with the plant integrated by scipy's Radau, as an oracle.

``simulate_radau(scenario, controller) -> SimResult`` runs the same sampled-data
loop as :func:`ftcarm.simulator.simulate` (docs/paper.md §3.6, :mod:`ftcarm._loop`):

    tau_k       = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)      t_k = k Ts
    tau(t)      = tau_k  for t in [t_k, t_{k+1})                        (zero-order hold)
    plant       M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = actuators(t, tau(t))

with a fault acting for ``onset <= t < end`` and a hold interval that contains an
onset or end split there. Only the plant integration differs: each hold segment is
one ``solve_ivp(method="Radau")`` call at tight tolerances instead of
``substeps`` ROS2 steps. The controller is the same compiled law
(:class:`ftcarm.controllers.Controller`); the plant's right-hand side is written here
from the dynamics kernels of :mod:`ftcarm._dynamics` (``mass_matrix``,
``bias_forces``, tested against Pinocchio) for a DH arm, or a tree arm's own
:class:`~ftcarm.tree.ArmModel` methods (``mass_matrix``, ``bias_forces``,
``coriolis_matrix``: :mod:`ftcarm._rnea`, tested against Pinocchio), the fault
components' laws and NumPy, sharing no code with the loop template of :mod:`ftcarm._loop`.

The Jacobian given to Radau is exact in its velocity block,
``d(ddq)/d(dq) = -M⁻¹ (2 C + D)`` with ``D`` the fault forces' slope (for friction
``diag(b + c/psi sech²(dq/psi))``) (``∂(C(q, dq) dq)/∂dq = 2 C`` for the Christoffel-form
C), and central differences in its position block ``d(ddq)/dq``. It only steers
Radau's Newton iterations; the accuracy is set by ``rtol``/``atol``.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from .. import _loop, components
from .._dynamics import bias_forces, coriolis_matrix, mass_matrix
from ..arm import Arm
from ..controllers import Controller
from ..faults import level_values, snap_to_samples
from ..faults.payload import loaded_arm
from ..reference import joint_reference
from ..result import STATUS_TEXT, SimResult, sample_count, torque_limits
from ..tree import ArmModel

Array = np.ndarray


class Faults:
    """The scenario's fault instances, evaluated here in NumPy from each component's law
    (called as plain Python), in the compiled loop's order (kinds in registry order,
    instances of a kind in file order) and with its semantics: ``at(t)`` selects what
    acts, ``sensor`` (once per sample) is what the controller measures, ``command`` (once
    per sample) what the drive receives, ``actuator`` what the plant gets (the drive's
    limit first), ``force`` the fault forces."""

    def __init__(self, faults: Any, n: int, ts: float, tau_max: Any = None) -> None:
        from .._codegen import fault_law

        self.n = n
        self.tau_max = np.full(n, np.inf) if tau_max is None else np.asarray(tau_max, float)
        rank = {k: r for r, k in enumerate(components.FAULTS)}
        self.items = []
        for f in sorted(faults, key=lambda f: rank[f.kind]):  # stable: file order in a kind
            comp = components.fault(f.kind)
            fn = fault_law(comp)
            self.items.append((f, comp.EFFECT, getattr(fn, "py_func", fn), level_values(comp, f, n),
                               f.mask(n), snap_to_samples(f.onset, ts),
                               snap_to_samples(f.end, ts),
                               np.zeros((n, max(1, getattr(comp, "STATE", 0)))),
                               getattr(comp, "STATE", 0) > 0))  # fmt: skip
        self.events = sorted({t for it in self.items for t in it[5:7] if np.isfinite(t)})
        self.active: list[Any] = []
        self.on: list[bool] = [False] * len(self.items)

    def at(self, t: float) -> None:
        """Select the instances acting at ``t`` (onset <= t < end)."""
        self.on = [it[5] <= t < it[6] for it in self.items]
        self.active = [it for it, on in zip(self.items, self.on, strict=True) if on]

    @property
    def loaded(self) -> bool:
        """Whether a plant fault (a payload) acts: the plant is its loaded arm."""
        return any(it[1] == "plant" for it in self.active)

    def force(self, q: Array, dq: Array) -> tuple[Array, Array]:
        """The active fault forces and their slope in dq, per joint."""
        f = np.zeros(self.n)
        slope = np.zeros(self.n)
        for _, effect, fn, lv, mask, *_rest in self.active:
            if effect != "force":
                continue
            for i in np.flatnonzero(mask):
                fi, si = fn(lv[i], q[i], dq[i])
                f[i] += fi
                slope[i] += si
        return f, slope

    def _apply(self, which: str, u: Array) -> Array:
        for it, on in zip(self.items, self.on, strict=True):
            _, effect, fn, lv, mask, _on, _end, st, stateful = it
            if effect != which:
                continue
            for i in np.flatnonzero(mask):
                if stateful:
                    u[i] = fn(lv[i], u[i], on, st[i])
                elif on:
                    u[i] = fn(lv[i], u[i])
        return u

    def actuator(self, tau: Array) -> Array:
        """The applied torque for the drive's command: clipped to the actuator limits, then
        the actuator faults."""
        u = np.minimum(np.maximum(np.asarray(tau, dtype=float), -self.tau_max), self.tau_max)
        return self._apply("actuator", u)

    def command(self, tau: Array) -> Array:
        """What the drive receives for the controller's ``tau`` (once per sample)."""
        return self._apply("command", np.array(tau, dtype=float))

    def sensor(self, q: Array, dq: Array, k: int) -> tuple[Array, Array]:
        """What the controller measures at sample ``k`` (once per sample)."""
        qm, dqm = np.array(q, dtype=float), np.array(dq, dtype=float)
        for it, on in zip(self.items, self.on, strict=True):
            _, effect, fn, lv, mask, _on, _end, st, stateful = it
            if effect != "sensor":
                continue
            for i in np.flatnonzero(mask):
                if stateful:
                    qm[i], dqm[i] = fn(lv[i], qm[i], dqm[i], k, on, st[i])
                elif on:
                    qm[i], dqm[i] = fn(lv[i], qm[i], dqm[i], k)
        return qm, dqm


class PlantODE:
    """The plant with a held torque as ``fun(t, y)`` and ``jac(t, y)`` for ``solve_ivp``.

    Set ``tau_eff`` (the applied torque) and the faults' active set before each segment.
    """

    def __init__(self, arm: Arm | ArmModel, faults: Faults) -> None:
        self.n = n = arm.n
        self.faults = faults
        self.tau_eff = np.zeros(n)
        if isinstance(arm, ArmModel):  # the model's own (Pinocchio-tested) methods
            self.mass_matrix = arm.mass_matrix
            self.bias_forces = arm.bias_forces
            self.coriolis_matrix = arm.coriolis_matrix
        else:
            dh, mass, com, inertia, armature, gvec = (
                arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, arm.gvec)  # fmt: skip

            def mass_matrix_(q: Array) -> Array:
                M = np.empty((n, n))
                mass_matrix(dh, mass, com, inertia, armature, q, M)
                return M

            def bias_forces_(q: Array, dq: Array) -> Array:
                h = np.empty(n)
                bias_forces(dh, mass, com, inertia, gvec, q, dq, h)
                return h

            def coriolis_matrix_(q: Array, dq: Array) -> Array:
                C = np.empty((n, n))
                coriolis_matrix(dh, mass, com, inertia, q, dq, C)
                return C

            self.mass_matrix = mass_matrix_
            self.bias_forces = bias_forces_
            self.coriolis_matrix = coriolis_matrix_

    def __call__(self, t: float, y: Array) -> Array:
        """``y' = (dq, M(q)⁻¹ (tau_eff - C(q, dq) dq - G(q) - fault forces))``, ``y = (q, dq)``."""
        n = self.n
        q = np.ascontiguousarray(y[:n])
        dq = np.ascontiguousarray(y[n:])
        M = self.mass_matrix(q)
        h = self.bias_forces(q, dq)
        f, _ = self.faults.force(q, dq)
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
        _, slope = self.faults.force(q, dq)
        C = self.coriolis_matrix(q, dq)
        J[n:, n:] = -np.linalg.solve(self.mass_matrix(q), 2.0 * C + np.diag(slope))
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
        # shortened: a fault after the new end never acts (no file's: not Scenario.replace)
        sim = dataclasses.replace(sc.simulation, duration=duration)
        sc = dataclasses.replace(sc, simulation=sim)
    if controller not in sc.controllers:
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r}")
    sim = sc.simulation
    ts = sim.sample_time
    N = sample_count(sim.duration, ts)
    n = sc.arm.n
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    faults = Faults(sc.faults, n, ts, torque_limits(sc))
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ctrl = Controller(sc.arm, sc.controllers[controller], ts, q_range=q_range, seed=sc.seed)
    ode = PlantODE(sc.plant_arm, faults)
    heavy = loaded_arm(sc.plant_arm, sc.faults)
    loaded = ode if heavy is None else PlantODE(heavy, faults)
    names = ctrl.component.SIGNALS
    logs = {k: np.full((N, n), np.nan) for k in ("q", "dq", "tau", "d", *names)}
    x = ctrl.initial_state()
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
        faults.at(t)
        qm, dqm = faults.sensor(q, dq, k)
        tau, x, info = ctrl.step(t, qm, dqm, (ref.q[k], ref.dq[k], ref.ddq[k]), x)
        u = faults.command(tau)
        # Lumped uncertainty, eq. (2), at t_k+: d = fault forces - (applied - commanded).
        f, _ = faults.force(q, dq)
        d = f - (faults.actuator(u) - tau)
        for key, val in (("q", q), ("dq", dq), ("tau", tau), ("d", d), *info.items()):
            logs[key][k] = val
        if k == N - 1:
            break
        # Hold tau over [t_k, t_{k+1}), split at any fault onset or end inside it.
        t_end = (k + 1) * ts
        cuts = sorted({t, t_end} | {x_ for x_ in faults.events if t < x_ < t_end})
        y = np.concatenate([q, dq])
        for a, b in itertools.pairwise(cuts):
            faults.at(a)
            plant = loaded if faults.loaded else ode
            plant.tau_eff = faults.actuator(u)
            sol = solve_ivp(plant, (a, b), y, method="Radau", rtol=rtol, atol=atol,
                            jac=plant.jacobian)  # fmt: skip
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
        q=logs["q"], dq=logs["dq"], tau=logs["tau"], d=logs["d"],
        signals={k: logs[k] for k in names}, state_final=np.asarray(x).ravel(), success=ok,
        message=f"completed {N} samples (Radau)" if ok else f"{controller}: {failure}",
        phases=sc.phases(),
    )  # fmt: skip
