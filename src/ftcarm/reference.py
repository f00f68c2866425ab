"""Reference trajectories: joint-space paths for any arm, and a task-space path through
the paper arm's inverse kinematics.

Joint space, any n (θd, θ̇d, θ̈d exact derivatives of one closed form):

- :class:`JointSine`, ``kind = "joint_sine"``: per joint
  ``θd_i(t) = center_i + amplitude_i · cos(2π frequency_i t + phase_i)``; with phase 0 the
  reference starts at rest, as the plant does (θ̇(0) = 0).
- :class:`Waypoints`, ``kind = "waypoints"``: joint waypoints ``q_k`` at times ``t_k``,
  joined by quintic minimum-jerk segments ``q_k + (q_{k+1} - q_k) s(τ)``,
  ``s = 10τ³ - 15τ⁴ + 6τ⁵``, ``τ = (t - t_k) / (t_{k+1} - t_k)``: zero velocity and
  acceleration at every waypoint, held at the first before ``t_0`` and at the last after.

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
from typing import Any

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
class JointSine:
    """``θd_i(t) = center_i + amplitude_i · cos(2π frequency_i t + phase_i)`` (rad, Hz)."""

    center: tuple[float, ...]
    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.center)

    def joint(self, t: Array) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̈d at times ``t``, each (len(t), n)."""
        t = np.asarray(t, dtype=float)[:, None]
        c, a, f, ph = (np.asarray(x, dtype=float) for x in
                       (self.center, self.amplitude, self.frequency, self.phase))  # fmt: skip
        w = 2.0 * math.pi * f
        arg = w * t + ph
        return c + a * np.cos(arg), -a * w * np.sin(arg), -a * w * w * np.cos(arg)


@dataclass(frozen=True)
class Waypoints:
    """Joint waypoints ``q[k]`` (rad) at increasing ``times[k]`` (s), minimum-jerk between."""

    times: tuple[float, ...]
    q: tuple[tuple[float, ...], ...]  # (K, n)

    @property
    def n(self) -> int:
        return len(self.q[0])

    def joint(self, t: Array) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̈d at times ``t``, each (len(t), n)."""
        t = np.asarray(t, dtype=float)
        tk = np.asarray(self.times, dtype=float)
        qk = np.asarray(self.q, dtype=float)
        K = len(tk)
        if K == 1:
            q = np.repeat(qk[:1], len(t), axis=0)
            return q, np.zeros_like(q), np.zeros_like(q)
        k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, K - 2)
        T = tk[k + 1] - tk[k]
        tau = np.clip((t - tk[k]) / T, 0.0, 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / T
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T)
        inside = ((t >= tk[0]) & (t <= tk[-1]))[:, None]
        dqk = qk[k + 1] - qk[k]
        q = qk[k] + dqk * s[:, None]
        dq = np.where(inside, dqk * ds[:, None], 0.0)
        return q, dq, np.where(inside, dqk * dds[:, None], 0.0)


JOINT_KINDS = {"joint_sine": JointSine, "waypoints": Waypoints}
"""The joint-space reference kinds, by their scenario ``kind``."""


@dataclass(frozen=True)
class JointReference:
    """Joint-space reference at given times; time on axis 0."""

    t: Array
    q: Array
    dq: Array
    ddq: Array


def joint_reference(arm: Any, ref: Any, t: Array) -> JointReference:
    """``qd, dqd, ddqd`` at times ``t`` (raises ``ValueError`` if a point is unreachable).

    ``ref`` is a :class:`CosineLine` (the paper arm's closed-form inverse kinematics: a
    DH :class:`~ftcarm.arm.Arm` only) or a joint-space reference (:class:`JointSine`,
    :class:`Waypoints`, any arm of as many joints). Also ``ValueError`` where the
    reference is not finite (a huge amplitude or frequency overflows); no floating-point
    warnings on the way.
    """
    t = np.asarray(t, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if isinstance(ref, (JointSine, Waypoints)):
            if ref.n != arm.n:
                raise ValueError(f"the reference has {ref.n} joints, the arm {arm.n}")
            out = JointReference(t, *ref.joint(t))
        elif not isinstance(arm, Arm):
            raise ValueError(
                "a cosine_line reference needs the closed-form inverse kinematics of the "
                f'4-joint DH paper arm; for {arm.name!r} use kind = "joint_sine" or '
                '"waypoints"'
            )
        else:
            out = _joint_reference(arm, ref, t)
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


def check_limits(arm: Any, ref: JointReference) -> None:
    """``ValueError`` (the first time and joint) where the reference leaves the arm's joint
    position or velocity limits (a tree arm's :meth:`~ftcarm.tree.ArmModel.limits`; a DH
    arm has none)."""
    if not hasattr(arm, "limits"):
        return
    lim = arm.limits()
    names = arm.names
    for what, bad in (
        ("below its lower limit", ref.q < lim["lower"]),
        ("above its upper limit", ref.q > lim["upper"]),
        ("faster than its velocity limit", np.abs(ref.dq) > lim["velocity"]),
    ):
        if bad.any():
            k, j = np.argwhere(bad)[0]
            bound = {"below its lower limit": lim["lower"][j], "above its upper limit":
                     lim["upper"][j]}.get(what, lim["velocity"][j])  # fmt: skip
            value = ref.q[k, j] if "limit" in what and "velocity" not in what else ref.dq[k, j]
            raise ValueError(
                f"at t = {ref.t[k]:g} s joint {j + 1} ({names[j]}) is {what} "
                f"({value:.4g} against {bound:.4g})"
            )


def _check_conditioning(A: Array, t: Array) -> None:
    cond = np.linalg.cond(A)
    bad = ~np.isfinite(cond) | (cond > 1e8)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"the reference passes through a singular configuration at t = {t[i]:g} s "
            f"(augmented Jacobian condition number {cond[i]:.3g})"
        )
