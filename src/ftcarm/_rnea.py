"""Recursive kinematics and dynamics of kinematic trees of revolute joints (Numba kernels).

Everything here is a Numba ``njit`` function over plain arrays, like
:mod:`ftcarm._dynamics`, so the same code serves one state from Python, a batch
(the ``*_batch`` wrappers, ``prange`` over a leading axis) and a compiled loop
(the ``*_ws`` forms, which allocate nothing). The arm is the packed arrays of
:class:`ftcarm.tree.ArmModel` (``model.arrays()``):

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

Algorithms (Featherstone 2008 tables 5.1 and 6.2; Niemeyer and Slotine,
"Performance in adaptive manipulator control", IJRR 10(2), 1991):

- RNEA, ``rnea``: inverse dynamics ``M(q) ddq + C(q, dq) dq + G(q)``;
  ``bias_forces`` (ddq = 0) and ``gravity`` (dq = ddq = 0) are special cases.
  The base accelerates at ``-g``, which adds gravity to every body.
- CRBA, ``mass_matrix``: composite inertias ``I^c_i = I_i + sum_children
  X^T I^c X``, then ``M_ij = S_j^T X... I^c_i S_i`` up the path to the base,
  plus the armature on the diagonal.
- Niemeyer–Slotine, ``ns_torque``: ``M(q) a + C(q, dq) v + G(q)`` for any v,
  with a C for which ``dM/dt - 2C`` is skew-symmetric. With body velocities
  ``V_i`` (from dq) and reference velocities ``W_i`` (from v),

      W_i  = X_i W_λ + S_i v_i
      dW_i = X_i dW_λ + S_i a_i + V_i x (S_i v_i),         dW_base = (0, -g)
      f_i  = I_i dW_i + 1/2 [V_i x* (I_i W_i) - I_i (V_i x W_i) + W_i x* (I_i V_i)]
      tau_i = S_i^T f_i,   f_λ += X_i^T f_i                (leaves to base)

  which is ``sum_i J_i^T (I_i (J_i a + dJ_i v) + B_i(V_i) J_i v)`` with
  ``B(V) W = 1/2 [V x* I W - I (V x W) + W x* I V]``: the Christoffel-consistent
  factorisation that Pinocchio's ``computeCoriolisMatrix`` also builds (there
  in world frame). With v = dq it is RNEA (B(V) V = V x* I V). dM/dt - 2C is
  skew because ``dI/dt - 2B(V) = -(I V)x̄*`` is (``W -> W x* (I V)``).
- ``coriolis_matrix``: C's column j is the Niemeyer–Slotine torque at v = e_j,
  a = 0, g = 0, whose forward pass touches j's subtree alone (W and dW are zero
  elsewhere) and shares ``I_i V_i`` with the other columns: O(n²) in all, n(n+1)/2
  body passes on a chain.
- ``tool_jacobian``: the tool point ``o_k + oR_k t`` of frame k, its linear
  Jacobian ``J_j = z_j x (p - o_j)`` for the joints j on the path from the base
  to k (0 elsewhere) and ``dJ/dt``, column by column
  ``(omega_j x z_j) x (p - o_j) + z_j x (dp - do_j)`` (world frame).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_CACHE = True
_INLINE = "always"


@njit(cache=_CACHE)
def make_workspace(n):
    """Scratch arrays for the allocation-free kernels (``*_ws``), one set per thread."""
    return (
        np.empty((n, 3, 3)),  # E: rotation of frame i in its parent's (λ <- i) at q
        np.empty((n, 3, 3)),  # Io: body inertia about the frame origin
        np.empty((n, 3)),  # h: mass x centre of mass, frame i
        np.empty((n, 6)),  # V: body velocities
        np.empty((n, 6)),  # W: reference velocities
        np.empty((n, 6)),  # dW: reference accelerations
        np.empty((n, 6)),  # F: body forces, summed over subtrees on the way in
        np.empty((n, 3, 3)),  # cI: composite rotational inertia (CRBA)
        np.empty((n, 3)),  # ch: composite first moment (CRBA)
        np.empty(n),  # cm: composite mass (CRBA)
        np.empty(n),  # e: unit vector / zero vector for C's columns
        np.empty(n),  # t: one column of C
        np.empty((n, 6)),  # IV: I_i V_i, shared by C's columns
    )


# ---------------------------------------------------------------- small helpers


@njit(cache=_CACHE, inline=_INLINE)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=_CACHE, inline=_INLINE)
def _local_rotations(R, axes, q, E):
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
def _body_inertias(mass, com, inertia, Io, h):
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
def _motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2):
    """Motion vector (w, u) of the parent frame, in frame i's coordinates."""
    x0, x1, x2 = _cross(w0, w1, w2, p[i, 0], p[i, 1], p[i, 2])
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
def _force_to_parent(E, p, i, n0, n1, n2, f0, f1, f2):
    """Force vector (n, f) of frame i, in its parent's coordinates."""
    e = E[i]
    g0 = e[0, 0] * f0 + e[0, 1] * f1 + e[0, 2] * f2
    g1 = e[1, 0] * f0 + e[1, 1] * f1 + e[1, 2] * f2
    g2 = e[2, 0] * f0 + e[2, 1] * f1 + e[2, 2] * f2
    x0, x1, x2 = _cross(p[i, 0], p[i, 1], p[i, 2], g0, g1, g2)
    return (
        e[0, 0] * n0 + e[0, 1] * n1 + e[0, 2] * n2 + x0,
        e[1, 0] * n0 + e[1, 1] * n1 + e[1, 2] * n2 + x1,
        e[2, 0] * n0 + e[2, 1] * n1 + e[2, 2] * n2 + x2,
        g0,
        g1,
        g2,
    )


