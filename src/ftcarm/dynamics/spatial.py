"""Spatial algebra and kinematics of kinematic trees of revolute joints (Numba kernels).

Everything here is a Numba ``njit`` function over plain arrays, like
:mod:`ftcarm.dynamics.dh`: the small helpers the recursive dynamics of
:mod:`ftcarm.dynamics.rnea` are written in (``inline="always"``: they compile into its
kernels) and the tree's kinematics (``forward_kinematics``, ``tool_jacobian``).
The arm is the packed arrays of :class:`ftcarm.model.tree.ArmModel` (``model.arrays()``):

- ``parents``  (n,) int64: parent joint of joint i, -1 for the base; ``parents[i] < i``
- ``R``, ``p`` (n, 3, 3), (n, 3): placement of joint frame i in its parent's
  frame at q = 0 (``x_parent = R x_i + p``)
- ``axes``     (n, 3): unit rotation axis of joint i, in joint frame i
- ``mass``     (n,), ``com`` (n, 3), ``inertia`` (n, 3, 3): the body joint i
  moves: mass, centre of mass and rotational inertia about the centre of mass,
  all in joint frame i
- ``armature`` (n,): reflected rotor inertia, added to M's diagonal
- ``gravity``  (3,): gravitational acceleration in the base frame

Joint i turns its frame about ``axes[i]`` through the frame's origin, so the
pose of frame i in its parent's is ``(R_i Rot(axes[i], q_i), p_i)``.

Spatial algebra in local frames (Featherstone, *Rigid Body Dynamics
Algorithms*, 2008, ch. 2): a motion vector is ``(omega, v)`` (angular, then the
linear velocity of the body point at the frame origin), a force vector
``(n, f)`` (moment about the origin, then force), both in the coordinates of
the frame they belong to. For the transform from parent frame λ to frame i with
E = ``R_i Rot(axes[i], q_i)`` (λ ← i) and r = ``p_i``:

    omega_i = E^T omega_λ,      v_i = E^T (v_λ + omega_λ x r)        (motion)
    f_λ = E f_i,                n_λ = E n_i + r x f_λ                 (force)

A body's spatial inertia about its frame origin, with h = m c and
I_o = I_c + m (|c|² 1 - c c^T), acts as ``I (omega, v) = (I_o omega + h x v,
m v - h x omega)``. The cross products are ``(w, u) x (w', u') = (w x w',
w x u' + u x w')`` and ``(w, u) x* (n, f) = (w x n + u x f, w x f)``. The motion
subspace of joint i is ``S_i = (axes[i], 0)``.

Kinematics, in the base (world) frame: ``forward_kinematics`` gives every joint
frame's pose ``(oR_k, o_k)``; ``tool_jacobian`` the tool point ``o_k + oR_k t`` of
frame k, its linear Jacobian ``J_j = z_j x (p - o_j)`` for the joints j on the path
from the base to k (0 elsewhere) and ``dJ/dt``, column by column
``(omega_j x z_j) x (p - o_j) + z_j x (dp - do_j)``.

Numba's on-disk cache checks a function's own file only: after editing a helper
here, touch ``rnea.py`` so that its cached kernels are compiled again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_CACHE = True
_INLINE = "always"


# ---------------------------------------------------------------- small helpers


@njit(cache=_CACHE, inline=_INLINE)
def cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=_CACHE, inline=_INLINE)
def local_rotations(R, axes, q, E):
    """``E[i] = R[i] Rot(axes[i], q[i])`` (Rodrigues' formula)."""
    n = q.shape[0]
    for i in range(n):
        x, y, z = axes[i, 0], axes[i, 1], axes[i, 2]
        c = np.cos(q[i])
        s = np.sin(q[i])
        u = 1.0 - c
        r00, r01, r02 = c + u * x * x, u * x * y - s * z, u * x * z + s * y
        r10, r11, r12 = u * x * y + s * z, c + u * y * y, u * y * z - s * x
        r20, r21, r22 = u * x * z - s * y, u * y * z + s * x, c + u * z * z
        for a in range(3):
            P0, P1, P2 = R[i, a, 0], R[i, a, 1], R[i, a, 2]
            E[i, a, 0] = P0 * r00 + P1 * r10 + P2 * r20
            E[i, a, 1] = P0 * r01 + P1 * r11 + P2 * r21
            E[i, a, 2] = P0 * r02 + P1 * r12 + P2 * r22


@njit(cache=_CACHE, inline=_INLINE)
def body_inertias(mass, com, inertia, Io, h):
    """``h = m c`` and ``I_o = I_c + m (|c|² 1 - c c^T)``: inertia about the frame origin."""
    n = mass.shape[0]
    for i in range(n):
        m = mass[i]
        c0, c1, c2 = com[i, 0], com[i, 1], com[i, 2]
        h[i, 0], h[i, 1], h[i, 2] = m * c0, m * c1, m * c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        for a in range(3):
            for b in range(3):
                Io[i, a, b] = inertia[i, a, b] - m * com[i, a] * com[i, b]
            Io[i, a, a] += m * cc


@njit(cache=_CACHE, inline=_INLINE)
def motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2):
    """Motion vector (w, u) of the parent frame, in frame i's coordinates."""
    x0, x1, x2 = cross(w0, w1, w2, p[i, 0], p[i, 1], p[i, 2])
    u0, u1, u2 = u0 + x0, u1 + x1, u2 + x2
    e = E[i]
    return (
        e[0, 0] * w0 + e[1, 0] * w1 + e[2, 0] * w2,
        e[0, 1] * w0 + e[1, 1] * w1 + e[2, 1] * w2,
        e[0, 2] * w0 + e[1, 2] * w1 + e[2, 2] * w2,
        e[0, 0] * u0 + e[1, 0] * u1 + e[2, 0] * u2,
        e[0, 1] * u0 + e[1, 1] * u1 + e[2, 1] * u2,
        e[0, 2] * u0 + e[1, 2] * u1 + e[2, 2] * u2,
    )


