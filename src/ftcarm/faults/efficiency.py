"""``efficiency``: actuator efficiency loss, eq. (30): the joint delivers ``α τ``, 0 <= α <= 1.

An actuator fault (docs/paper.md §2.2): the plant receives ``α τ`` instead of the commanded
``τ``; ``α = 0`` is a dead motor, ``α = 1`` a healthy one.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ..components import FaultParams, param

NAME = "efficiency"
SUMMARY = "actuator efficiency loss: the joint delivers alpha * tau"
EQUATIONS = "docs/paper.md §2.2, eq. (30)"
EFFECT = "actuator"
LEVELS = ("alpha",)
SCALED = ("alpha",)


@dataclass(frozen=True, kw_only=True)
class Efficiency(FaultParams):
    """Actuator efficiency loss, eq. (30): torque delivered is ``alpha · tau`` from ``onset`` on."""

    alpha: tuple[float, ...] = param(doc="efficiency α", per_joint=True, min=0.0, max=1.0)
    kind = "efficiency"


Params = Efficiency


@njit(cache=True, inline="always")
def actuator(lv, tau):
    return lv[0] * tau


ACTUATOR = actuator