@njit(cache=_CACHE, inline=_INLINE)
def _inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2):
    """Spatial inertia of body i times the motion vector (w, u): a force vector."""
    I = Io[i]
    h0, h1, h2 = h[i, 0], h[i, 1], h[i, 2]
    m = mass[i]
    a0, a1, a2 = _cross(h0, h1, h2, u0, u1, u2)
    b0, b1, b2 = _cross(h0, h1, h2, w0, w1, w2)
    return (
        I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2 + a0,
        I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2 + a1,
        I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2 + a2,
        m * u0 - b0,
        m * u1 - b1,
        m * u2 - b2,
    )


@njit(cache=_CACHE, inline=_INLINE)
def _cross_force(w0, w1, w2, u0, u1, u2, n0, n1, n2, f0, f1, f2):
    """``(w, u) x* (n, f) = (w x n + u x f, w x f)``."""
    a0, a1, a2 = _cross(w0, w1, w2, n0, n1, n2)
    b0, b1, b2 = _cross(u0, u1, u2, f0, f1, f2)
    c0, c1, c2 = _cross(w0, w1, w2, f0, f1, f2)
    return a0 + b0, a1 + b1, a2 + b2, c0, c1, c2


@njit(cache=_CACHE, inline=_INLINE)
def _velocities(parents, p, axes, E, dq, V):
    """Body velocities ``V_i = X_i V_λ + S_i dq_i`` (frame i)."""
    n = dq.shape[0]
    for i in range(n):
        k = parents[i]
        if k < 0:
            w0 = w1 = w2 = u0 = u1 = u2 = 0.0
        else:
            w0, w1, w2, u0, u1, u2 = _motion_to_child(
                E, p, i, V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]
            )
        V[i, 0] = w0 + axes[i, 0] * dq[i]
        V[i, 1] = w1 + axes[i, 1] * dq[i]
        V[i, 2] = w2 + axes[i, 2] * dq[i]
        V[i, 3] = u0
        V[i, 4] = u1
        V[i, 5] = u2


