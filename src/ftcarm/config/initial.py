"""A scenario's ``[initial]`` table: where its runs start, off the reference.

By default a run starts at rest on the reference's first sample (the paper's start: the
tracking error and the sliding variable are zero at t = 0, so the first phase's RMSE can
hang on the sign of an s of order 1e-7). ``q_offset`` (rad) and ``dq`` (rad/s) move the
start off it, so that the reaching phase is part of the test::

    [initial]
    q_offset = [0.02, -0.02, 0.02, -0.02]   # rad, added to the reference at t = 0
    dq = 0.0                                # rad/s: a number is one per joint
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.model.toml import Reader


@dataclass(frozen=True)
class Initial:
    """Where a run starts: the reference's first sample plus ``q_offset`` (rad, per joint),
    moving at ``dq`` (rad/s, per joint). ``()``: zeros, at rest on the reference (the
    paper's start, where the tracking error and the sliding variable are zero at t = 0)."""

    q_offset: tuple[float, ...] = ()
    dq: tuple[float, ...] = ()

    def state(self, q_ref0: Any, n: int) -> tuple[Any, Any]:
        """The initial ``(q, dq)`` for a reference starting at ``q_ref0`` (n,)."""
        q = np.array(q_ref0, dtype=float) + (np.array(self.q_offset) if self.q_offset else 0.0)
        dq = np.array(self.dq, dtype=float) if self.dq else np.zeros(n)
        return q, dq

    @property
    def at_rest_on_reference(self) -> bool:
        return not any(self.q_offset) and not any(self.dq)


def read_initial(r: Reader, n: int, sim: Any) -> Initial:
    """``[initial]``: ``q_offset`` (rad) and ``dq`` (rad/s), a number or one per joint; the
    offset must stay inside ``sim.max_error`` and the speed below ``sim.max_speed`` (``sim``:
    the scenario's ``[simulation]``; a larger one would stop the run at once)."""
    max_error, max_speed = sim.max_error, sim.max_speed
    q_offset = r.vector("q_offset", n, [0.0] * n)
    dq = r.vector("dq", n, [0.0] * n)
    r.done()
    for i, v in enumerate(q_offset):
        if not abs(v) < max_error:
            raise r.error(
                f"q_offset[{i + 1}]",
                f"{v:g} rad is not inside simulation.max_error "
                f"({max_error:g} rad): the run would stop as diverged at once",
            )
    for i, v in enumerate(dq):
        if not abs(v) < max_speed:
            raise r.error(
                f"dq[{i + 1}]",
                f"{v:g} rad/s is not below simulation.max_speed "
                f"({max_speed:g} rad/s): the run would stop as diverged at once",
            )
    return Initial(tuple(q_offset) if any(q_offset) else (), tuple(dq) if any(dq) else ())
