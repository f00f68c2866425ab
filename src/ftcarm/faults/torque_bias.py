"""``torque_bias``: a constant torque added to the actuators' output.

An additive actuator fault (e.g. a drifting current offset, a sensor bias in a
torque loop): from ``onset`` to ``end`` the joints it names deliver ``τ + b`` instead of
the commanded ``τ``. Its lumped uncertainty (eq. 2) is ``d = -b``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ..components import FaultParams, param

NAME = "torque_bias"
SUMMARY = "constant torque added to the actuators: the joint delivers tau + bias"
EQUATIONS = 'docs/scenario.md (kind = "torque_bias")'
EFFECT = "actuator"
LEVELS = ("bias",)
SCALED = ("bias",)


@dataclass(frozen=True, kw_only=True)
class TorqueBias(FaultParams):
    """A constant torque ``bias`` added on the chosen joints from ``onset`` to ``end``."""

    bias: tuple[float, ...] = param(doc="added torque b", unit="N·m", per_joint=True)
    kind = "torque_bias"


Params = TorqueBias


@njit(cache=True, inline="always")
def actuator(lv, tau):
    return tau + lv[0]


ACTUATOR = actuator