@njit(cache=_CACHE, inline=_INLINE)
def _backward(parents, p, axes, E, F, tau):
    """``tau_i = S_i^T F_i`` and ``F_λ += X_i^T F_i``, leaves to base (F is summed in place)."""
    n = tau.shape[0]
    for i in range(n - 1, -1, -1):
        tau[i] = axes[i, 0] * F[i, 0] + axes[i, 1] * F[i, 1] + axes[i, 2] * F[i, 2]
        k = parents[i]
        if k >= 0:
            n0, n1, n2, f0, f1, f2 = _force_to_parent(
                E, p, i, F[i, 0], F[i, 1], F[i, 2], F[i, 3], F[i, 4], F[i, 5]
            )
            F[k, 0] += n0
            F[k, 1] += n1
            F[k, 2] += n2
            F[k, 3] += f0
            F[k, 4] += f1
            F[k, 5] += f2


@njit(cache=_CACHE, inline=_INLINE)
def _rnea_pass(parents, p, axes, E, mass, Io, h, gvec, dq, ddq, V, A, F, tau):
    """RNEA (Featherstone table 5.1): ``tau = M ddq + C dq + G`` given ``E`` and the inertias."""
    n = dq.shape[0]
    for i in range(n):
        k = parents[i]
        if k < 0:
            w0 = w1 = w2 = u0 = u1 = u2 = 0.0
            b0 = b1 = b2 = 0.0
            c0, c1, c2 = -gvec[0], -gvec[1], -gvec[2]
        else:
            w0, w1, w2, u0, u1, u2 = V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]
            b0, b1, b2, c0, c1, c2 = A[k, 0], A[k, 1], A[k, 2], A[k, 3], A[k, 4], A[k, 5]
        w0, w1, w2, u0, u1, u2 = _motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2)
        b0, b1, b2, c0, c1, c2 = _motion_to_child(E, p, i, b0, b1, b2, c0, c1, c2)
        s0, s1, s2 = axes[i, 0] * dq[i], axes[i, 1] * dq[i], axes[i, 2] * dq[i]
        # a_i = X a_λ + S ddq + v_i x S dq (v_i x S dq = v_λ' x S dq: S dq x S dq = 0)
        x0, x1, x2 = _cross(w0, w1, w2, s0, s1, s2)
        y0, y1, y2 = _cross(u0, u1, u2, s0, s1, s2)
        w0, w1, w2 = w0 + s0, w1 + s1, w2 + s2
        b0 += x0 + axes[i, 0] * ddq[i]
        b1 += x1 + axes[i, 1] * ddq[i]
        b2 += x2 + axes[i, 2] * ddq[i]
        c0, c1, c2 = c0 + y0, c1 + y1, c2 + y2
        V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, u0, u1, u2
        A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = b0, b1, b2, c0, c1, c2
        # f_i = I a_i + v_i x* I v_i
        n0, n1, n2, f0, f1, f2 = _inertia_times(Io, h, mass, i, b0, b1, b2, c0, c1, c2)
        m0, m1, m2, g0, g1, g2 = _inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2)
        z0, z1, z2, z3, z4, z5 = _cross_force(w0, w1, w2, u0, u1, u2, m0, m1, m2, g0, g1, g2)
        F[i, 0], F[i, 1], F[i, 2] = n0 + z0, n1 + z1, n2 + z2
        F[i, 3], F[i, 4], F[i, 5] = f0 + z3, f1 + z4, f2 + z5
    _backward(parents, p, axes, E, F, tau)


