"""A run's fault instances on its time line: :class:`FaultSchedule`, for the Python
sampled loop (:func:`ftcarm.sampled_loop.sampled_loop`) and its plants.

The compiled loop's semantics (:mod:`ftcarm._loop`, docs/integrator.md §2, docs/faults.md),
evaluated in NumPy from each fault component's law (its compiled law's plain-Python
function, ``py_func``), written once for every Python-side plant:

- an instance acts for ``onset <= t < end`` (:meth:`FaultSchedule.active`); an onset or end
  within 1e-9 Ts of a sample is put on it (:func:`ftcarm.faults.snap_to_samples`);
- the instances apply in registry order of their kinds, those of a kind in file order
  (:func:`ftcarm.faults.instance_names`, the order ``fault_active`` logs them in);
- sensor faults, once per sample: what the controller measures (:meth:`~FaultSchedule.sensor`);
- command faults, once per sample: what the drive receives for the controller's torque
  (:meth:`~FaultSchedule.command`);
- the drive's torque limit, then the actuator faults, at the sample and at every piece of
  the hold interval: what the plant gets (:meth:`~FaultSchedule.actuator`);
- force faults: generalized forces in the plant, summed, with their slope in q̇
  (:meth:`~FaultSchedule.force`);
- a plant fault (a payload): the plant integrates its loaded arm while it acts
  (:meth:`~FaultSchedule.loaded`);
- a hold interval that contains an onset or an end is split there
  (:meth:`~FaultSchedule.splits`).

A stateless kind's law runs only while an instance acts; a kind with memory (``STATE > 0``
floats per joint) runs at every call on its joints, told whether it acts, so that it keeps
its memory. The memory is the schedule's (:attr:`FaultSchedule.memory`), apart from the
instances, which never change; :meth:`FaultSchedule.reset` clears it for a new run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _codegen, components
from .faults import instance_names, kinds_present, level_values, snap_to_samples
from .result import torque_limits

Array = NDArray[np.float64]
Active = tuple[bool, ...]
"""Which instances act, one flag per instance of :attr:`FaultSchedule.instances`."""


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

    def acts_at(self, t: float) -> bool:
        """``onset <= t < end``."""
        return self.onset <= t < self.end


class FaultSchedule:
    """The fault instances of one run (``faults``, on ``n`` joints, sample time ``ts``) with
    the drive's torque limits ``tau_max`` (n,) (None: none), and their memory.

    Methods that apply faults take ``active`` (:meth:`active` at the time in question) and
    return new arrays; ``sensor``, ``command`` and ``actuator`` update the memory of the
    kinds that have one, so the loop calls them in the compiled loop's order: per sample
    ``sensor``, ``command``, ``actuator``, then ``actuator`` once per piece of the hold.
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
        """The schedule of a :class:`~ftcarm.scenario.Scenario`: its faults, nominal arm's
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
                        fi, si = inst.law(inst.levels.T, q, dq)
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
                    fr, sr = inst.law(inst.levels[r], q[r], dq[r])
                    f[r] += fr
                    slope[r] += sr
        return f, slope

    def sensor(self, active: Active, q: Array, dq: Array, k: int) -> tuple[Array, Array]:
        """What the controller measures at sample ``k`` of the true ``(q, dq)`` (once per
        sample)."""
        qm, dqm = np.array(q, dtype=float), np.array(dq, dtype=float)
        for inst, on, st in self._of("sensor", active):
            for r in np.flatnonzero(inst.mask):
                if inst.state:
                    qm[r], dqm[r] = inst.law(inst.levels[r], qm[r], dqm[r], k, on, st[r])
                elif on:
                    qm[r], dqm[r] = inst.law(inst.levels[r], qm[r], dqm[r], k)
        return qm, dqm

    def command(self, active: Active, tau: Array) -> Array:
        """What the drive receives for the controller's ``tau`` (once per sample)."""
        return self._apply("command", active, np.array(tau, dtype=float))

    def actuator(self, active: Active, u: Array) -> Array:
        """The torque the plant gets for the drive's command ``u``: clipped to the torque
        limits, then the actuator faults."""
        u = np.minimum(np.maximum(np.asarray(u, dtype=float), -self.tau_max), self.tau_max)
        return self._apply("actuator", active, u)

    def _of(self, effect: str, active: Active) -> list[tuple[FaultInstance, bool, Array]]:
        return [(i, on, m) for i, on, m in zip(self.instances, active, self.memory, strict=True)
                if i.effect == effect]  # fmt: skip

    def _apply(self, effect: str, active: Active, u: Array) -> Array:
        for inst, on, st in self._of(effect, active):
            for r in np.flatnonzero(inst.mask):
                if inst.state:
                    u[r] = inst.law(inst.levels[r], u[r], on, st[r])
                elif on:
                    u[r] = inst.law(inst.levels[r], u[r])
        return u


def _instance(f: Any, name: str, n: int, ts: float) -> FaultInstance:
    comp = components.fault(f.kind)
    law = _codegen.fault_law(comp)
    return FaultInstance(
        params=f, name=name, effect=comp.EFFECT, law=getattr(law, "py_func", law),
        levels=level_values(comp, f, n), mask=f.mask(n), onset=snap_to_samples(f.onset, ts),
        end=snap_to_samples(f.end, ts), state=int(getattr(comp, "STATE", 0)),
    )  # fmt: skip
