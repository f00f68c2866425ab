"""Compiled kinematics and dynamics kernels for serial chains of revolute joints.

Everything here is a Numba ``njit`` function over plain arrays, so the same
code serves one state from Python, a batch from Python, and the closed loop in
:mod:`ftcarm.codegen.template`. The arm is described by the arrays of :class:`ArmArrays`
(see :mod:`ftcarm.model.dh`):

- ``dh``      (n, 4): standard DH rows ``[a, alpha, d, offset]``,
  ``T_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)``
- ``mass``    (n,)
- ``com``     (n, 3): centre of mass of link i in frame i
- ``inertia`` (n, 3, 3): inertia about the centre of mass, frame-i axes
- ``armature`` (n,): reflected rotor inertia, added to M's diagonal
- ``gravity`` (3,), ``tool`` (3,) (tool point in the last frame)

Conventions: joint j (0-based) turns about ``z[j]`` through ``o[j]``, the z
axis and origin of frame j-1 in the base frame. Link i is moved by joints
0..i. The geometric Jacobian columns of a point ``r`` on link i are
``z[j] x (r - o[j])`` (linear) and ``z[j]`` (angular) for j <= i.

Why hand-written and not Pinocchio: these kernels are called from inside
compiled loops (10^5 times a run, batched over thousands of runs), where a
Python-level call into Pinocchio would cost more than the arithmetic. They are
tested against Pinocchio at random states (tests/test_dynamics_pinocchio.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_CACHE = True
# Numba-level inlining of the small helpers of the hot path: it lets Numba drop the
# reference counting of every array passed between them (about 2x on mass_and_bias_ws,
# benchmarks/bench_sim.py), at some compile time.
_INLINE = "always"


@njit(cache=_CACHE)
def make_workspace(n):
    """Scratch arrays for the allocation-free kernels (``*_ws``), one set per thread."""
    return (
        np.empty((n + 1, 3, 3)),  # R: frame rotations
        np.empty((n + 1, 3)),  # o: frame origins
        np.empty((n, 3)),  # c: link COMs, base frame
        np.empty((n, 3, 3)),  # Iw: link inertias, base axes
        np.empty((n, 3, n)),  # Jv: COM Jacobians
        np.empty((n, 3)),  # f: m (a_c - g) per link
        np.empty((n, 3)),  # tw: I alpha + w x I w per link
        np.empty((3, n)),  # dJ: one Jacobian derivative
        np.empty((n, n, n)),  # dM: mass-matrix derivatives
    )


@njit(cache=_CACHE, inline=_INLINE)
def frames(dh, q, R, o):
    """Forward kinematics: rotations ``R`` (n+1, 3, 3) and origins ``o`` (n+1, 3).

    ``R[0], o[0]`` is the base frame; ``R[i], o[i]`` is frame i (link i's).
    """
    n = dh.shape[0]
    R[0, :, :] = 0.0
    R[0, 0, 0] = 1.0
    R[0, 1, 1] = 1.0
    R[0, 2, 2] = 1.0
    o[0, :] = 0.0
    for i in range(n):
        a = dh[i, 0]
        ca = np.cos(dh[i, 1])
        sa = np.sin(dh[i, 1])
        d = dh[i, 2]
        th = q[i] + dh[i, 3]
        ct = np.cos(th)
        st = np.sin(th)
        # Local rotation Rz(th) Rx(alpha) and translation (a ct, a st, d).
        L00, L01, L02 = ct, -st * ca, st * sa
        L10, L11, L12 = st, ct * ca, -ct * sa
        L20, L21, L22 = 0.0, sa, ca
        tx, ty, tz = a * ct, a * st, d
        for r in range(3):
            P0, P1, P2 = R[i, r, 0], R[i, r, 1], R[i, r, 2]
            R[i + 1, r, 0] = P0 * L00 + P1 * L10 + P2 * L20
            R[i + 1, r, 1] = P0 * L01 + P1 * L11 + P2 * L21
            R[i + 1, r, 2] = P0 * L02 + P1 * L12 + P2 * L22
            o[i + 1, r] = o[i, r] + P0 * tx + P1 * ty + P2 * tz


@njit(cache=_CACHE, inline=_INLINE)
def _link_state(dh, com, inertia, q, R, o, c, Iw):
    """Frames plus each link's world COM ``c`` (n, 3) and world inertia ``Iw`` (n, 3, 3)."""
    n = dh.shape[0]
    frames(dh, q, R, o)
    for i in range(n):
        Ri = R[i + 1]
        Ii = inertia[i]
        for r in range(3):
            c[i, r] = (
                o[i + 1, r] + Ri[r, 0] * com[i, 0] + Ri[r, 1] * com[i, 1] + Ri[r, 2] * com[i, 2]
            )
        # Iw = Ri I Ri^T, row by row: t = Ri[r, :] I, then Iw[r, s] = t . Ri[s, :]
        for r in range(3):
            t0 = Ri[r, 0] * Ii[0, 0] + Ri[r, 1] * Ii[1, 0] + Ri[r, 2] * Ii[2, 0]
            t1 = Ri[r, 0] * Ii[0, 1] + Ri[r, 1] * Ii[1, 1] + Ri[r, 2] * Ii[2, 1]
            t2 = Ri[r, 0] * Ii[0, 2] + Ri[r, 1] * Ii[1, 2] + Ri[r, 2] * Ii[2, 2]
            for s in range(3):
                Iw[i, r, s] = t0 * Ri[s, 0] + t1 * Ri[s, 1] + t2 * Ri[s, 2]


@njit(cache=_CACHE, inline=_INLINE)
def _point_jacobian(R, o, p0, p1, p2, last, J):
    """Linear Jacobian (3, n) of the point ``(p0, p1, p2)`` on link ``last`` (0-based)."""
    n = J.shape[1]
    for j in range(n):
        if j <= last:
            z0, z1, z2 = R[j, 0, 2], R[j, 1, 2], R[j, 2, 2]
            v0, v1, v2 = p0 - o[j, 0], p1 - o[j, 1], p2 - o[j, 2]
            J[0, j] = z1 * v2 - z2 * v1
            J[1, j] = z2 * v0 - z0 * v2
            J[2, j] = z0 * v1 - z1 * v0
        else:
            J[0, j] = 0.0
            J[1, j] = 0.0
            J[2, j] = 0.0


@njit(cache=_CACHE)
def _point_jacobian_dq(R, o, p0, p1, p2, last, k, dJ):
    """Derivative of the point Jacobian (3, n) with respect to q_k."""
    dJ[:, :] = 0.0
    if k > last:
        return
    k0, k1, k2 = R[k, 0, 2], R[k, 1, 2], R[k, 2, 2]
    for j in range(last + 1):
        z0, z1, z2 = R[j, 0, 2], R[j, 1, 2], R[j, 2, 2]
        if k <= j:
            # Both z_j and (point - o_j) rotate about axis k:
            # d/dq_k [z_j x v] = (z_k x z_j) x v + z_j x (z_k x v), v = point - o_j
            v0, v1, v2 = p0 - o[j, 0], p1 - o[j, 1], p2 - o[j, 2]
            a0, a1, a2 = k1 * z2 - k2 * z1, k2 * z0 - k0 * z2, k0 * z1 - k1 * z0
            w0, w1, w2 = k1 * v2 - k2 * v1, k2 * v0 - k0 * v2, k0 * v1 - k1 * v0
            dJ[0, j] = (a1 * v2 - a2 * v1) + (z1 * w2 - z2 * w1)
            dJ[1, j] = (a2 * v0 - a0 * v2) + (z2 * w0 - z0 * w2)
            dJ[2, j] = (a0 * v1 - a1 * v0) + (z0 * w1 - z1 * w0)
        else:
            # Only the point moves: d(point)/dq_k = z_k x (point - o_k).
            v0, v1, v2 = p0 - o[k, 0], p1 - o[k, 1], p2 - o[k, 2]
            w0, w1, w2 = k1 * v2 - k2 * v1, k2 * v0 - k0 * v2, k0 * v1 - k1 * v0
            dJ[0, j] = z1 * w2 - z2 * w1
            dJ[1, j] = z2 * w0 - z0 * w2
            dJ[2, j] = z0 * w1 - z1 * w0


@njit(cache=_CACHE)
def _tool_point(dh, tool, q, R, o):
    n = dh.shape[0]
    frames(dh, q, R, o)
    p = np.empty(3)
    for r in range(3):
        p[r] = o[n, r] + R[n, r, 0] * tool[0] + R[n, r, 1] * tool[1] + R[n, r, 2] * tool[2]
    return p


@njit(cache=_CACHE)
def tool_position(dh, tool, q, out):
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    out[:] = _tool_point(dh, tool, q, R, o)


@njit(cache=_CACHE)
def tool_jacobian(dh, tool, q, dq, p, J, dJ):
    """Tool point position ``p`` (3,), Jacobian ``J`` (3, n) and its time derivative ``dJ``."""
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    p[:] = _tool_point(dh, tool, q, R, o)
    _point_jacobian(R, o, p[0], p[1], p[2], n - 1, J)
    dJ[:, :] = 0.0
    tmp = np.empty((3, n))
    for k in range(n):
        if dq[k] != 0.0:
            _point_jacobian_dq(R, o, p[0], p[1], p[2], n - 1, k, tmp)
            for r in range(3):
                for j in range(n):
                    dJ[r, j] += tmp[r, j] * dq[k]


@njit(cache=_CACHE, inline=_INLINE)
def _link_jacobians(R, o, c, Jv):
    n = c.shape[0]
    for i in range(n):
        _point_jacobian(R, o, c[i, 0], c[i, 1], c[i, 2], i, Jv[i])


@njit(cache=_CACHE, inline=_INLINE)
def _assemble_mass(R, mass, Iw, armature, Jv, M):
    n = mass.shape[0]
    M[:, :] = 0.0
    for i in range(n):
        m = mass[i]
        I = Iw[i]
        for a in range(i + 1):
            za0, za1, za2 = R[a, 0, 2], R[a, 1, 2], R[a, 2, 2]
            Iza0 = I[0, 0] * za0 + I[0, 1] * za1 + I[0, 2] * za2
            Iza1 = I[1, 0] * za0 + I[1, 1] * za1 + I[1, 2] * za2
            Iza2 = I[2, 0] * za0 + I[2, 1] * za1 + I[2, 2] * za2
            for b in range(a, i + 1):
                val = m * (
                    Jv[i, 0, a] * Jv[i, 0, b]
                    + Jv[i, 1, a] * Jv[i, 1, b]
                    + Jv[i, 2, a] * Jv[i, 2, b]
                )
                val += R[b, 0, 2] * Iza0 + R[b, 1, 2] * Iza1 + R[b, 2, 2] * Iza2
                M[a, b] += val
    for a in range(n):
        M[a, a] += armature[a]
        for b in range(a + 1, n):
            M[b, a] = M[a, b]


@njit(cache=_CACHE, inline=_INLINE)
def _bias_from_state(R, o, c, Iw, mass, gvec, dq, h, f, tw):
    """``h = C(q, dq) dq + G(q)`` from the link state, in O(n^2), without allocating.

    Outward recursion for each link's angular velocity w, angular acceleration
    al and COM acceleration at zero joint acceleration, then
    ``h_j = z_j . sum_{i >= j} [(c_i - o_j) x m_i (a_ci - g) + Iw_i al_i + w_i x Iw_i w_i]``.
    """
    n = mass.shape[0]
    w0 = w1 = w2 = 0.0  # angular velocity of the current link
    l0 = l1 = l2 = 0.0  # its angular acceleration (zero ddq)
    a0 = a1 = a2 = 0.0  # acceleration of its joint origin o_i
    for i in range(n):
        z0, z1, z2 = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        v = dq[i]
        # al += w_prev x z dq_i; w += z dq_i
        l0 += (w1 * z2 - w2 * z1) * v
        l1 += (w2 * z0 - w0 * z2) * v
        l2 += (w0 * z1 - w1 * z0) * v
        w0 += z0 * v
        w1 += z1 * v
        w2 += z2 * v
        # COM: a_o + al x r + w x (w x r), r = c_i - o_i (o_i lies on the joint axis)
        r0, r1, r2 = c[i, 0] - o[i, 0], c[i, 1] - o[i, 1], c[i, 2] - o[i, 2]
        u0, u1, u2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
        m = mass[i]
        f[i, 0] = m * (a0 + (l1 * r2 - l2 * r1) + (w1 * u2 - w2 * u1) - gvec[0])
        f[i, 1] = m * (a1 + (l2 * r0 - l0 * r2) + (w2 * u0 - w0 * u2) - gvec[1])
        f[i, 2] = m * (a2 + (l0 * r1 - l1 * r0) + (w0 * u1 - w1 * u0) - gvec[2])
        I = Iw[i]
        y0 = I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2
        y1 = I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2
        y2 = I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2
        tw[i, 0] = I[0, 0] * l0 + I[0, 1] * l1 + I[0, 2] * l2 + (w1 * y2 - w2 * y1)
        tw[i, 1] = I[1, 0] * l0 + I[1, 1] * l1 + I[1, 2] * l2 + (w2 * y0 - w0 * y2)
        tw[i, 2] = I[2, 0] * l0 + I[2, 1] * l1 + I[2, 2] * l2 + (w0 * y1 - w1 * y0)
        # advance the origin acceleration to o_{i+1}, a point of link i
        r0, r1, r2 = o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2]
        u0, u1, u2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
        a0 += (l1 * r2 - l2 * r1) + (w1 * u2 - w2 * u1)
        a1 += (l2 * r0 - l0 * r2) + (w2 * u0 - w0 * u2)
        a2 += (l0 * r1 - l1 * r0) + (w0 * u1 - w1 * u0)
    for j in range(n):
        s0 = s1 = s2 = 0.0
        for i in range(j, n):
            r0, r1, r2 = c[i, 0] - o[j, 0], c[i, 1] - o[j, 1], c[i, 2] - o[j, 2]
            s0 += (r1 * f[i, 2] - r2 * f[i, 1]) + tw[i, 0]
            s1 += (r2 * f[i, 0] - r0 * f[i, 2]) + tw[i, 1]
            s2 += (r0 * f[i, 1] - r1 * f[i, 0]) + tw[i, 2]
        h[j] = R[j, 0, 2] * s0 + R[j, 1, 2] * s1 + R[j, 2, 2] * s2


