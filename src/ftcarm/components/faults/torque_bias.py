"""``torque_bias``: a constant torque added to the actuators' output.

An additive actuator fault (e.g. a drifting current offset, a sensor bias in a
torque loop): from ``onset`` to ``end`` the joints it names deliver ``τ + b`` instead of
the commanded ``τ``. Its lumped uncertainty (eq. 2) is ``d = -b``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "torque_bias"


@dataclass(frozen=True, kw_only=True)
class TorqueBias(FaultParams):
    """A constant torque ``bias`` added on the chosen joints from ``onset`` to ``end``."""

    bias: tuple[float, ...] = param(doc="added torque b", unit="N·m", per_joint=True)
    kind = NAME


Params = TorqueBias


@njit(cache=True, inline="always")
def actuator(bias, tau):
    return tau + bias


SPEC = FaultSpec(
    name=NAME,
    summary="constant torque added to the actuators: the joint delivers tau + bias",
    equations='docs/scenario.md (kind = "torque_bias")',
    params=Params,
    effect="actuator",
    order=30,
    law=actuator,
    levels=("bias",),
    scaled=("bias",),
    diagnosis="bias",
)
