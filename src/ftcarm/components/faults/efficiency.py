"""``efficiency``: actuator efficiency loss, eq. (30): the joint delivers ``α τ``, 0 <= α <= 1.

An actuator fault (docs/paper.md §2.2): the plant receives ``α τ`` instead of the commanded
``τ``; ``α = 0`` is a dead motor, ``α = 1`` a healthy one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "efficiency"


@dataclass(frozen=True, kw_only=True)
class Efficiency(FaultParams):
    """Actuator efficiency loss, eq. (30): torque delivered is ``alpha · tau`` from ``onset`` on."""

    alpha: tuple[float, ...] = param(doc="efficiency α", per_joint=True, min=0.0, max=1.0)
    kind = NAME


Params = Efficiency


def mark(f: Efficiency) -> str:
    """How figures name an instance: ``"α = 0.5"``, per joint where they differ."""
    a = np.atleast_1d(np.asarray(f.alpha, dtype=float))
    text = f"{a[0]:g}" if np.all(a == a[0]) else "(" + ", ".join(f"{x:g}" for x in a) + ")"
    return f"α = {text}"


@njit(cache=True, inline="always")
def actuator(alpha, tau):
    return alpha * tau


SPEC = FaultSpec(
    name=NAME,
    summary="actuator efficiency loss: the joint delivers alpha * tau",
    equations="docs/paper.md §2.2, eq. (30)",
    params=Params,
    effect="actuator",
    order=20,
    law=actuator,
    levels=("alpha",),
    scaled=("alpha",),
    diagnosis="efficiency",
    mark=mark,
)
