"""``torque_limit_drop``: the actuator's torque limit falls (an overheated motor, a drive
in a derated mode).

An actuator fault: from ``onset`` to ``end`` the joints it names deliver the command
clipped to ``±limit`` (after the drive's own limit, ``[plant] torque_limit``, if any).
Lumped uncertainty (eq. 2): ``d = τ - clip(τ, -limit, limit)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "torque_limit_drop"


@dataclass(frozen=True, kw_only=True)
class TorqueLimitDrop(FaultParams):
    """The chosen joints deliver at most ``limit`` in magnitude from ``onset`` to ``end``."""

    limit: tuple[float, ...] = param(doc="torque limit while the fault acts", unit="N·m",
                                     per_joint=True, min=0.0)  # fmt: skip
    kind = NAME


Params = TorqueLimitDrop


@njit(cache=True, inline="always")
def actuator(limit, tau):
    return min(max(tau, -limit), limit)


SPEC = FaultSpec(
    name=NAME,
    summary="the actuator's torque limit drops: the joint delivers clip(tau, -limit, limit)",
    equations="docs/faults.md (torque_limit_drop)",
    params=Params,
    effect="actuator",
    order=50,
    law=actuator,
    levels=("limit",),
    scaled=("limit",),
)
