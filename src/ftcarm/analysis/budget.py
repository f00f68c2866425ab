"""The torque a scenario's reference needs, against its actuators' limits.

A controller can track a reference only where the arm can be driven along it: the plant's
inverse dynamics on the reference, ``M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d)`` (the loaded
arm while a payload acts), plus the fault forces at the reference's state (friction, gear
wear), is the torque the joints must *deliver*; through the actuator faults acting then
(efficiency α: ``u = τ / α``; a torque bias: ``u = τ - bias``) it is the command ``u`` the
drive must *give*, within ``[plant] torque_limit``. :func:`torque_budget` computes
``max |u|`` per metric phase and joint; :func:`note_infeasible` says, once a scenario
is loaded for a run, where it exceeds a limit (a comparison there measures the limits, not
the controllers: docs/benchmark.md).

The actuator faults are inverted as affine maps of the command, probed at ``u = 0`` and
``u = 1`` and checked at the solution: a joint whose actuator cannot deliver the needed
torque at any command (a dead or stuck actuator, a limit drop below the need) needs an
infinite command. Sensor and command faults (a delay) change what the controller sees
and when, not how much torque the reference needs; they are not counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm import feedback
from ftcarm.components.faults.payload import loaded_arm
from ftcarm.sim.result import sample_count, torque_limits
from ftcarm.sim.run_inputs import reference_cached
from ftcarm.sim.sampled_loop import FaultSchedule

Array = NDArray[np.float64]

POINTS = 1000
"""Reference samples the budget is evaluated at, evenly spaced (every sample of a shorter
run), with the first sample of every phase: the reference is smooth, the faults switch at
the phase boundaries."""


@dataclass(frozen=True)
class TorqueBudget:
    """``need[p, j]``: the largest command joint ``j`` needs in phase ``p`` (N·m; inf: no
    command delivers it); ``limit[j]``: its torque limit (inf: none); ``faults[p]``: the
    fault instances acting at the phase's start."""

    scenario: str
    phases: tuple[tuple[float, float], ...]
    faults: tuple[tuple[str, ...], ...]
    need: Array
    limit: Array

    @property
    def ratio(self) -> Array:
        """``need / limit`` per phase and joint (0 where there is no limit)."""
        with np.errstate(invalid="ignore"):
            r = self.need / self.limit
        return np.where(np.isfinite(self.limit), r, 0.0)

    def exceeded(self) -> list[tuple[int, int]]:
        """``(phase, joint)`` where the need exceeds a finite limit."""
        return [(int(p), int(j)) for p, j in zip(*np.nonzero(self.ratio > 1.0), strict=True)]

    def table(self) -> str:
        """A Markdown table: per phase, each joint's need in N·m and as a share of its limit."""
        n = self.need.shape[1]
        head = "| phase | faults acting | " + " | ".join(f"joint {j + 1}" for j in range(n)) + " |"
        rows = [head, "|" + "---|" * (n + 2)]
        for p, (t0, t1) in enumerate(self.phases):
            cells = []
            for j in range(n):
                need, lim = self.need[p, j], self.limit[j]
                text = "cannot" if math.isinf(need) else f"{need:.1f}"
                if math.isfinite(lim) and math.isfinite(need):
                    text += f" ({100 * need / lim:.0f} %)"
                cells.append(text)
            acting = ", ".join(self.faults[p]) or "none"
            rows.append(f"| [{t0:g}, {t1:g}) s | {acting} | " + " | ".join(cells) + " |")
        limits = ", ".join("none" if math.isinf(v) else f"{v:g}" for v in self.limit)
        return "\n".join(rows) + f"\n\nTorque limits (N·m): {limits}.\n"

    def comment(self) -> str:
        """:meth:`table` as TOML comments, under a heading (``ftcarm scenario show``)."""
        lines = ["", "Torque budget: the command the reference needs (ftcarm.analysis.budget)",
                 *self.table().splitlines()]  # fmt: skip
        return "".join(f"# {line}".rstrip() + "\n" for line in lines)

    def messages(self, source: str) -> list[str]:
        """One line per joint and phase over its limit, naming the file, joint and margin."""
        out = []
        for p, j in self.exceeded():
            t0, t1 = self.phases[p]
            after = f" (acting: {', '.join(self.faults[p])})" if self.faults[p] else ""
            where = f"joint {j + 1} in [{t0:g}, {t1:g}) s{after}"
            if math.isinf(self.need[p, j]):
                out.append(f"{source}: the reference needs a torque that {where} cannot "
                           "deliver; no controller can track it there")  # fmt: skip
            else:
                out.append(f"{source}: the reference needs {self.need[p, j]:.1f} N·m at {where}, "
                           f"{self.ratio[p, j]:.2f}x its torque limit "
                           f"{self.limit[j]:g} N·m; no controller can track it there")  # fmt: skip
        return out


