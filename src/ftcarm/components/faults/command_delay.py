"""``command_delay``: the drive receives the controller's command ``samples`` samples late.

A command-path fault (a congested field bus, a dropped-packet retransmission): from
``onset`` to ``end`` the joints it names receive ``τ_{k - d}`` at sample ``k`` instead of
``τ_k``, ``d`` = ``samples`` (1 to :data:`MAX_SAMPLES`). The commands are buffered from the
start of the run, so at the onset the drive gets the command of ``d`` samples before; a
run younger than ``d`` samples gives zero torque (the buffer starts empty). It acts
before the drive's limit and the actuator faults. Lumped uncertainty (eq. 2):
``d = τ_k - τ_{k-d}`` (with no other fault). ``samples`` is a whole number in a scenario
file; a sweep's value of it is rounded to the nearest one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "command_delay"
MAX_SAMPLES = 100
STATE = 2 + MAX_SAMPLES  # per joint: the ring buffer's next slot, then MAX_SAMPLES + 1 slots


@dataclass(frozen=True, kw_only=True)
class CommandDelay(FaultParams):
    """The chosen joints' drives receive the command of ``samples`` samples before, from
    ``onset`` to ``end``."""

    samples: tuple[float, ...] = param(doc="delay, in controller samples (a whole number)",
                                       per_joint=True, min=1.0, max=float(MAX_SAMPLES))  # fmt: skip
    kind = NAME

    def check(self, r: Any) -> None:
        super().check(r)
        for i, s in enumerate(self.samples):
            if s != int(s):
                raise r.error(f"samples[{i + 1}]", f"must be a whole number of samples, got {s!r}")


Params = CommandDelay


@njit(cache=True, inline="always")
def command(samples, tau, active, st):
    """Called once per sample: store ``tau``, return the one of ``samples`` samples before
    while active (``tau`` itself while not)."""
    slots = st.shape[0] - 1
    i = int(st[0])
    st[1 + i] = tau
    st[0] = (i + 1) % slots
    if not active:
        return tau
    return st[1 + (i - int(samples + 0.5)) % slots]  # samples >= 1: rounded to nearest


SPEC = FaultSpec(
    name=NAME,
    summary="command delay: the drive receives the command of `samples` samples before",
    equations="docs/faults.md (command_delay)",
    params=Params,
    effect="command",
    order=70,
    law=command,
    levels=("samples",),
    state=STATE,
)