@njit(cache=_CACHE, inline=_INLINE)
def _ns_body(Io, h, mass, i, V, w0, w1, w2, u0, u1, u2, b0, b1, b2, c0, c1, c2, IV, W, dW, F):
    """Body i of a Niemeyer–Slotine pass: stores ``W_i = (w, u)``, ``dW_i = (b, c)`` and
    ``f_i = I dW + 1/2 [V x* (I W) - I (V x W) + W x* (I V)]`` for the body velocity
    ``V_i``, given ``IV = I_i V_i`` (six values)."""
    Vw0, Vw1, Vw2 = V[i, 0], V[i, 1], V[i, 2]
    Vu0, Vu1, Vu2 = V[i, 3], V[i, 4], V[i, 5]
    W[i, 0], W[i, 1], W[i, 2], W[i, 3], W[i, 4], W[i, 5] = w0, w1, w2, u0, u1, u2
    dW[i, 0], dW[i, 1], dW[i, 2], dW[i, 3], dW[i, 4], dW[i, 5] = b0, b1, b2, c0, c1, c2
    n0, n1, n2, f0, f1, f2 = _inertia_times(Io, h, mass, i, b0, b1, b2, c0, c1, c2)
    m0, m1, m2, g0, g1, g2 = _inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2)
    z0, z1, z2, z3, z4, z5 = _cross_force(Vw0, Vw1, Vw2, Vu0, Vu1, Vu2, m0, m1, m2, g0, g1, g2)
    # V x W (motion cross)
    r0, r1, r2 = _cross(Vw0, Vw1, Vw2, w0, w1, w2)
    t0, t1, t2 = _cross(Vw0, Vw1, Vw2, u0, u1, u2)
    q0, q1, q2 = _cross(Vu0, Vu1, Vu2, w0, w1, w2)
    m0, m1, m2, g0, g1, g2 = _inertia_times(Io, h, mass, i, r0, r1, r2, t0 + q0, t1 + q1, t2 + q2)
    z0, z1, z2, z3, z4, z5 = z0 - m0, z1 - m1, z2 - m2, z3 - g0, z4 - g1, z5 - g2
    p0, p1, p2, p3, p4, p5 = IV
    y0, y1, y2, y3, y4, y5 = _cross_force(w0, w1, w2, u0, u1, u2, p0, p1, p2, p3, p4, p5)
    F[i, 0] = n0 + 0.5 * (z0 + y0)
    F[i, 1] = n1 + 0.5 * (z1 + y1)
    F[i, 2] = n2 + 0.5 * (z2 + y2)
    F[i, 3] = f0 + 0.5 * (z3 + y3)
    F[i, 4] = f1 + 0.5 * (z4 + y4)
    F[i, 5] = f2 + 0.5 * (z5 + y5)


@njit(cache=_CACHE, inline=_INLINE)
def _ns_pass(parents, p, axes, E, mass, Io, h, g0_, g1_, g2_, V, v, a, W, dW, F, tau):
    """Niemeyer–Slotine: ``tau = M a + C(q, dq) v + G`` given ``E``, the inertias and the
    body velocities ``V``; the base accelerates at ``(-g0_, -g1_, -g2_)``."""
    n = v.shape[0]
    for i in range(n):
        k = parents[i]
        if k < 0:
            w0 = w1 = w2 = u0 = u1 = u2 = 0.0
            b0 = b1 = b2 = 0.0
            c0, c1, c2 = -g0_, -g1_, -g2_
        else:
            w0, w1, w2, u0, u1, u2 = W[k, 0], W[k, 1], W[k, 2], W[k, 3], W[k, 4], W[k, 5]
            b0, b1, b2 = dW[k, 0], dW[k, 1], dW[k, 2]
            c0, c1, c2 = dW[k, 3], dW[k, 4], dW[k, 5]
        w0, w1, w2, u0, u1, u2 = _motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2)
        b0, b1, b2, c0, c1, c2 = _motion_to_child(E, p, i, b0, b1, b2, c0, c1, c2)
        s0, s1, s2 = axes[i, 0] * v[i], axes[i, 1] * v[i], axes[i, 2] * v[i]
        Vw0, Vw1, Vw2 = V[i, 0], V[i, 1], V[i, 2]
        Vu0, Vu1, Vu2 = V[i, 3], V[i, 4], V[i, 5]
        # dW_i = X dW_λ + S a_i + V_i x (S v_i)
        x0, x1, x2 = _cross(Vw0, Vw1, Vw2, s0, s1, s2)
        y0, y1, y2 = _cross(Vu0, Vu1, Vu2, s0, s1, s2)
        b0 += x0 + axes[i, 0] * a[i]
        b1 += x1 + axes[i, 1] * a[i]
        b2 += x2 + axes[i, 2] * a[i]
        c0, c1, c2 = c0 + y0, c1 + y1, c2 + y2
        w0, w1, w2 = w0 + s0, w1 + s1, w2 + s2
        IV = _inertia_times(Io, h, mass, i, Vw0, Vw1, Vw2, Vu0, Vu1, Vu2)
        _ns_body(Io, h, mass, i, V, w0, w1, w2, u0, u1, u2, b0, b1, b2, c0, c1, c2, IV, W, dW, F)
    _backward(parents, p, axes, E, F, tau)


