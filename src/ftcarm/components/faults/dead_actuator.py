"""``dead_actuator``: the joint's actuator delivers no torque.

An actuator fault (a motor or drive failure, a broken transmission): from ``onset`` to
``end`` the joints it names deliver ``0`` whatever the command. The same as
``efficiency`` with α = 0, as a kind of its own so that it reads as what it is and can
be drawn as a class of its own in a diagnosis sweep. Lumped uncertainty (eq. 2): ``d = τ``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec

NAME = "dead_actuator"


@dataclass(frozen=True, kw_only=True)
class DeadActuator(FaultParams):
    """The chosen joints deliver no torque from ``onset`` to ``end``."""

    kind = NAME


Params = DeadActuator


@njit(cache=True, inline="always")
def actuator(tau):
    return 0.0


SPEC = FaultSpec(
    name=NAME,
    summary="dead actuator: the joint delivers no torque",
    equations="docs/faults.md (dead_actuator)",
    params=Params,
    effect="actuator",
    order=40,
    law=actuator,
)
