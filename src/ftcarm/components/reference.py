"""Reference trajectories: joint-space paths and the task-space line of eq. (29), for
any arm.

Joint space, any n (θd, θ̇d, θ̈d exact derivatives of one closed form):

- :class:`JointSine`, ``kind = "joint_sine"``: per joint
  ``θd_i(t) = center_i + amplitude_i · cos(2π frequency_i t + phase_i)``; with phase 0 the
  reference starts at rest, as the plant does (θ̇(0) = 0).
- :class:`Waypoints`, ``kind = "waypoints"``: joint waypoints ``q_k`` at times ``t_k``,
  joined by quintic minimum-jerk segments ``q_k + (q_{k+1} - q_k) s(τ)``,
  ``s = 10τ³ - 15τ⁴ + 6τ⁵``, ``τ = (t - t_k) / (t_{k+1} - t_k)``: zero velocity and
  acceleration at every waypoint, held at the first before ``t_0`` and at the last after.

The paper's eq. (29) is a :class:`CosineLine`: ``x_d(t) = center + amplitude ·
cos(2π f t + phase)``, the tool point on a straight line.

**The paper arm** (an arm read from DH of its structure,
:attr:`~ftcarm.model.tree.ArmModel.closed_form_ik`): joint references
follow from the closed-form inverse kinematics with the tool pitch held (docs/paper.md
§6.1), and their derivatives from the augmented Jacobian ``A = [J; a]`` (``a`` the pitch
row, pitch rate 0):

    dqd  = A⁻¹ [dx_d; 0]
    ddqd = A⁻¹ ([ddx_d; 0] - [dJ dqd; 0])

so ``qd, dqd, ddqd`` are mutually consistent to rounding.

**Any other arm** (tree arms, other DH arms; n ≥ 3, tool position only): θd is the
solution of the resolved-rate ODE with a null-space pull toward a posture ``q_p``
(Liégeois 1977), J the tool point's 3×n linear Jacobian, ``J⁺ = Jᵀ(JJᵀ)⁻¹``,
``N = I - J⁺J``, k the posture gain (1/s):

    u   = k (q_p - θ)
    θ̇   = J⁺ ẋ_d + N u  =  u + Jᵀ w,          (JJᵀ) w = ẋ_d - J u
    θ̈   = u̇ + J̇ᵀ w + Jᵀ ẇ,   u̇ = -k θ̇,      (JJᵀ) ẇ = ẍ_d - J̇ u - J u̇ - (J̇Jᵀ + JJ̇ᵀ) w

(the last line is d/dt of the second; it satisfies J θ̈ = ẍ_d - J̇ θ̇). Along an exact
solution J θ̇ = ẋ_d, so x(θ(t)) = x_d(t) for all t once it holds at t = 0; θ̇d, θ̈d
are the ODE's rate and its time derivative at the sample, computed from J and J̇ (the
kernels of :mod:`ftcarm.dynamics.spatial`), not by differencing.

- θ(0): Newton from ``q0`` (default: the posture) onto x_d(0) with the null-space step,
  ``Δθ = J⁺_λ (x_d - x(θ)) + N (q_p - θ)``, ``J⁺_λ = Jᵀ(JJᵀ + λ²I)⁻¹``, until both
  terms are below 1e-10: a configuration on the path where the posture cost
  ½|θ - q_p|² is stationary on the self-motion manifold, so that θ̇d(0) = J⁺ẋ_d(0)
  (0 when the line starts at rest). Steps are capped at 0.5 rad (a trust region).
- Sample to sample: classical RK4 of the ODE (steps ≤ 2.5 ms; a sample interval is split
  into equal steps), warm-started from the previous sample, then Newton steps
  ``Δθ = J⁺_λ (x_d - x(θ))`` (until |x_d - x(θ)| < 1e-10 m after at least one, then one
  more, which takes it to rounding): the projection
  method for an ODE whose solutions stay on ``x(θ) = x_d(t)`` (Hairer, Lubich and
  Wanner, *Geometric Numerical Integration*, IV.4). The projection moves θ by the RK4
  error, O(h⁵), so θ̇d agrees with central differences of θd to O(h²) (the differencing
  error), and the path is continuous (no branch changes: every sample starts from the
  last).
- λ = 1e-5 m/rad: a sample is accepted only while σ_min(J) ≥ 1e-3 σ_max(J), which for
  arms of 0.1 to 2 m reach is ≥ 1e-4 m/rad, so λ² changes the Newton step by a
  factor ≤ (λ/σ_min)² ≈ 1e-2 at worst (1e-8 typically): Newton's convergence, with steps
  bounded near a singularity. The posture step's N is undamped, so damping does not
  bias the fixed point (the converged θ puts the tool on x_d exactly).
- Failures, one line with the time and the point: a sample where σ_min(J) < 1e-3
  σ_max(J) is near a singularity, unless a damped least-squares search (Levenberg–
  Marquardt-like, warm-started) finds a point within the next second out of reach —
  its best residual above 1e-6 m — which is then reported with that residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ftcarm.dynamics.spatial import tool_jacobian
from ftcarm.model.tree import ArmModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CosineLine:
    """``x_d(t) = center + amplitude · cos(2π frequency t + phase)`` (m).

    The paper arm holds the tool ``pitch`` (rad); any other arm follows the line by
    resolved rates with a null-space pull toward ``posture`` (rad, n; None: the middle of
    the joint limits, 0 where a limit is infinite) at ``posture_gain`` (1/s), starting
    from the posture-optimal solution at t = 0 reached from ``q0`` (rad, n; None: the
    posture).
    """

    center: tuple[float, float, float] = (0.38, 0.0, 0.4)
    amplitude: tuple[float, float, float] = (0.0, 0.14, 0.14)
    frequency: float = 0.1
    phase: float = 0.0
    pitch: float = 0.0
    posture: tuple[float, ...] | None = None
    q0: tuple[float, ...] | None = None
    posture_gain: float = 1.0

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

    ``ref`` is a :class:`CosineLine` (any arm of at least 3 joints: the closed form where
    :attr:`~ftcarm.model.tree.ArmModel.closed_form_ik`, else resolved rates) or a joint-space
    reference (:class:`JointSine`, :class:`Waypoints`, any arm of as many joints). Also
    ``ValueError`` where the reference is not finite (a huge amplitude or frequency
    overflows); no floating-point warnings on the way.
    """
    t = np.asarray(t, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if isinstance(ref, (JointSine, Waypoints)):
            if ref.n != arm.n:
                raise ValueError(f"the reference has {ref.n} joints, the arm {arm.n}")
            out = JointReference(t, *ref.joint(t))
        elif arm.closed_form_ik:
            out = _joint_reference(arm, ref, t)
        else:
            out = _task_reference(arm, ref, t)
    for what, x in (("position", out.q), ("velocity", out.dq), ("acceleration", out.ddq)):
        bad = ~np.isfinite(x).all(axis=-1)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"the reference's joint {what} is not finite at t = {out.t[i]:g} s")
    return out