@njit(cache=_CACHE, inline=_INLINE)
def _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M):
    """CRBA (Featherstone table 6.2): composite inertias leaves to base, then M row by row."""
    n = mass.shape[0]
    for i in range(n):
        cm[i] = mass[i]
        for a in range(3):
            ch[i, a] = h[i, a]
            for b in range(3):
                cI[i, a, b] = Io[i, a, b]
    M[:, :] = 0.0
    for i in range(n - 1, -1, -1):
        # F = I^c_i S_i = (cI a, -ch x a)
        x, y, z = axes[i, 0], axes[i, 1], axes[i, 2]
        n0 = cI[i, 0, 0] * x + cI[i, 0, 1] * y + cI[i, 0, 2] * z
        n1 = cI[i, 1, 0] * x + cI[i, 1, 1] * y + cI[i, 1, 2] * z
        n2 = cI[i, 2, 0] * x + cI[i, 2, 1] * y + cI[i, 2, 2] * z
        f0, f1, f2 = _cross(x, y, z, ch[i, 0], ch[i, 1], ch[i, 2])
        M[i, i] = x * n0 + y * n1 + z * n2 + armature[i]
        j = i
        while parents[j] >= 0:
            n0, n1, n2, f0, f1, f2 = _force_to_parent(E, p, j, n0, n1, n2, f0, f1, f2)
            j = parents[j]
            val = axes[j, 0] * n0 + axes[j, 1] * n1 + axes[j, 2] * n2
            M[i, j] = val
            M[j, i] = val
        k = parents[i]
        if k >= 0:
            # composite inertia of i, moved to the parent's frame and origin:
            # I' = E I E^T + (2 h'.r + m|r|²) 1 - (h' r^T + r h'^T) - m r r^T, h' = E h
            e = E[i]
            m = cm[i]
            r0, r1, r2 = p[i, 0], p[i, 1], p[i, 2]
            hh0 = e[0, 0] * ch[i, 0] + e[0, 1] * ch[i, 1] + e[0, 2] * ch[i, 2]
            hh1 = e[1, 0] * ch[i, 0] + e[1, 1] * ch[i, 1] + e[1, 2] * ch[i, 2]
            hh2 = e[2, 0] * ch[i, 0] + e[2, 1] * ch[i, 1] + e[2, 2] * ch[i, 2]
            d = 2.0 * (hh0 * r0 + hh1 * r1 + hh2 * r2) + m * (r0 * r0 + r1 * r1 + r2 * r2)
            hv = (hh0, hh1, hh2)
            rv = (r0, r1, r2)
            for a in range(3):
                # t = row a of E I
                t0 = e[a, 0] * cI[i, 0, 0] + e[a, 1] * cI[i, 1, 0] + e[a, 2] * cI[i, 2, 0]
                t1 = e[a, 0] * cI[i, 0, 1] + e[a, 1] * cI[i, 1, 1] + e[a, 2] * cI[i, 2, 1]
                t2 = e[a, 0] * cI[i, 0, 2] + e[a, 1] * cI[i, 1, 2] + e[a, 2] * cI[i, 2, 2]
                for b in range(3):
                    val = t0 * e[b, 0] + t1 * e[b, 1] + t2 * e[b, 2]
                    val -= hv[a] * rv[b] + rv[a] * hv[b] + m * rv[a] * rv[b]
                    cI[k, a, b] += val
                cI[k, a, a] += d
            ch[k, 0] += hh0 + m * r0
            ch[k, 1] += hh1 + m * r1
            ch[k, 2] += hh2 + m * r2
            cm[k] += m


# ---------------------------------------------------------------- dynamics, no allocation
# _nrt=False: these allocate nothing and their callers own every array, so Numba's
# reference counts (atomic, around each workspace view) are left out; they were a large
# part of a plant step (docs/performance.md). Nothing compiled so may return an array.