@njit(cache=_CACHE, inline=_INLINE)
def force_to_parent(E, p, i, n0, n1, n2, f0, f1, f2):
    """Force vector (n, f) of frame i, in its parent's coordinates."""
    e = E[i]
    g0 = e[0, 0] * f0 + e[0, 1] * f1 + e[0, 2] * f2
    g1 = e[1, 0] * f0 + e[1, 1] * f1 + e[1, 2] * f2
    g2 = e[2, 0] * f0 + e[2, 1] * f1 + e[2, 2] * f2
    x0, x1, x2 = cross(p[i, 0], p[i, 1], p[i, 2], g0, g1, g2)
    return (
        e[0, 0] * n0 + e[0, 1] * n1 + e[0, 2] * n2 + x0,
        e[1, 0] * n0 + e[1, 1] * n1 + e[1, 2] * n2 + x1,
        e[2, 0] * n0 + e[2, 1] * n1 + e[2, 2] * n2 + x2,
        g0,
        g1,
        g2,
    )


@njit(cache=_CACHE, inline=_INLINE)
def inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2):
    """Spatial inertia of body i times the motion vector (w, u): a force vector."""
    I = Io[i]
    h0, h1, h2 = h[i, 0], h[i, 1], h[i, 2]
    m = mass[i]
    a0, a1, a2 = cross(h0, h1, h2, u0, u1, u2)
    b0, b1, b2 = cross(h0, h1, h2, w0, w1, w2)
    return (
        I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2 + a0,
        I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2 + a1,
        I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2 + a2,
        m * u0 - b0,
        m * u1 - b1,
        m * u2 - b2,
    )


@njit(cache=_CACHE, inline=_INLINE)
def cross_force(w0, w1, w2, u0, u1, u2, n0, n1, n2, f0, f1, f2):
    """``(w, u) x* (n, f) = (w x n + u x f, w x f)``."""
    a0, a1, a2 = cross(w0, w1, w2, n0, n1, n2)
    b0, b1, b2 = cross(u0, u1, u2, f0, f1, f2)
    c0, c1, c2 = cross(w0, w1, w2, f0, f1, f2)
    return a0 + b0, a1 + b1, a2 + b2, c0, c1, c2


@njit(cache=_CACHE, inline=_INLINE)
def velocities(parents, p, axes, E, dq, V):
    """Body velocities ``V_i = X_i V_λ + S_i dq_i`` (frame i)."""
    n = dq.shape[0]
    for i in range(n):
        k = parents[i]
        if k < 0:
            w0 = w1 = w2 = u0 = u1 = u2 = 0.0
        else:
            w0, w1, w2, u0, u1, u2 = motion_to_child(
                E, p, i, V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]
            )
        V[i, 0] = w0 + axes[i, 0] * dq[i]
        V[i, 1] = w1 + axes[i, 1] * dq[i]
        V[i, 2] = w2 + axes[i, 2] * dq[i]
        V[i, 3] = u0
        V[i, 4] = u1
        V[i, 5] = u2


@njit(cache=_CACHE, inline=_INLINE)
def backward(parents, p, axes, E, F, tau):
    """``tau_i = S_i^T F_i`` and ``F_λ += X_i^T F_i``, leaves to base (F is summed in place)."""
    n = tau.shape[0]
    for i in range(n - 1, -1, -1):
        tau[i] = axes[i, 0] * F[i, 0] + axes[i, 1] * F[i, 1] + axes[i, 2] * F[i, 2]
        k = parents[i]
        if k >= 0:
            n0, n1, n2, f0, f1, f2 = force_to_parent(
                E, p, i, F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5]
            )
            F[k, 0] += n0
            F[k, 1] += n1
            F[k, 2] += n2
            F[k, 3] += f0
            F[k, 4] += f1
            F[k, 5] += f2


