"""One sampled closed loop in Python for any plant: :func:`sampled_loop` and :class:`Plant`.

The sampled-data loop of docs/integrator.md §2 (the compiled engine's, :mod:`ftcarm._loop`),
written once for the plants that run in Python: the Radau oracle
(:class:`ftcarm.oracles.radau.RadauPlant`) and MuJoCo
(:class:`ftcarm.mujoco_plant.MujocoPlant`). As Drake's simulator drives a system and
MuJoCo's ``mj_step`` a model, the loop owns time, the controller, the faults' schedule
(:class:`~ftcarm.fault_schedule.FaultSchedule`) and the logs; a plant owns its state and how
it moves over a piece of a hold interval. With ``t_k = k Ts``, ``k = 0 .. N - 1``:

    stop if (q, dq)(t_k) is not finite, |dq| > max_speed or |q - q_ref,k| > max_error
    y_k            = sensor faults(q(t_k), dq(t_k))                    FaultSchedule.sensor
    tau_k, x_k+1   = controller(t_k, y_k, ref_k, x_k)                  Controller.step
    u_k            = command faults(tau_k)                             FaultSchedule.command
    d_k            = fault forces(q, dq)(t_k) - (actuator(u_k) - tau_k)   eq. (2), at t_k+
    for each piece [a, b) of [t_k, t_k+1) split at the onsets and ends inside it:
        plant.advance(actuator(u_k) at a, a, b)      M q'' + C dq + G + fault forces = u held
    (q, dq)(t_k+1) = plant.state()

where ``actuator`` is the drive's torque limit, then the actuator faults
(:meth:`~ftcarm.fault_schedule.FaultSchedule.actuator`). The result has every field the
compiled engine's has (:func:`ftcarm.simulator.simulate`): the logs, the controller's
signals, ``fault_active`` and ``fault_names``, ``q_meas`` and ``dq_meas`` with sensor
faults, ``torque_limit``, the final state, and the status with its message (``"diverged"``
and ``"non-finite state"`` as the compiled loop says them, ``"plant failed"`` where the
plant raised :class:`PlantFailure`); logs from the failing sample on are NaN.

The compiled template stays the fast engine of the same semantics: tests/test_sampled_loop.py
holds it to this loop bit for bit, with a plant that steps the compiled ROS2 step.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from . import _loop
from .controllers import Controller
from .fault_schedule import FaultSchedule
from .feedback import Progress
from .reference import joint_reference
from .result import PLANT_FAILED, STATUS_TEXT, SimResult, sample_count

Array = NDArray[np.float64]

OK = STATUS_TEXT[_loop.OK]
DIVERGED = STATUS_TEXT[_loop.DIVERGED]
NONFINITE = STATUS_TEXT[_loop.NONFINITE]
PROGRESS_EVERY = 100  # samples between two progress updates


class PlantFailure(Exception):
    """The plant could not be advanced over a piece of a hold interval (its integrator
    failed); the message says why. The loop ends the run with status ``"plant failed"``."""


class Plant(Protocol):
    """A plant the sampled loop drives: the arm's dynamics with the fault forces and the
    payload of a :class:`~ftcarm.fault_schedule.FaultSchedule`,

        M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = u,

    integrated over each piece ``[t0, t1)`` of a hold interval with the applied torque
    ``u`` held. The loop calls :meth:`reset` once, then alternately :meth:`state` and
    :meth:`advance` over consecutive pieces; no fault starts or ends inside a piece.
    """

    @property
    def name(self) -> str:
        """What integrates it, for messages: ``"Radau"``, ``"MuJoCo 3.3.0, step <= 0.0001 s"``."""
        ...

    def reset(self, q0: Array, dq0: Array, faults: FaultSchedule) -> None:
        """Start a run at ``(q0, dq0)``, t = 0; the fault forces and the payload act as
        ``faults`` says (:meth:`~ftcarm.fault_schedule.FaultSchedule.force`, ``loaded``)."""
        ...

    def advance(self, u: Array, t0: float, t1: float) -> None:
        """Integrate from ``t0`` to ``t1`` with the applied torque ``u`` (n,) held (the
        actuator faults already applied), the faults acting at ``t0`` acting throughout;
        raise :class:`PlantFailure` where the integration fails."""
        ...

    def state(self) -> tuple[Array, Array]:
        """The true ``(q, dq)`` now, as new arrays (what the sensors read, before any
        sensor fault)."""
        ...


def sampled_loop(
    scenario: Any,
    controller: str,
    plant: Plant,
    *,
    duration: float | None = None,
    check_divergence: bool = True,
    progress: bool = False,
) -> SimResult:
    """Run ``scenario`` under its controller ``controller`` with ``plant`` integrating the
    plant arm, and log it as :func:`ftcarm.simulator.simulate` does.

    ``duration`` (s) overrides the scenario's (a fault after the new end never acts).
    ``check_divergence``: stop at the scenario's ``max_speed`` / ``max_error`` as the
    compiled loop does (a non-finite state always stops). ``progress``: show progress on
    stderr (:mod:`ftcarm.feedback`).
    """
    sc = _shortened(scenario, duration)
    if controller not in sc.controllers:
        known = ", ".join(sc.controllers)
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r} (it has {known})")
    sim = sc.simulation
    ts = sim.sample_time
    N = sample_count(sim.duration, ts)
    n = sc.arm.n
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    faults = FaultSchedule.of(sc)
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ctrl = Controller(sc.arm, sc.controllers[controller], ts, q_range=q_range, seed=sc.seed)
    names = ctrl.component.SIGNALS
    measured = ("q_meas", "dq_meas") if faults.sensed else ()
    logs = {k: np.full((N, n), np.nan) for k in ("q", "dq", "tau", "d", *measured, *names)}
    fault_active = np.zeros((N, len(faults.instances)), dtype=np.int8)
    x = ctrl.initial_state()
    plant.reset(ref.q[0].copy(), np.zeros(n), faults)
    q, dq = plant.state()
    status, message = OK, f"completed {N} samples ({plant.name})"
    with Progress(N, f"{sc.name} {controller} ({plant.name})", enabled=progress) as bar:
        for k in range(N):
            t = k * ts
            stop = _stop(q, dq, ref.q[k], sim.max_speed, sim.max_error, check_divergence)
            if stop is not None:
                status, joint = stop
                message = (f"{controller}: {status} at t = {t:.4g} s, joint {joint + 1} "
                           f"(|dq| > {sim.max_speed:g} rad/s or |q - q_ref| > "
                           f"{sim.max_error:g} rad or a non-finite value)")  # fmt: skip
                break
            active = faults.active(t)
            qm, dqm = faults.sensor(active, q, dq, k)
            tau, x, signals = ctrl.step(t, qm, dqm, (ref.q[k], ref.dq[k], ref.ddq[k]), x)
            u = faults.command(active, tau)
            f, _ = faults.force(active, q, dq)
            d = f - (faults.actuator(active, u) - tau)  # lumped uncertainty, eq. (2), at t_k+
            row = {"q": q, "dq": dq, "tau": tau, "d": d, **signals}
            if measured:
                row.update(q_meas=qm, dq_meas=dqm)
            for key, val in row.items():
                logs[key][k] = val
            fault_active[k] = active
            if k % PROGRESS_EVERY == 0:
                bar.set(k)
            if k == N - 1:
                break
            try:
                for a, b in itertools.pairwise(faults.splits(t, (k + 1) * ts)):
                    plant.advance(faults.actuator(faults.active(a), u), a, b)
            except PlantFailure as exc:
                status = PLANT_FAILED
                message = f"{controller}: {PLANT_FAILED} on [{a:.6g}, {b:.6g}] s: {exc}"
                break
            q, dq = plant.state()
        bar.set(N)
    return SimResult(
        scenario=sc.name, controller=controller, t=ref.t, q=logs["q"], dq=logs["dq"],
        q_ref=ref.q, dq_ref=ref.dq, tau=logs["tau"], d=logs["d"],
        signals={k: logs[k] for k in names}, state_final=np.asarray(x).ravel(),
        success=status == OK, message=message, phases=sc.phases(), status=status,
        fault_active=fault_active, fault_names=faults.names,
        torque_limit=None if np.all(np.isinf(faults.tau_max)) else faults.tau_max.copy(),
        q_meas=logs.get("q_meas"), dq_meas=logs.get("dq_meas"),
    )  # fmt: skip


def _shortened(scenario: Any, duration: float | None) -> Any:
    """The scenario with its duration replaced (no file's: not Scenario.replace, which
    refuses a fault after the end)."""
    if duration is None:
        return scenario
    sim = dataclasses.replace(scenario.simulation, duration=duration)
    return dataclasses.replace(scenario, simulation=sim)


def _stop(
    q: Array, dq: Array, q_ref: Array, max_speed: float, max_error: float, divergence: bool
) -> tuple[str, int] | None:
    """The status and the joint (0-based) that end a run at a sample, as the compiled loop
    checks them joint by joint (non-finite before diverged on each), or None."""
    finite = np.isfinite(q) & np.isfinite(dq)
    bad = ~finite
    if divergence:
        with np.errstate(invalid="ignore"):  # a non-finite joint is bad already
            bad |= (np.abs(dq) > max_speed) | (np.abs(q - q_ref) > max_error)
    if not bad.any():
        return None
    joint = int(np.argmax(bad))
    return (NONFINITE if not finite[joint] else DIVERGED), joint
