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
    q_offset = r.vector("q_offset", n, [0.0] * n)
    dq = r.vector("dq", n, [0.0] * n)
    r.done()
    bounds = (
        ("q_offset", q_offset, "rad is not inside simulation.max_error", sim.max_error, "rad"),
        ("dq", dq, "rad/s is not below simulation.max_speed", sim.max_speed, "rad/s"),
    )
    for key, values, words, bound, unit in bounds:
        for i, v in enumerate(values):
            if not abs(v) < bound:
                raise r.error(f"{key}[{i + 1}]", f"{v:g} {words} ({bound:g} {unit}): the run "
                              "would stop as diverged at once")  # fmt: skip
    return Initial(tuple(q_offset) if any(q_offset) else (), tuple(dq) if any(dq) else ())
