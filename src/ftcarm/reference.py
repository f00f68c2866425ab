"""Reference trajectories: a task-space path through the arm's inverse kinematics.

The paper's eq. (29) is a :class:`CosineLine`: ``x_d(t) = center + amplitude ·
cos(2π f t)``. Joint references follow from the arm's closed-form inverse
kinematics with the tool pitch held (docs/paper.md §6.1), and their derivatives from
the augmented Jacobian ``A = [J; a]`` (``a`` the pitch row, pitch rate 0):

    dqd  = A⁻¹ [dx_d; 0]
    ddqd = A⁻¹ ([ddx_d; 0] - [dJ dqd; 0])

so ``qd, dqd, ddqd`` are mutually consistent to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .arm import Arm

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CosineLine:
    """``x_d(t) = center + amplitude · cos(2π frequency t + phase)`` (m), tool pitch held."""

    center: tuple[float, float, float] = (0.38, 0.0, 0.4)
    amplitude: tuple[float, float, float] = (0.0, 0.14, 0.14)
    frequency: float = 0.1
    phase: float = 0.0
    pitch: float = 0.0

    def task(self, t: Array) -> tuple[Array, Array, Array]:
        """Position, velocity and acceleration of the tool, each (len(t), 3)."""
        t = np.asarray(t, dtype=float)[:, None]
        w = 2.0 * math.pi * self.frequency
        c = np.asarray(self.center)
        a = np.asarray(self.amplitude)
        arg = w * t + self.phase
        return c + a * np.cos(arg), -a * w * np.sin(arg), -a * w * w * np.cos(arg)


@dataclass(frozen=True)
class JointReference:
    """Joint-space reference at given times; time on axis 0."""

    t: Array
    q: Array
    dq: Array
    ddq: Array


def joint_reference(arm: Arm, ref: CosineLine, t: Array) -> JointReference:
    """``qd, dqd, ddqd`` at times ``t`` (raises ``ValueError`` if a point is unreachable).

    Also ``ValueError`` where the reference is not finite (a huge amplitude or
    frequency overflows); no floating-point warnings on the way.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out = _joint_reference(arm, ref, np.asarray(t, dtype=float))
    for what, x in (("position", out.q), ("velocity", out.dq), ("acceleration", out.ddq)):
        bad = ~np.isfinite(x).all(axis=-1)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"the reference's joint {what} is not finite at t = {out.t[i]:g} s")
    return out


def _joint_reference(arm: Arm, ref: CosineLine, t: Array) -> JointReference:
    p, dp, ddp = ref.task(t)
    q = arm.inverse_kinematics(p, pitch=ref.pitch)
    n = arm.n
    _, J, _ = arm.jacobian_and_derivative(q, np.zeros_like(q))
    A = np.zeros((len(t), n, n))
    A[:, :3, :] = J
    A[:, 3, :] = arm.pitch_row
    _check_conditioning(A, t)
    rhs = np.zeros((len(t), n))
    rhs[:, :3] = dp
    dq = np.linalg.solve(A, rhs[..., None])[..., 0]
    _, _, dJ = arm.jacobian_and_derivative(q, dq)
    rhs2 = np.zeros((len(t), n))
    rhs2[:, :3] = ddp - np.einsum("bij,bj->bi", dJ, dq)
    ddq = np.linalg.solve(A, rhs2[..., None])[..., 0]
    return JointReference(t, q, dq, ddq)


def _check_conditioning(A: Array, t: Array) -> None:
    cond = np.linalg.cond(A)
    bad = ~np.isfinite(cond) | (cond > 1e8)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"the reference passes through a singular configuration at t = {t[i]:g} s "
            f"(augmented Jacobian condition number {cond[i]:.3g})"
        )