def _joint_reference(arm: ArmModel, ref: CosineLine, t: Array) -> JointReference:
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


def default_posture(arm: Any) -> Array:
    """The middle of the joint limits (0 for a joint with an infinite limit; a DH arm has
    none: all 0)."""
    lim = arm.limits()
    mid = 0.5 * (lim["lower"] + lim["upper"])
    return np.where(np.isfinite(mid), mid, 0.0)


def _point(x: Array) -> str:
    return "(" + ", ".join(f"{round(v, 6) + 0.0:.4g}" for v in x) + ")"  # no -0, no 1e-17


def _task_reference(arm: Any, ref: CosineLine, t: Array) -> JointReference:
    """The resolved-rate reference of any arm (module docstring); ``ValueError`` with the
    time and the point where the path is out of reach or near a singularity."""
    n = arm.n
    if n < 3:
        raise ValueError(f"a cosine_line needs at least 3 joints; {arm.name!r} has {n}")
    if ref.pitch != 0.0:
        raise ValueError(
            f"pitch is held only by the paper arm's closed form; {arm.name!r} tracks the "
            "tool position alone (leave pitch out)"
        )
    qp = default_posture(arm) if ref.posture is None else np.array(ref.posture, dtype=float)
    seed = qp if ref.q0 is None else np.array(ref.q0, dtype=float)
    for what, v in (("posture", qp), ("q0", seed)):
        if v.shape != (n,):
            raise ValueError(f"{what} has {v.size} joints, the arm {n}")
    a = arm.arrays()
    kin = (a.parents, a.R, a.p, a.axes, a.tool_frame, a.tool_point)
    c, amp = np.array(ref.center, dtype=float), np.array(ref.amplitude, dtype=float)
    w = 2.0 * math.pi * ref.frequency
    K = len(t)
    q, dq, ddq = np.zeros((K, n)), np.zeros((K, n)), np.zeros((K, n))
    if K == 0:
        return JointReference(t, q, dq, ddq)
    xd0 = _cosine(c, amp, w, ref.phase, t[0])[0]
    q0 = seed.copy()
    it, res = _newton(*kin, q0, xd0, qp, True, 500)
    if it == 500:
        status, i, value = (2, 0, res) if res > IK_TOLERANCE else (3, 0, res)
    else:
        status, i, value = _ik_path(*kin, c, amp, w, ref.phase, t, q0, qp,
                                    float(ref.posture_gain), q, dq, ddq)  # fmt: skip
    if status == 0:
        return JointReference(t, q, dq, ddq)
    x = _point(_cosine(c, amp, w, ref.phase, t[i])[0])
    if status == 3:
        raise ValueError(
            f"at t = {t[i]:g} s the posture-optimal solution at the point {x} m did not "
            "settle in 500 Newton steps: give another posture or q0"
        )
    # out of reach, or a singularity on a reachable path? Look up to 1 s ahead.
    start = q[i - 1] if i > 0 else seed
    last = int(np.searchsorted(t, t[i] + 1.0, side="right"))
    j, residual = _closest(*kin, c, amp, w, ref.phase, t, start.copy(), qp, max(i - 1, 0), last)
    if j >= 0:
        xj = _point(_cosine(c, amp, w, ref.phase, t[j])[0])
        raise ValueError(
            f"at t = {t[j]:g} s the point {xj} m is out of reach (IK residual {residual:.2g} m)"
        )
    if status == 1:
        raise ValueError(
            f"at t = {t[i]:g} s the point {x} m is near a singularity (smallest singular "
            f"value of J {value:.2g} m/rad, below {IK_SINGULAR:g} of the largest)"
        )
    raise ValueError(
        f"at t = {t[i]:g} s the point {x} m: inverse kinematics did not converge "
        f"(IK residual {value:.2g} m)"
    )