@njit(cache=_CACHE, inline=_INLINE)
def mass_and_bias_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, h, ws):
    """M(q) and ``h = C(q, dq) dq + G(q)`` from one kinematics pass; no allocation."""
    R, o, c, Iw, Jv, f, tw, _dJ, _dM = ws
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _assemble_mass(R, mass, Iw, armature, Jv, M)
    _bias_from_state(R, o, c, Iw, mass, gvec, dq, h, f, tw)


@njit(cache=_CACHE, _nrt=False)  # allocates nothing: no reference counts
def controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws):
    """M(q), the Christoffel C(q, dq) and G(q) from one kinematics pass; no allocation."""
    R, o, c, Iw, Jv, f, tw, dJ, dM = ws
    n = dh.shape[0]
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _assemble_mass(R, mass, Iw, armature, Jv, M)
    for i in range(n):
        dJ[0, i] = 0.0  # reuse dJ's first row as a zero velocity
    _bias_from_state(R, o, c, Iw, mass, gvec, dJ[0], G, f, tw)
    _mass_matrix_derivatives(R, o, c, mass, Iw, Jv, dJ, dM)
    _christoffel(dM, dq, C)


@njit(cache=_CACHE)
def mass_matrix(dh, mass, com, inertia, armature, q, M):
    """Joint-space inertia M(q) (n, n), armature on the diagonal."""
    R, o, c, Iw, Jv, _f, _tw, _dJ, _dM = make_workspace(dh.shape[0])
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _assemble_mass(R, mass, Iw, armature, Jv, M)