@njit(cache=_CACHE, _nrt=False)
def mass_matrix_ws(parents, R, p, axes, mass, com, inertia, armature, q, M, ws):
    """Joint-space inertia M(q) (n, n) by CRBA, armature on the diagonal; no allocation."""
    E, Io, h, _V, _W, _dW, _F, cI, ch, cm, _e, _t, _IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)


@njit(cache=_CACHE, _nrt=False)
def rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, q, dq, ddq, tau, ws):
    """Inverse dynamics ``tau = M(q) ddq + C(q, dq) dq + G(q)`` by RNEA (no armature term)."""
    E, Io, h, V, A, _dW, F, _cI, _ch, _cm, _e, _t, _IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, dq, ddq, V, A, F, tau)


@njit(cache=_CACHE, _nrt=False)
def mass_and_bias_ws(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, M, b, ws):
    """M(q) by CRBA and ``b = C(q, dq) dq + G(q)`` by RNEA from one kinematics pass."""
    E, Io, h, V, A, _dW, F, cI, ch, cm, e, _t, _IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)
    e[:] = 0.0
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, dq, e, V, A, F, b)


@njit(cache=_CACHE, _nrt=False)
def ns_torque_ws(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, v, a, tau, ws):
    """Niemeyer–Slotine ``tau = M(q) a + C(q, dq) v + G(q)`` (armature included in M)."""
    E, Io, h, V, W, dW, F, _cI, _ch, _cm, _e, _t, _IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _velocities(parents, p, axes, E, dq, V)
    _ns_pass(
        parents, p, axes, E, mass, Io, h, gravity[0], gravity[1], gravity[2], V, v, a, W, dW, F, tau
    )
    for i in range(tau.shape[0]):
        tau[i] += armature[i] * a[i]


@njit(cache=_CACHE, inline=_INLINE)
def _coriolis_columns(parents, p, axes, E, mass, Io, h, V, W, dW, F, IV, t, C):
    """C's column j as the NS torque at v = e_j, a = 0, no gravity, for the velocities V.

    With v = e_j, W and dW are zero outside j's subtree (a body's are its parent's,
    transformed, plus ``S_i v_i`` terms that vanish for i != j), and so is its force:
    the forward pass runs over the subtree alone (bodies j.. in topological order; ``t``
    flags them with 1.0, then holds the column), and ``I_i V_i``, the same for every
    column, is computed once into ``IV``. The arithmetic on the non-zero values is
    :func:`_ns_pass`'s, so the columns equal its results; a chain does n(n + 1)/2 body
    passes instead of n².
    """
    n = C.shape[0]
    for i in range(n):
        IV[i, 0], IV[i, 1], IV[i, 2], IV[i, 3], IV[i, 4], IV[i, 5] = _inertia_times(
            Io, h, mass, i, V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        )
    for j in range(n):
        for i in range(j):
            t[i] = 0.0
            F[i, :] = 0.0
        for i in range(j, n):
            k = parents[i]
            Vw0, Vw1, Vw2 = V[i, 0], V[i, 1], V[i, 2]
            Vu0, Vu1, Vu2 = V[i, 3], V[i, 4], V[i, 5]
            if i == j:  # W_j = S_j, dW_j = V_j x S_j
                t[i] = 1.0
                w0, w1, w2 = axes[i, 0], axes[i, 1], axes[i, 2]
                u0 = u1 = u2 = 0.0
                b0, b1, b2 = _cross(Vw0, Vw1, Vw2, w0, w1, w2)
                c0, c1, c2 = _cross(Vu0, Vu1, Vu2, w0, w1, w2)
            elif k >= j and t[k] == 1.0:  # in the subtree: the parent's, transformed
                t[i] = 1.0
                w0, w1, w2, u0, u1, u2 = _motion_to_child(
                    E, p, i, W[k, 0], W[k, 1], W[k, 2], W[k, 3], W[k, 4], W[k, 5]
                )
                b0, b1, b2, c0, c1, c2 = _motion_to_child(
                    E, p, i, dW[k, 0], dW[k, 1], dW[k, 2], dW[k, 3], dW[k, 4], dW[k, 5]
                )
            else:
                t[i] = 0.0
                F[i, :] = 0.0
                continue
            iv = (IV[i, 0], IV[i, 1], IV[i, 2], IV[i, 3], IV[i, 4], IV[i, 5])
            _ns_body(
                Io, h, mass, i, V, w0, w1, w2, u0, u1, u2, b0, b1, b2, c0, c1, c2, iv, W, dW, F
            )
        _backward(parents, p, axes, E, F, t)
        for i in range(n):
            C[i, j] = t[i]