def torque_budget(sc: Any, points: int = POINTS) -> TorqueBudget:
    """The command the reference of scenario ``sc`` needs per phase and joint (module doc)."""
    sim = sc.simulation
    ts, N, n = sim.sample_time, sample_count(sim.duration, sim.sample_time), sc.arm.n
    ref, _ = reference_cached(sc.arm, sc.reference, ts, N)
    phases = sc.phases()
    t_all = np.arange(N) * ts
    firsts = [int(np.argmax(p.mask(t_all))) for p in phases]
    ks = np.unique(np.concatenate([np.linspace(0, N - 1, min(points, N)).astype(int), firsts]))
    q, dq, ddq = ref.q[ks], ref.dq[ks], ref.ddq[ks]
    empty = sc.plant_arm.ns_torque(q, dq, dq, ddq)
    load = loaded_arm(sc.plant_arm, sc.faults)
    loaded = None if load is None else load.ns_torque(q, dq, dq, ddq)
    probe = FaultSchedule(sc.faults, n, ts)  # no drive limit: the command itself is measured
    zeros, ones = np.zeros(n), np.ones(n)
    u = np.empty((len(ks), n))  # |command| needed at each evaluated sample
    actives = []
    for i, k in enumerate(ks):
        t = float(k * ts)
        active = probe.active(t)
        actives.append(active)
        tau = (loaded if loaded is not None and probe.loaded(active) else empty)[i]
        if probe.forced(active):
            tau = tau + probe.force(active, q[i], dq[i])[0]
        a = probe.actuator(active, zeros.copy(), t)
        b = probe.actuator(active, ones.copy(), t) - a
        with np.errstate(divide="ignore", invalid="ignore"):
            ui = np.where(b != 0.0, (tau - a) / b, np.inf)
        got = probe.actuator(active, np.where(np.isfinite(ui), ui, 0.0), t)
        u[i] = np.where(np.abs(got - tau) <= 1e-9 * (1.0 + np.abs(tau)), np.abs(ui), np.inf)
    t_ks = ks * ts
    need = np.array([u[p.mask(t_ks)].max(axis=0) for p in phases])
    names = [inst.name for inst in probe.instances]
    acting = tuple(tuple(name for name, on in zip(names, actives[int(np.searchsorted(ks, k))],
                                                  strict=True) if on)
                   for k in firsts)  # fmt: skip
    return TorqueBudget(sc.name, tuple((p.t0, p.t1) for p in phases), acting, need,
                        torque_limits(sc))  # fmt: skip


def note_infeasible(sc: Any) -> list[str]:
    """Say (:func:`ftcarm.feedback.note`) where scenario ``sc``'s reference needs more than
    its torque limits allow; the lines said. Nothing without torque limits."""
    if sc.torque_limit is None:
        return []
    lines = torque_budget(sc).messages(sc.source)
    for line in lines:
        feedback.note(line)
    return lines