@njit(cache=_CACHE)
def gravity(dh, mass, com, gvec, q, G):
    """Gravity torque G(q) (n,): the generalized force needed to hold the arm still."""
    n = dh.shape[0]
    _gravity_into(dh, mass, com, gvec, q, G, np.empty((n + 1, 3, 3)), np.empty((n + 1, 3)))


@njit(cache=_CACHE, _nrt=False)  # allocates nothing: no reference counts
def gravity_ws(dh, mass, com, gvec, q, G, ws):
    """:func:`gravity` on the frames of a :func:`make_workspace`; no allocation."""
    _gravity_into(dh, mass, com, gvec, q, G, ws[0], ws[1])


@njit(cache=_CACHE, inline=_INLINE)
def _gravity_into(dh, mass, com, gvec, q, G, R, o):
    n = dh.shape[0]
    frames(dh, q, R, o)
    G[:] = 0.0
    for i in range(n):
        cw0 = (
            o[i + 1, 0]
            + R[i + 1, 0, 0] * com[i, 0]
            + R[i + 1, 0, 1] * com[i, 1]
            + R[i + 1, 0, 2] * com[i, 2]
        )
        cw1 = (
            o[i + 1, 1]
            + R[i + 1, 1, 0] * com[i, 0]
            + R[i + 1, 1, 1] * com[i, 1]
            + R[i + 1, 1, 2] * com[i, 2]
        )
        cw2 = (
            o[i + 1, 2]
            + R[i + 1, 2, 0] * com[i, 0]
            + R[i + 1, 2, 1] * com[i, 1]
            + R[i + 1, 2, 2] * com[i, 2]
        )
        f0, f1, f2 = mass[i] * gvec[0], mass[i] * gvec[1], mass[i] * gvec[2]
        for j in range(i + 1):
            # G_j -= (z_j x (c_i - o_j)) . m g  =  z_j . ((c_i - o_j) x m g)
            r0, r1, r2 = cw0 - o[j, 0], cw1 - o[j, 1], cw2 - o[j, 2]
            G[j] -= (
                R[j, 0, 2] * (r1 * f2 - r2 * f1)
                + R[j, 1, 2] * (r2 * f0 - r0 * f2)
                + R[j, 2, 2] * (r0 * f1 - r1 * f0)
            )