@njit(cache=_CACHE, _nrt=False)
def coriolis_matrix_ws(parents, R, p, axes, mass, com, inertia, q, dq, C, ws):
    """Christoffel-consistent C(q, dq) (n, n): column j is the NS torque at v = e_j, a = 0."""
    E, Io, h, V, W, dW, F, _cI, _ch, _cm, _e, t, IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _velocities(parents, p, axes, E, dq, V)
    _coriolis_columns(parents, p, axes, E, mass, Io, h, V, W, dW, F, IV, t, C)


@njit(cache=_CACHE, _nrt=False)
def controller_terms_ws(
    parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, M, C, G, ws
):
    """M(q), the Christoffel-consistent C(q, dq) and G(q) from one kinematics pass."""
    E, Io, h, V, W, dW, F, cI, ch, cm, e, t, IV = ws
    _local_rotations(R, axes, q, E)
    _body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)
    e[:] = 0.0
    # gravity: RNEA at dq = ddq = 0 (NS at dq = v = a = 0 is the same arithmetic on
    # non-zero values, with twice the inertia products); V and W are its scratch
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, e, e, V, W, F, G)
    _velocities(parents, p, axes, E, dq, V)
    _coriolis_columns(parents, p, axes, E, mass, Io, h, V, W, dW, F, IV, t, C)


# ---------------------------------------------------------------- one state, allocating


@njit(cache=_CACHE)
def mass_matrix(parents, R, p, axes, mass, com, inertia, armature, q, M):
    """Joint-space inertia M(q) (n, n) by CRBA, armature on the diagonal."""
    mass_matrix_ws(
        parents, R, p, axes, mass, com, inertia, armature, q, M, make_workspace(q.shape[0])
    )


@njit(cache=_CACHE)
def bias_forces(parents, R, p, axes, mass, com, inertia, gravity, q, dq, b):
    """``b = C(q, dq) dq + G(q)`` by RNEA at zero joint acceleration."""
    ws = make_workspace(q.shape[0])
    z = ws[10]
    z[:] = 0.0
    rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, q, dq, z, b, ws)


@njit(cache=_CACHE)
def gravity_torque(parents, R, p, axes, mass, com, inertia, gravity, q, G):
    """``G(q)``: the torques that hold the arm still, by RNEA at dq = ddq = 0."""
    ws = make_workspace(q.shape[0])
    z = ws[10]
    z[:] = 0.0
    rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, q, z, z, G, ws)


@njit(cache=_CACHE)
def ns_torque(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, v, a, tau):
    """Niemeyer–Slotine ``M(q) a + C(q, dq) v + G(q)``, armature included in M."""
    ns_torque_ws(
        parents,
        R,
        p,
        axes,
        mass,
        com,
        inertia,
        armature,
        gravity,
        q,
        dq,
        v,
        a,
        tau,
        make_workspace(q.shape[0]),
    )


@njit(cache=_CACHE)
def coriolis_matrix(parents, R, p, axes, mass, com, inertia, q, dq, C):
    """Christoffel-consistent C(q, dq) (n, n), dM/dt - 2C skew-symmetric."""
    coriolis_matrix_ws(
        parents, R, p, axes, mass, com, inertia, q, dq, C, make_workspace(q.shape[0])
    )


# ---------------------------------------------------------------- kinematics


