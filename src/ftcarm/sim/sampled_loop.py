"""One sampled closed loop in Python for any plant: :func:`sampled_loop` and :class:`Plant`.

The sampled-data loop of docs/integrator.md §2 (the compiled engine's,
:mod:`ftcarm.codegen.integrators`), written once for the plants that run in Python: the Radau oracle
(:class:`ftcarm.oracles.radau.RadauPlant`) and MuJoCo
(:class:`ftcarm.sim.mujoco_plant.MujocoPlant`). As Drake's simulator drives a system and
MuJoCo's ``mj_step`` a model, the loop owns time, the controller, the faults' schedule
(:class:`FaultSchedule`) and the logs; a plant owns its state and how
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
(:meth:`FaultSchedule.actuator`). The result has every field the
compiled engine's has (:func:`ftcarm.sim.simulator.simulate`): the logs, the controller's
signals, ``fault_active`` and ``fault_names``, ``q_meas`` and ``dq_meas`` with sensor
faults, ``torque_limit``, the final state, and the status with its message (``"diverged"``
and ``"non-finite state"`` as the compiled loop says them, ``"plant failed"`` where the
plant raised :class:`PlantFailure`); logs from the failing sample on are NaN.

The compiled template stays the fast engine of the same semantics: tests/test_sampled_loop.py
holds it to this loop, with a plant that steps the compiled ROSW2 step: equal bit for bit
(the logged d to 1e-14 N·m: NumPy's tanh in the friction law is not the kernel's).

The fault schedule (:class:`FaultSchedule`) is the compiled loop's fault semantics
(docs/faults.md), evaluated in NumPy from each fault component's law (its compiled law's
plain-Python function, ``py_func``), written once for every Python-side plant:

- an instance acts for ``onset <= t < end`` (:meth:`FaultSchedule.active`); an onset or end
  within 1e-9 Ts of a sample is put on it (:func:`ftcarm.components.faults.snap_to_samples`);
- the instances apply in registry order of their kinds, those of a kind in file order
  (:func:`ftcarm.components.faults.instance_names`, the order ``fault_active`` logs them in);
- sensor faults, once per sample: what the controller measures (``sensor``);
- command faults, once per sample: what the drive receives for the controller's torque
  (``command``);
- the drive's torque limit, then the actuator faults, at the sample and at every piece of
  the hold interval: what the plant gets (``actuator``);
- force faults: generalized forces in the plant, summed, with their slope in q̇ (``force``);
- a plant fault (a payload): the plant integrates its loaded arm while it acts (``loaded``);
- a hold interval that contains an onset or an end is split there (``splits``).

A stateless kind's law runs only while an instance acts; a kind with memory (``STATE > 0``
floats per joint) runs at every call on its joints, told whether it acts, so that it keeps
its memory. A timed kind (``FaultSpec.timed``) also gets the instance's age ``t - onset``
after its inputs (``t``: the time the method is called for). The memory is the schedule's
(``FaultSchedule.memory``), apart from the instances (:class:`FaultInstance`), which never
change; ``reset`` clears it for a new run.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, components
from ftcarm.codegen import integrators
from ftcarm.components.faults import instance_names, kinds_present, level_values, snap_to_samples
from ftcarm.components.reference import joint_reference
from ftcarm.feedback import Progress
from ftcarm.sim.controller import Controller, OwnController, PythonController
from ftcarm.sim.result import PLANT_FAILED, STATUS_TEXT, SimResult, sample_count, torque_limits

Array = NDArray[np.float64]
Active = tuple[bool, ...]
"""Which instances act, one flag per instance of :attr:`FaultSchedule.instances`."""

OK = STATUS_TEXT[integrators.OK]
DIVERGED = STATUS_TEXT[integrators.DIVERGED]
NONFINITE = STATUS_TEXT[integrators.NONFINITE]
PROGRESS_EVERY = 100  # samples between two progress updates


@dataclass(frozen=True, eq=False)
class FaultInstance:
    """One fault instance as the loop applies it."""

    params: Any  # the scenario's fault (a FaultParams)
    name: str  # "kind.i", as fault_names logs it
    effect: str  # "force", "actuator", "command", "sensor" or "plant"
    law: Callable[..., Any] | None  # the component's law as plain Python; None for "plant"
    levels: Array  # (n, K): the kind's LEVELS per joint
    mask: Array  # (n,) bool: the joints it acts on
    onset: float  # s, snapped to the samples
    end: float  # s, snapped to the samples (inf: never ends)
    state: int  # floats of memory per joint (0: stateless)
    timed: bool  # its law takes the age t - onset after its inputs

    def acts_at(self, t: float) -> bool:
        """``onset <= t < end``."""
        return self.onset <= t < self.end


class FaultSchedule:
    """The fault instances of one run (``faults``, on ``n`` joints, sample time ``ts``) with
    the drive's torque limits ``tau_max`` (n,) (None: none), and their memory.

    Methods that apply faults take ``active`` (:meth:`active` at the time in question; the
    time itself, ``t``, for the timed kinds) and return new arrays; ``sensor``, ``command``
    and ``actuator`` update the memory of the kinds that have one, so the loop calls them
    in the compiled loop's order: per sample ``sensor``, ``command``, ``actuator``, then
    ``actuator`` once per piece of the hold.
    """

    def __init__(self, faults: Sequence[Any], n: int, ts: float, tau_max: Any = None) -> None:
        self.n = n
        self.tau_max = np.full(n, np.inf) if tau_max is None else np.asarray(tau_max, float)
        names = instance_names(faults)
        ordered = [f for kind in kinds_present(faults) for f in faults if f.kind == kind]
        pairs = zip(ordered, names, strict=True)
        self.instances = tuple(_instance(f, name, n, ts) for f, name in pairs)
        self.names: tuple[str, ...] = names
        self.events = tuple(sorted({t for i in self.instances for t in (i.onset, i.end)
                                    if np.isfinite(t)}))  # fmt: skip
        self.sensed = any(i.effect == "sensor" for i in self.instances)
        self._forces = [g for g, i in enumerate(self.instances) if i.effect == "force"]
        self.memory = [np.zeros((n, max(1, i.state))) for i in self.instances]
        self.joints_at_once = True  # force laws over all joints in one call, until one fails

    @classmethod
    def of(cls, scenario: Any) -> FaultSchedule:
        """The schedule of a :class:`~ftcarm.config.scenario.Scenario`: its faults, nominal arm's
        joint count, sample time and actuator torque limits."""
        return cls(scenario.faults, scenario.arm.n, scenario.simulation.sample_time,
                   torque_limits(scenario))  # fmt: skip

    def reset(self) -> None:
        """Clear every instance's memory (a new run)."""
        for m in self.memory:
            m[:] = 0.0

    def active(self, t: float) -> Active:
        """Which instances act at ``t`` (``onset <= t < end``)."""
        return tuple(i.acts_at(t) for i in self.instances)

    def splits(self, t0: float, t1: float) -> list[float]:
        """``[t0, (every onset and end inside (t0, t1)), t1]``: the pieces of a hold interval
        between which no fault starts or ends."""
        return sorted({t0, t1} | {e for e in self.events if t0 < e < t1})

    def loaded(self, active: Active) -> bool:
        """Whether a plant fault (a payload) acts: the plant is then its loaded arm."""
        return any(on and i.effect == "plant" for i, on in zip(self.instances, active,
                                                                strict=True))  # fmt: skip

    def forced(self, active: Active) -> bool:
        """Whether a force fault acts."""
        return any(active[g] for g in self._forces)

    def force(self, active: Active, q: Array, dq: Array) -> tuple[Array, Array]:
        """The acting fault forces on every joint at ``(q, dq)`` and their slope in dq.

        A law is called over all joints at once where it is written in NumPy ufuncs
        (friction's is), joint by joint otherwise (:attr:`joints_at_once` turns off when
        a law fails on arrays); the forces of the instances add, in order."""
        f = np.zeros(self.n)
        slope = np.zeros(self.n)
        if self.joints_at_once:
            try:
                for g in self._forces:
                    inst = self.instances[g]
                    if active[g]:
                        fi, si = inst.law(*inst.levels.T, q, dq)
                        if np.shape(fi) not in ((), (self.n,)):
                            raise ValueError("a law for one joint at a time")
                        f += np.where(inst.mask, fi, 0.0)
                        slope += np.where(inst.mask, si, 0.0)
                return f, slope
            except (TypeError, ValueError, IndexError):  # a law for one joint at a time
                self.joints_at_once = False
                f[:] = 0.0
                slope[:] = 0.0
        for g in self._forces:
            inst = self.instances[g]
            if active[g]:
                for r in np.flatnonzero(inst.mask):
                    fr, sr = inst.law(*inst.levels[r], q[r], dq[r])
                    f[r] += fr
                    slope[r] += sr
        return f, slope

    def sensor(self, active: Active, q: Array, dq: Array, k: int, t: float) -> tuple[Array, Array]:
        """What the controller measures at sample ``k`` (time ``t``) of the true ``(q, dq)``
        (once per sample)."""
        qm, dqm = np.array(q, dtype=float), np.array(dq, dtype=float)
        for inst, on, st in self._of("sensor", active):
            for r in np.flatnonzero(inst.mask):
                if inst.state or on:
                    qm[r], dqm[r] = inst.law(*inst.levels[r], qm[r], dqm[r], k,
                                             *_extra(inst, t, on, st[r]))  # fmt: skip
        return qm, dqm

    def command(self, active: Active, tau: Array, t: float) -> Array:
        """What the drive receives at ``t`` for the controller's ``tau`` (once per sample)."""
        return self._apply("command", active, np.array(tau, dtype=float), t)

    def actuator(self, active: Active, u: Array, t: float) -> Array:
        """The torque the plant gets at ``t`` for the drive's command ``u``: clipped to the
        torque limits, then the actuator faults."""
        u = np.minimum(np.maximum(np.asarray(u, dtype=float), -self.tau_max), self.tau_max)
        return self._apply("actuator", active, u, t)

    def _of(self, effect: str, active: Active) -> list[tuple[FaultInstance, bool, Array]]:
        return [(i, on, m) for i, on, m in zip(self.instances, active, self.memory, strict=True)
                if i.effect == effect]  # fmt: skip

    def _apply(self, effect: str, active: Active, u: Array, t: float) -> Array:
        for inst, on, st in self._of(effect, active):
            for r in np.flatnonzero(inst.mask):
                if inst.state or on:
                    u[r] = inst.law(*inst.levels[r], u[r], *_extra(inst, t, on, st[r]))
        return u


