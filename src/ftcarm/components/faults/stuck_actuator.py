"""``stuck_actuator``: the actuator holds the torque it delivered at the onset.

An actuator fault with memory (a frozen current loop, a drive that stops updating its
set point): from ``onset`` to ``end`` the joints it names deliver, whatever the command,
the torque they were delivering when the fault began (the held command of the sample
interval that contains the onset). At ``end`` the actuator follows the command again; a
later onset of the same instance holds anew. Lumped uncertainty (eq. 2):
``d = τ - τ_onset``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec

NAME = "stuck_actuator"
STATE = 2  # per joint: held (0 or 1), the held torque


@dataclass(frozen=True, kw_only=True)
class StuckActuator(FaultParams):
    """The chosen joints hold the torque of the onset from ``onset`` to ``end``."""

    kind = NAME


Params = StuckActuator


@njit(cache=True, inline="always")
def actuator(tau, active, st):
    """Called at every hold segment: the first call while active latches ``tau`` (the same
    value at every call within a sample), a call while inactive releases it."""
    if not active:
        st[0] = 0.0
        return tau
    if st[0] == 0.0:
        st[0] = 1.0
        st[1] = tau
    return st[1]


SPEC = FaultSpec(
    name=NAME,
    summary="stuck actuator: the joint keeps delivering the torque of the onset",
    equations="docs/faults.md (stuck_actuator)",
    params=Params,
    effect="actuator",
    order=60,
    law=actuator,
    state=STATE,
)
