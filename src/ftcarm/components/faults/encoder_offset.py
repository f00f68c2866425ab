"""``encoder_offset``: the joint's position sensor reads ``offset`` too much.

A sensor fault (a slipped encoder, a lost homing): from ``onset`` to ``end`` the
controller measures ``q + offset`` on the joints it names; the velocity reads true. The
plant and the metrics use the true state; the measured one is logged as ``q_meas``.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "encoder_offset"


@dataclass(frozen=True, kw_only=True)
class EncoderOffset(FaultParams):
    """The chosen joints' angles read ``offset`` too much from ``onset`` to ``end``."""

    offset: tuple[float, ...] = param(doc="added to the measured angle", unit="rad",
                                      per_joint=True)  # fmt: skip
    kind = NAME


Params = EncoderOffset


@njit(cache=True, inline="always")
def sensor(offset, q, dq, k):
    return q + offset, dq


SPEC = FaultSpec(
    name=NAME,
    summary="encoder offset: the controller measures q + offset",
    equations="docs/faults.md (encoder_offset)",
    params=Params,
    effect="sensor",
    order=80,
    law=sensor,
    levels=("offset",),
    scaled=("offset",),
)