@njit(cache=_CACHE)
def _mass_matrix_derivatives(R, o, c, mass, Iw, Jv, dJv, dM):
    """dM[k] = dM/dq_k (n, n, n), analytically from the Jacobian derivatives."""
    n = mass.shape[0]
    dM[:, :, :] = 0.0
    for k in range(n):
        k0, k1, k2 = R[k, 0, 2], R[k, 1, 2], R[k, 2, 2]
        for i in range(k, n):  # only links moved by joint k
            _point_jacobian_dq(R, o, c[i, 0], c[i, 1], c[i, 2], i, k, dJv)
            m = mass[i]
            I = Iw[i]
            for a in range(i + 1):
                za0, za1, za2 = R[a, 0, 2], R[a, 1, 2], R[a, 2, 2]
                # dz_a/dq_k = z_k x z_a if k < a else 0
                da0 = da1 = da2 = 0.0
                if k < a:
                    da0, da1, da2 = k1 * za2 - k2 * za1, k2 * za0 - k0 * za2, k0 * za1 - k1 * za0
                for b in range(a, i + 1):
                    zb0, zb1, zb2 = R[b, 0, 2], R[b, 1, 2], R[b, 2, 2]
                    db0 = db1 = db2 = 0.0
                    if k < b:
                        db0, db1, db2 = (
                            k1 * zb2 - k2 * zb1,
                            k2 * zb0 - k0 * zb2,
                            k0 * zb1 - k1 * zb0,
                        )
                    val = 0.0
                    for r in range(3):
                        val += m * (dJv[r, a] * Jv[i, r, b] + Jv[i, r, a] * dJv[r, b])
                    # d(z_a . Iw z_b)/dq_k with dIw = S(z_k) Iw - Iw S(z_k):
                    # = dz_a . Iw z_b + z_a . Iw dz_b + (z_k x z_a) . Iw z_b + z_a . Iw (z_b x z_k)
                    # where the rotation terms use the full axes (the frame of link i rotates).
                    ya0, ya1, ya2 = k1 * za2 - k2 * za1, k2 * za0 - k0 * za2, k0 * za1 - k1 * za0
                    yb0, yb1, yb2 = k1 * zb2 - k2 * zb1, k2 * zb0 - k0 * zb2, k0 * zb1 - k1 * zb0
                    Izb0 = I[0, 0] * zb0 + I[0, 1] * zb1 + I[0, 2] * zb2
                    Izb1 = I[1, 0] * zb0 + I[1, 1] * zb1 + I[1, 2] * zb2
                    Izb2 = I[2, 0] * zb0 + I[2, 1] * zb1 + I[2, 2] * zb2
                    Ida0 = I[0, 0] * (db0 - yb0) + I[0, 1] * (db1 - yb1) + I[0, 2] * (db2 - yb2)
                    Ida1 = I[1, 0] * (db0 - yb0) + I[1, 1] * (db1 - yb1) + I[1, 2] * (db2 - yb2)
                    Ida2 = I[2, 0] * (db0 - yb0) + I[2, 1] * (db1 - yb1) + I[2, 2] * (db2 - yb2)
                    val += (da0 - ya0) * Izb0 + (da1 - ya1) * Izb1 + (da2 - ya2) * Izb2
                    val += za0 * Ida0 + za1 * Ida1 + za2 * Ida2
                    dM[k, a, b] += val
        for a in range(n):
            for b in range(a + 1, n):
                dM[k, b, a] = dM[k, a, b]