# ---------------------------------------------------------------- kinematics


@njit(cache=_CACHE)
def forward_kinematics(parents, R, p, axes, q, oR, op):
    """Pose of every joint frame in the base frame: ``oR`` (n, 3, 3), ``op`` (n, 3)."""
    n = q.shape[0]
    E = np.empty((n, 3, 3))
    local_rotations(R, axes, q, E)
    for i in range(n):
        k = parents[i]
        if k < 0:
            for a in range(3):
                op[i, a] = p[i, a]
                for b in range(3):
                    oR[i, a, b] = E[i, a, b]
        else:
            for a in range(3):
                op[i, a] = op[k, a] + oR[k, a, 0] * p[i, 0] + oR[k, a, 1] * p[i, 1]
                op[i, a] += oR[k, a, 2] * p[i, 2]
                for b in range(3):
                    oR[i, a, b] = (
                        oR[k, a, 0] * E[i, 0, b]
                        + oR[k, a, 1] * E[i, 1, b]
                        + oR[k, a, 2] * E[i, 2, b]
                    )


@njit(cache=_CACHE)
def tool_jacobian(parents, R, p, axes, frame, point, q, dq, pos, J, dJ):
    """Tool point ``pos`` (3,) of ``point`` in joint frame ``frame``, its linear Jacobian
    ``J`` (3, n) and ``dJ = dJ/dt`` along dq (3, n); ``dJ @ dq`` is ``dJ/dt dq``."""
    n = q.shape[0]
    oR = np.empty((n, 3, 3))
    op = np.empty((n, 3))
    forward_kinematics(parents, R, p, axes, q, oR, op)
    # world angular velocity and origin velocity of every frame
    om = np.zeros((n, 3))
    vo = np.zeros((n, 3))
    z = np.empty((n, 3))
    for i in range(n):
        for a in range(3):
            z[i, a] = oR[i, a, 0] * axes[i, 0] + oR[i, a, 1] * axes[i, 1] + oR[i, a, 2] * axes[i, 2]
        k = parents[i]
        if k >= 0:
            r0, r1, r2 = op[i, 0] - op[k, 0], op[i, 1] - op[k, 1], op[i, 2] - op[k, 2]
            x0, x1, x2 = cross(om[k, 0], om[k, 1], om[k, 2], r0, r1, r2)
            vo[i, 0], vo[i, 1], vo[i, 2] = vo[k, 0] + x0, vo[k, 1] + x1, vo[k, 2] + x2
            for a in range(3):
                om[i, a] = om[k, a]
        for a in range(3):
            om[i, a] += z[i, a] * dq[i]
    f = frame
    for a in range(3):
        pos[a] = op[f, a] + oR[f, a, 0] * point[0] + oR[f, a, 1] * point[1] + oR[f, a, 2] * point[2]
    r0, r1, r2 = pos[0] - op[f, 0], pos[1] - op[f, 1], pos[2] - op[f, 2]
    x0, x1, x2 = cross(om[f, 0], om[f, 1], om[f, 2], r0, r1, r2)
    dp0, dp1, dp2 = vo[f, 0] + x0, vo[f, 1] + x1, vo[f, 2] + x2
    J[:, :] = 0.0
    dJ[:, :] = 0.0
    j = f
    while j >= 0:
        r0, r1, r2 = pos[0] - op[j, 0], pos[1] - op[j, 1], pos[2] - op[j, 2]
        J[0, j], J[1, j], J[2, j] = cross(z[j, 0], z[j, 1], z[j, 2], r0, r1, r2)
        dz0, dz1, dz2 = cross(om[j, 0], om[j, 1], om[j, 2], z[j, 0], z[j, 1], z[j, 2])
        a0, a1, a2 = cross(dz0, dz1, dz2, r0, r1, r2)
        u0, u1, u2 = dp0 - vo[j, 0], dp1 - vo[j, 1], dp2 - vo[j, 2]
        b0, b1, b2 = cross(z[j, 0], z[j, 1], z[j, 2], u0, u1, u2)
        dJ[0, j], dJ[1, j], dJ[2, j] = a0 + b0, a1 + b1, a2 + b2
        j = parents[j]


@njit(cache=_CACHE)
def tool_jacobian_batch(parents, R, p, axes, frame, point, q, dq, pos, J, dJ):
    for b in range(q.shape[0]):
        tool_jacobian(parents, R, p, axes, frame, point, q[b], dq[b], pos[b], J[b], dJ[b])
