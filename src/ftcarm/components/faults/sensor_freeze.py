"""``sensor_freeze``: the joint's sensor keeps sending its last reading.

A sensor fault (a hung encoder interface, a stale field-bus frame): from ``onset`` to
``end`` the controller measures, on the joints it names, the angle and velocity of the
last sample before the onset (of the first sample if the fault starts at t = 0). The
plant and the metrics use the true state; the measured one is logged as ``q_meas``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec

NAME = "sensor_freeze"
STATE = 3  # per joint: the last reading (q, dq), and whether there is one


@dataclass(frozen=True, kw_only=True)
class SensorFreeze(FaultParams):
    """The chosen joints' readings freeze from ``onset`` to ``end``."""

    kind = NAME


Params = SensorFreeze


@njit(cache=True, inline="always")
def sensor(q, dq, k, active, st):
    """Called once per sample: while inactive, pass the reading through and keep it."""
    if active and st[2] != 0.0:
        return st[0], st[1]
    st[0] = q
    st[1] = dq
    st[2] = 1.0
    return q, dq


SPEC = FaultSpec(
    name=NAME,
    summary="sensor freeze: the controller keeps measuring the last q, dq before the onset",
    equations="docs/faults.md (sensor_freeze)",
    params=Params,
    effect="sensor",
    order=100,
    law=sensor,
    state=STATE,
)