@njit(cache=_CACHE)
def _christoffel(dM, dq, C):
    n = dq.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * dq[k]
            C[i, j] = 0.5 * acc


@njit(cache=_CACHE)
def coriolis_matrix(dh, mass, com, inertia, q, dq, C):
    """Coriolis matrix C(q, dq) (n, n) from the Christoffel symbols of the first kind.

    ``C[i, j] = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k``; with this
    choice ``dM/dt - 2C`` is skew-symmetric (the paper's Property 2).
    """
    R, o, c, Iw, Jv, _f, _tw, dJ, dM = make_workspace(dh.shape[0])
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _mass_matrix_derivatives(R, o, c, mass, Iw, Jv, dJ, dM)
    _christoffel(dM, dq, C)


@njit(cache=_CACHE)
def bias_forces(dh, mass, com, inertia, gvec, q, dq, h):
    """Velocity-product plus gravity torques, ``h = C(q, dq) dq + G(q)``, in O(n^2).

    This is what the plant needs; it avoids building C.
    """
    R, o, c, Iw, _Jv, f, tw, _dJ, _dM = make_workspace(dh.shape[0])
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _bias_from_state(R, o, c, Iw, mass, gvec, dq, h, f, tw)


# ---------------------------------------------------------------- batch forms
# One state of shape (n,) or a batch of shape (B, n); the dynamics batch loops run
# in parallel over B. The kinematics ones stay serial: the reference builds on them
# at every scenario load, and a parallel kernel costs seconds to compile for
# microseconds of work.


