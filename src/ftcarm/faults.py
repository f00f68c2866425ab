"""Faults as data: each acts on the plant only, from its onset time on.

- :class:`Friction`, eq. (5): ``tau_fric = b dq + c tanh(dq / psi)`` per joint.
- :class:`Efficiency`, eq. (30): the actuators deliver ``alpha tau``,
  ``0 <= alpha <= 1``.

A fault with onset ``t_on`` acts for ``t >= t_on``. The lumped uncertainty of
eq. (2) is ``d = tau_fric - (alpha - 1) tau``; the simulator logs it.
The controller never sees these objects: it works on the nominal arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Vector = tuple[float, ...]


@dataclass(frozen=True)
class Friction:
    """Viscous plus smooth Coulomb friction, eq. (5), from ``onset`` (s) on."""

    viscous: Vector  # b, N·m·s/rad
    coulomb: Vector  # c, N·m
    psi: Vector  # rad/s
    onset: float = 0.0
    kind: str = "friction"


@dataclass(frozen=True)
class Efficiency:
    """Actuator efficiency loss, eq. (30): torque delivered is ``alpha · tau`` from ``onset`` on."""

    alpha: Vector
    onset: float = 0.0
    kind: str = "efficiency"


Fault = Friction | Efficiency

NEVER = float("inf")


@dataclass(frozen=True)
class FaultArrays:
    """The fault list as the arrays the compiled loop takes (one fault of each kind)."""

    fric_onset: float
    b: np.ndarray
    c: np.ndarray
    psi: np.ndarray
    eff_onset: float
    alpha: np.ndarray


def fault_arrays(faults: Sequence[Fault], n: int) -> FaultArrays:
    """Combine a fault list; frictions add, efficiencies multiply (same onset required)."""
    fric = [f for f in faults if isinstance(f, Friction)]
    eff = [f for f in faults if isinstance(f, Efficiency)]
    b = np.zeros(n)
    c = np.zeros(n)
    psi = np.ones(n)
    fric_onset = NEVER
    if fric:
        if len({f.onset for f in fric}) > 1 or len({f.psi for f in fric}) > 1:
            raise ValueError("several friction faults must share onset and psi")
        for f in fric:
            b += np.asarray(f.viscous)
            c += np.asarray(f.coulomb)
        psi = np.asarray(fric[0].psi, dtype=float)
        fric_onset = fric[0].onset
    alpha = np.ones(n)
    eff_onset = NEVER
    if eff:
        if len({f.onset for f in eff}) > 1:
            raise ValueError("several efficiency faults must share one onset")
        for f in eff:
            alpha = alpha * np.asarray(f.alpha)
        eff_onset = eff[0].onset
    return FaultArrays(fric_onset, b, c, psi, eff_onset, alpha)