def check_limits(arm: Any, ref: JointReference) -> None:
    """``ValueError`` (the first time and joint) where the reference leaves the arm's joint
    position or velocity limits (:meth:`~ftcarm.model.tree.ArmModel.limits`; a DH arm has
    none)."""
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


# ---------------------------------------------------------------- task space, any arm
# Resolved-rate inverse kinematics with a null-space posture, for every arm the closed
# form does not cover. The module docstring gives the equations.

IK_TOLERANCE = 1e-10
"""Newton stops once ``|x_d - x(θ)|`` is below this (m); it always takes one step."""
IK_DAMPING = 1e-5
"""λ (m/rad) of the damped pseudo-inverse ``Jᵀ(JJᵀ + λ²I)⁻¹`` in the Newton steps."""
IK_SINGULAR = 1e-3
"""A sample is near a singularity where ``σ_min(J) < IK_SINGULAR · σ_max(J)``."""
IK_MAX_STEP = 0.5
"""Largest Newton step (rad, 2-norm): a trust region for the solve from the posture."""
IK_SUBSTEP = 2.5e-3
"""Longest RK4 step (s); a sample interval is split into equal steps no longer."""


@njit(cache=True)
def _damped_step(J, e, lam2, out):
    """``out = Jᵀ (JJᵀ + λ²I)⁻¹ e``."""
    G = J @ J.T
    for i in range(3):
        G[i, i] += lam2
    w = np.linalg.solve(G, e)
    out[:] = J.T @ w


@njit(cache=True)
def _rate(J, dxd, q, qp, k):
    """``θ̇ = u + Jᵀ(JJᵀ)⁻¹(ẋ_d - J u)``, ``u = k (q_p - θ)``: ``J⁺ẋ_d + N u``."""
    u = k * (qp - q)
    w = np.linalg.solve(J @ J.T, dxd - J @ u)
    return u + J.T @ w, u, w


@njit(cache=True)
def _cosine(c, a, w, phase, t):
    arg = w * t + phase
    co, si = np.cos(arg), np.sin(arg)
    return c + a * co, -a * w * si, -a * w * w * co


@njit(cache=True)
def _newton(parents, R, p, axes, frame, point, q, xd, qp, posture, max_iter):
    """Damped Newton onto ``x(θ) = xd`` from ``q`` (in place); with ``posture`` also the
    null-space step toward ``qp``. Converged when the residual (and with ``posture`` the
    step) is below the tolerance after at least one step; then it takes one step more.
    Returns (iterations used, the residual before the last step); ``max_iter`` used means
    it did not converge."""
    n = q.shape[0]
    pos, J, dJ = np.empty(3), np.empty((3, n)), np.empty((3, n))
    zero = np.zeros(n)
    step = np.empty(n)
    lam2 = IK_DAMPING * IK_DAMPING
    res = np.inf
    for it in range(max_iter):
        tool_jacobian(parents, R, p, axes, frame, point, q, zero, pos, J, dJ)
        e = xd - pos
        res = np.sqrt(e @ e)
        _damped_step(J, e, lam2, step)
        if posture:  # + N (q_p - θ), N = I - J⁺J undamped: the fixed point has e = 0
            d = qp - q
            step += d - J.T @ np.linalg.solve(J @ J.T, J @ d)
        size = np.sqrt(step @ step)
        if it > 0 and res < IK_TOLERANCE and (not posture or size < IK_TOLERANCE):
            q += step  # one more: quadratic convergence takes the residual to rounding
            return it, res
        if not np.isfinite(size):
            return max_iter, np.inf
        if size > IK_MAX_STEP:
            step *= IK_MAX_STEP / size
        q += step
    tool_jacobian(parents, R, p, axes, frame, point, q, zero, pos, J, dJ)
    e = xd - pos
    return max_iter, np.sqrt(e @ e)