def _extra(inst: FaultInstance, t: float, on: bool, st: Array) -> tuple[Any, ...]:
    """The arguments of ``inst``'s law after its inputs: its age ``t - onset`` if it is
    timed, then ``active`` and its memory if it has one."""
    age = (t - inst.onset,) if inst.timed else ()
    return (*age, on, st) if inst.state else age


class PlantFailure(Exception):
    """The plant could not be advanced over a piece of a hold interval (its integrator
    failed); the message says why. The loop ends the run with status ``"plant failed"``."""


class Plant(Protocol):
    """A plant the sampled loop drives: the arm's dynamics with the fault forces and the
    payload of a :class:`FaultSchedule`,

        M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = u,

    integrated over each piece ``[t0, t1)`` of a hold interval with the applied torque
    ``u`` held. The loop calls :meth:`reset` once, then at each sample :meth:`state`, and
    :meth:`advance` over the consecutive pieces of the hold interval; no fault starts or ends
    inside a piece.
    """

    @property
    def name(self) -> str:
        """What integrates it, for messages: ``"Radau"``, ``"MuJoCo 4.2.0, step <= 0.0001 s"``."""
        ...

    def reset(self, q0: Array, dq0: Array, faults: FaultSchedule) -> None:
        """Start a run at ``(q0, dq0)``, t = 0; the fault forces and the payload act as
        ``faults`` says (:meth:`FaultSchedule.force`, ``loaded``)."""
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
    controller: str | PythonController,
    plant: Plant,
    *,
    duration: float | None = None,
    check_divergence: bool = True,
    progress: bool = False,
) -> SimResult:
    """Run ``scenario`` under its controller ``controller`` with ``plant`` integrating the
    plant arm, and log it as :func:`ftcarm.sim.simulator.simulate` does. ``controller``
    may also be a controller of the user's own (:class:`ftcarm.sim.controller.PythonController`):
    its run has no signals (``d_hat``, ``s``) and is named by its ``name``.

    ``duration`` (s) overrides the scenario's (a fault after the new end never acts).
    ``check_divergence``: stop at the scenario's ``max_speed`` / ``max_error`` as the
    compiled loop does (a non-finite state always stops). ``progress``: show progress on
    stderr (:mod:`ftcarm.feedback`).
    """
    sc = shortened(scenario, duration)
    sim = sc.simulation
    ts = sim.sample_time
    N = sample_count(sim.duration, ts)
    n = sc.arm.n
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    faults = FaultSchedule.of(sc)
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ctrl: Controller | OwnController
    if isinstance(controller, str):
        ctrl = Controller(sc.arm, sc.controller_params(controller), ts, q_range=q_range,
                          seed=sc.seed, fault_kinds=kinds_present(sc.faults),
                          integrator=sim.integrator)  # fmt: skip
        label = controller
    else:  # one of the user's own (PythonController)
        ctrl = OwnController(controller, n)
        label = ctrl.name
    names = ctrl.signal_names
    measured = ("q_meas", "dq_meas") if faults.sensed else ()
    logs = {k: np.full((N, n), np.nan) for k in ("q", "dq", "tau", "d", *measured, *names)}
    fault_active = np.zeros((N, len(faults.instances)), dtype=np.int8)
    x = ctrl.initial_state()
    plant.reset(*sc.initial.state(ref.q[0], n), faults)
    q, dq = plant.state()
    status, message = OK, f"completed {N} samples ({plant.name})"
    with Progress(N, f"{sc.name} {label} ({plant.name})", enabled=progress) as bar:
        for k in range(N):
            t = k * ts
            stop = _stop(q, dq, ref.q[k], sim.max_speed, sim.max_error, check_divergence)
            if stop is not None:
                status, joint = stop
                message = (f"{label}: {status} at t = {t:.4g} s, joint {joint + 1} "
                           f"(|dq| > {sim.max_speed:g} rad/s or |q - q_ref| > "
                           f"{sim.max_error:g} rad or a non-finite value)")  # fmt: skip
                break
            active = faults.active(t)
            qm, dqm = faults.sensor(active, q, dq, k, t)
            tau, x, signals = ctrl.step(t, qm, dqm, (ref.q[k], ref.dq[k], ref.ddq[k]), x)
            u = faults.command(active, tau, t)
            f, _ = faults.force(active, q, dq)
            d = f - (faults.actuator(active, u, t) - tau)  # lumped uncertainty, eq. (2), at t_k+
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
                    plant.advance(faults.actuator(faults.active(a), u, a), a, b)
            except PlantFailure as exc:
                status = PLANT_FAILED
                message = f"{label}: {PLANT_FAILED} on [{a:.6g}, {b:.6g}] s: {exc}"
                break
            q, dq = plant.state()
        bar.set(N)
    return SimResult(
        scenario=sc.name, controller=label, t=ref.t, q=logs["q"], dq=logs["dq"],
        q_ref=ref.q, dq_ref=ref.dq, tau=logs["tau"], d=logs["d"],
        signals={k: logs[k] for k in names}, state_final=final_state(x),
        success=status == OK, message=message, phases=sc.phases(), status=status,
        fault_active=fault_active, fault_names=faults.names,
        torque_limit=None if np.all(np.isinf(faults.tau_max)) else faults.tau_max.copy(),
        q_meas=logs.get("q_meas"), dq_meas=logs.get("dq_meas"),
    )  # fmt: skip


def final_state(x: Any) -> Array:
    """A controller's last state as floats (a user's controller may keep anything else:
    then empty)."""
    if x is None:
        return np.zeros(0)
    try:
        return np.asarray(x, dtype=float).ravel()
    except (TypeError, ValueError):
        return np.zeros(0)


def shortened(scenario: Any, duration: float | None) -> Any:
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


def _instance(f: Any, name: str, n: int, ts: float) -> FaultInstance:
    comp = components.fault(f.kind)
    law = codegen.fault_law(comp)
    return FaultInstance(
        params=f, name=name, effect=comp.SPEC.effect, law=getattr(law, "py_func", law),
        levels=level_values(comp, f, n), mask=f.mask(n), onset=snap_to_samples(f.onset, ts),
        end=snap_to_samples(f.end, ts), state=comp.SPEC.state, timed=comp.SPEC.timed,
    )  # fmt: skip
