"""Faults: components found by kind (:data:`ftcarm.components.FAULTS`); docs/faults.md.

A fault acts for ``onset <= t < end``, on the joints it names (all by default), on one
side of the loop: a force in the plant (friction), what an actuator delivers
(efficiency, bias, dead, stuck, torque-limit drop), what a drive receives (command
delay) or what the controller measures (encoder offset, noise, freeze). Any number of
instances of any kind may be combined (forces add; the others apply in registry order
of their kinds, instances of a kind in file order). The controller never sees the true
fault state: it works on the nominal arm and on what it measures. The lumped
uncertainty of eq. (2), ``d`` with ``M q̈ + C q̇ + G = τ - d``, is what the plant-side
faults do: ``d = Σ forces - (τ_applied - τ)``; the simulator logs it with each
instance's activity and, with sensor faults, the measured state. ``ftcarm fault list``
prints every kind.

- :class:`Friction`, eq. (5): ``tau_fric = b dq + c tanh(dq / psi)`` per joint.
- :class:`Efficiency`, eq. (30): the actuators deliver ``alpha tau``, ``0 <= alpha <= 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ftcarm import components
from ftcarm.components import NEVER, FaultParams
from ftcarm.components.faults.efficiency import Efficiency
from ftcarm.components.faults.friction import Friction
from ftcarm.model.kernel_data import FaultArrays

Fault = FaultParams  # any fault component's parameters

__all__ = [
    "NEVER", "Efficiency", "Fault", "FaultParams", "Friction", "instance_names", "kinds_present",
    "pack",
]  # fmt: skip


def kinds_present(faults: Sequence[Any]) -> tuple[str, ...]:
    """The fault kinds of ``faults``, in registry order (the generated module's order)."""
    present = {f.kind for f in faults}
    return tuple(k for k in components.FAULTS if k in present)


def instance_names(faults: Sequence[Any]) -> tuple[str, ...]:
    """``kind.i`` of every instance, in the order the loop packs and logs them (kinds in
    registry order, instances of a kind in file order, counted from 1)."""
    kinds = kinds_present(faults)
    return tuple(f"{k}.{j + 1}" for k in kinds for j in range(sum(f.kind == k for f in faults)))


def snap_to_samples(t: float, ts: float) -> float:
    """A time within 1e-9 Ts of a sample instant is put exactly on it (k * Ts)."""
    if not np.isfinite(t):
        return t
    k = round(t / ts)
    return k * ts if abs(t / ts - k) < 1e-9 else t


def level_values(comp: Any, f: Any, n: int) -> np.ndarray:
    """(n, K): the fault's per-joint level fields (its kind's spec's ``levels``) side by side;
    ``comp`` is the kind's module."""
    levels = comp.SPEC.levels
    if not levels:
        return np.zeros((n, 0))
    return np.stack([np.asarray(getattr(f, name), dtype=float) for name in levels], axis=1)


def pack(
    faults: Sequence[Any], n: int, ts: float, kinds: Sequence[str] | None = None
) -> tuple[tuple[FaultArrays, ...], np.ndarray]:
    """The fault instances of one run as arrays per kind (``kinds``, default: those present),
    each with a leading run axis of 1, and every finite onset and end (snapped to samples)."""
    kinds = kinds_present(faults) if kinds is None else tuple(kinds)
    out = []
    events: list[float] = []
    for kind in kinds:
        comp = components.fault(kind)
        inst = [f for f in faults if f.kind == kind]
        K = len(comp.SPEC.levels)
        mask = np.zeros((1, len(inst), n), dtype=bool)
        onset = np.zeros((1, len(inst)))
        end = np.zeros((1, len(inst)))
        levels = np.zeros((1, len(inst), n, K))
        for j, f in enumerate(inst):
            mask[0, j] = f.mask(n)
            onset[0, j] = snap_to_samples(f.onset, ts)
            end[0, j] = snap_to_samples(f.end, ts)
            levels[0, j] = level_values(comp, f, n)
            events += [t for t in (onset[0, j], end[0, j]) if np.isfinite(t)]
        out.append(FaultArrays(mask, onset, end, levels))
    ev = np.array(sorted(set(events)), dtype=float)[None, :]
    return tuple(out), ev