@njit(cache=_CACHE, parallel=True)
def mass_matrix_batch(dh, mass, com, inertia, armature, q, M):
    for b in prange(q.shape[0]):
        mass_matrix(dh, mass, com, inertia, armature, q[b], M[b])


@njit(cache=_CACHE, parallel=True)
def coriolis_matrix_batch(dh, mass, com, inertia, q, dq, C):
    for b in prange(q.shape[0]):
        coriolis_matrix(dh, mass, com, inertia, q[b], dq[b], C[b])


@njit(cache=_CACHE, parallel=True)
def gravity_batch(dh, mass, com, gvec, q, G):
    for b in prange(q.shape[0]):
        gravity(dh, mass, com, gvec, q[b], G[b])


@njit(cache=_CACHE, parallel=True)
def bias_forces_batch(dh, mass, com, inertia, gvec, q, dq, h):
    for b in prange(q.shape[0]):
        bias_forces(dh, mass, com, inertia, gvec, q[b], dq[b], h[b])


@njit(cache=_CACHE)
def tool_position_batch(dh, tool, q, out):
    for b in range(q.shape[0]):
        tool_position(dh, tool, q[b], out[b])


@njit(cache=_CACHE)
def tool_jacobian_batch(dh, tool, q, dq, p, J, dJ):
    for b in range(q.shape[0]):
        tool_jacobian(dh, tool, q[b], dq[b], p[b], J[b], dJ[b])