@njit(cache=_CACHE)
def forward_kinematics(parents, R, p, axes, q, oR, op):
    """Pose of every joint frame in the base frame: ``oR`` (n, 3, 3), ``op`` (n, 3)."""
    n = q.shape[0]
    E = np.empty((n, 3, 3))
    _local_rotations(R, axes, q, E)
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
            x0, x1, x2 = _cross(om[k, 0], om[k, 1], om[k, 2], r0, r1, r2)
            vo[i, 0], vo[i, 1], vo[i, 2] = vo[k, 0] + x0, vo[k, 1] + x1, vo[k, 2] + x2
            for a in range(3):
                om[i, a] = om[k, a]
        for a in range(3):
            om[i, a] += z[i, a] * dq[i]
    f = frame
    for a in range(3):
        pos[a] = op[f, a] + oR[f, a, 0] * point[0] + oR[f, a, 1] * point[1] + oR[f, a, 2] * point[2]
    r0, r1, r2 = pos[0] - op[f, 0], pos[1] - op[f, 1], pos[2] - op[f, 2]
    x0, x1, x2 = _cross(om[f, 0], om[f, 1], om[f, 2], r0, r1, r2)
    dp0, dp1, dp2 = vo[f, 0] + x0, vo[f, 1] + x1, vo[f, 2] + x2
    J[:, :] = 0.0
    dJ[:, :] = 0.0
    j = f
    while j >= 0:
        r0, r1, r2 = pos[0] - op[j, 0], pos[1] - op[j, 1], pos[2] - op[j, 2]
        J[0, j], J[1, j], J[2, j] = _cross(z[j, 0], z[j, 1], z[j, 2], r0, r1, r2)
        dz0, dz1, dz2 = _cross(om[j, 0], om[j, 1], om[j, 2], z[j, 0], z[j, 1], z[j, 2])
        a0, a1, a2 = _cross(dz0, dz1, dz2, r0, r1, r2)
        u0, u1, u2 = dp0 - vo[j, 0], dp1 - vo[j, 1], dp2 - vo[j, 2]
        b0, b1, b2 = _cross(z[j, 0], z[j, 1], z[j, 2], u0, u1, u2)
        dJ[0, j], dJ[1, j], dJ[2, j] = a0 + b0, a1 + b1, a2 + b2
        j = parents[j]


# ---------------------------------------------------------------- batches
# A leading batch axis B on q, dq, v, a and the outputs; prange over B.


@njit(cache=_CACHE, parallel=True)
def mass_matrix_batch(parents, R, p, axes, mass, com, inertia, armature, q, M):
    for b in prange(q.shape[0]):
        mass_matrix(parents, R, p, axes, mass, com, inertia, armature, q[b], M[b])


@njit(cache=_CACHE, parallel=True)
def bias_forces_batch(parents, R, p, axes, mass, com, inertia, gravity, q, dq, out):
    for b in prange(q.shape[0]):
        bias_forces(parents, R, p, axes, mass, com, inertia, gravity, q[b], dq[b], out[b])


@njit(cache=_CACHE, parallel=True)
def gravity_batch(parents, R, p, axes, mass, com, inertia, gravity, q, out):
    for b in prange(q.shape[0]):
        gravity_torque(parents, R, p, axes, mass, com, inertia, gravity, q[b], out[b])


@njit(cache=_CACHE, parallel=True)
def ns_torque_batch(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, v, a, out):
    for b in prange(q.shape[0]):
        ns_torque(
            parents,
            R,
            p,
            axes,
            mass,
            com,
            inertia,
            armature,
            gravity,
            q[b],
            dq[b],
            v[b],
            a[b],
            out[b],
        )


@njit(cache=_CACHE, parallel=True)
def coriolis_matrix_batch(parents, R, p, axes, mass, com, inertia, q, dq, C):
    for b in prange(q.shape[0]):
        coriolis_matrix(parents, R, p, axes, mass, com, inertia, q[b], dq[b], C[b])


@njit(cache=_CACHE)
def tool_jacobian_batch(parents, R, p, axes, frame, point, q, dq, pos, J, dJ):
    for b in range(q.shape[0]):
        tool_jacobian(parents, R, p, axes, frame, point, q[b], dq[b], pos[b], J[b], dJ[b])