@njit(cache=True)
def _ik_path(parents, R, p, axes, frame, point, c, a, w, phase, t, q0, qp, k, q, dq, ddq):
    """θd, θ̇d, θ̈d at the times ``t`` into ``q, dq, ddq`` (len(t), n), from ``q0`` (on
    the path at t[0]). Returns (status, sample, value): status 0 done, 1 near a
    singularity (value σ_min/σ_max), 2 Newton did not converge (value: residual, m)."""
    K, n = q.shape
    pos, J, dJ = np.empty(3), np.empty((3, n)), np.empty((3, n))
    zero = np.zeros(n)
    th = q0.copy()
    for i in range(K):
        if i > 0:  # RK4 from t[i-1] to t[i] in m equal steps, then Newton onto x_d(t[i])
            m = max(1, int(np.ceil((t[i] - t[i - 1]) / IK_SUBSTEP - 1e-9)))
            h = (t[i] - t[i - 1]) / m
            for s in range(m):
                t0 = t[i - 1] + s * h
                kk = np.zeros((4, n))
                for r in range(4):
                    cr = 0.0 if r == 0 else (0.5 if r < 3 else 1.0)
                    y = th + cr * h * kk[r - 1] if r > 0 else th
                    tool_jacobian(parents, R, p, axes, frame, point, y, zero, pos, J, dJ)
                    _, dx, _ = _cosine(c, a, w, phase, t0 + cr * h)
                    kk[r] = _rate(J, dx, y, qp, k)[0]
                th = th + h / 6.0 * (kk[0] + 2.0 * kk[1] + 2.0 * kk[2] + kk[3])
            if not np.all(np.isfinite(th)):
                return 1, i, 0.0
            xd, _, _ = _cosine(c, a, w, phase, t[i])
            it, res = _newton(parents, R, p, axes, frame, point, th, xd, qp, False, 20)
            if it == 20:
                return 2, i, res
        tool_jacobian(parents, R, p, axes, frame, point, th, zero, pos, J, dJ)
        sv = np.sqrt(np.maximum(np.linalg.eigvalsh(J @ J.T), 0.0))
        if not sv[0] >= IK_SINGULAR * sv[2]:
            return 1, i, sv[0]
        _, dx, ddx = _cosine(c, a, w, phase, t[i])
        v, u, wv = _rate(J, dx, th, qp, k)
        tool_jacobian(parents, R, p, axes, frame, point, th, v, pos, J, dJ)
        # d/dt of θ̇ = u + Jᵀ w with (JJᵀ) w = ẋ_d - J u and u̇ = -k θ̇
        du = -k * v
        rhs = ddx - dJ @ u - J @ du - (dJ @ J.T + J @ dJ.T) @ wv
        dw = np.linalg.solve(J @ J.T, rhs)
        q[i] = th
        dq[i] = v
        ddq[i] = du + dJ.T @ wv + J.T @ dw
    return 0, K, 0.0


@njit(cache=True)
def _closest(parents, R, p, axes, frame, point, c, a, w, phase, t, q0, qp, first, last):
    """From ``q0``, damped Newton (warm-started) toward x_d at samples first..last: the
    first sample whose best residual stays above 1e-6 m and that residual, else (-1, 0)."""
    th = q0.copy()
    for i in range(first, last):
        xd, _, _ = _cosine(c, a, w, phase, t[i])
        best = np.inf
        best_q = th.copy()
        lam = 1e-2
        for _ in range(10):  # Levenberg–Marquardt-like: λ down from 1e-2 m/rad
            trial = best_q.copy()
            n = trial.shape[0]
            pos, J, dJ = np.empty(3), np.empty((3, n)), np.empty((3, n))
            step = np.empty(n)
            for _ in range(30):
                tool_jacobian(parents, R, p, axes, frame, point, trial, np.zeros(n), pos, J, dJ)
                e = xd - pos
                r = np.sqrt(e @ e)
                if r < best:
                    best, best_q = r, trial.copy()
                _damped_step(J, e, lam * lam, step)
                size = np.sqrt(step @ step)
                if size > IK_MAX_STEP:
                    step *= IK_MAX_STEP / size
                trial += step
            lam *= 0.3
            if best < 1e-9:
                break
        if best > 1e-6:
            return i, best
        th = best_q
    return -1, 0.0
