"""Compiled kinematics and dynamics kernels for serial chains of revolute joints.

Everything here is a Numba ``njit`` function over plain arrays, so the same
code serves one state from Python, a batch from Python, and the closed loop in
:mod:`ftcarm._loop`. The arm is described by the arrays of :class:`ArmArrays`
(see :mod:`ftcarm.arm`):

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


@njit(cache=_CACHE)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=_CACHE)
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


@njit(cache=_CACHE)
def _link_state(dh, com, inertia, q, R, o, c, Iw):
    """Frames plus each link's world COM ``c`` (n, 3) and world inertia ``Iw`` (n, 3, 3)."""
    n = dh.shape[0]
    frames(dh, q, R, o)
    for i in range(n):
        Ri = R[i + 1]
        for r in range(3):
            c[i, r] = (
                o[i + 1, r] + Ri[r, 0] * com[i, 0] + Ri[r, 1] * com[i, 1] + Ri[r, 2] * com[i, 2]
            )
        # Iw = Ri I Ri^T
        tmp = np.empty((3, 3))
        for r in range(3):
            for s in range(3):
                tmp[r, s] = (
                    Ri[r, 0] * inertia[i, 0, s]
                    + Ri[r, 1] * inertia[i, 1, s]
                    + Ri[r, 2] * inertia[i, 2, s]
                )
        for r in range(3):
            for s in range(3):
                Iw[i, r, s] = tmp[r, 0] * Ri[s, 0] + tmp[r, 1] * Ri[s, 1] + tmp[r, 2] * Ri[s, 2]


@njit(cache=_CACHE)
def _point_jacobian(R, o, point, last, J):
    """Linear Jacobian (3, n) of a point on link ``last`` (0-based)."""
    n = J.shape[1]
    v = np.empty(3)
    col = np.empty(3)
    for j in range(n):
        if j <= last:
            for r in range(3):
                v[r] = point[r] - o[j, r]
            _cross(R[j, :, 2], v, col)
            J[0, j] = col[0]
            J[1, j] = col[1]
            J[2, j] = col[2]
        else:
            J[0, j] = 0.0
            J[1, j] = 0.0
            J[2, j] = 0.0


@njit(cache=_CACHE)
def _point_jacobian_dq(R, o, point, last, k, dJ):
    """Derivative of the point Jacobian (3, n) with respect to q_k."""
    dJ[:, :] = 0.0
    if k > last:
        return
    zk = R[k, :, 2]
    v = np.empty(3)
    w = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    zkxzj = np.empty(3)
    for j in range(last + 1):
        zj = R[j, :, 2]
        if k <= j:
            # Both z_j and (point - o_j) rotate about axis k.
            for r in range(3):
                v[r] = point[r] - o[j, r]
            _cross(zk, zj, zkxzj)
            _cross(zkxzj, v, t1)
            _cross(zk, v, w)
            _cross(zj, w, t2)
            for r in range(3):
                dJ[r, j] = t1[r] + t2[r]
        else:
            # Only the point moves: d(point)/dq_k = z_k x (point - o_k).
            for r in range(3):
                v[r] = point[r] - o[k, r]
            _cross(zk, v, w)
            _cross(zj, w, t2)
            for r in range(3):
                dJ[r, j] = t2[r]


@njit(cache=_CACHE)
def tool_position(dh, tool, q, out):
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    frames(dh, q, R, o)
    for r in range(3):
        out[r] = o[n, r] + R[n, r, 0] * tool[0] + R[n, r, 1] * tool[1] + R[n, r, 2] * tool[2]


@njit(cache=_CACHE)
def tool_jacobian(dh, tool, q, dq, p, J, dJ):
    """Tool point position ``p`` (3,), Jacobian ``J`` (3, n) and its time derivative ``dJ``."""
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    frames(dh, q, R, o)
    for r in range(3):
        p[r] = o[n, r] + R[n, r, 0] * tool[0] + R[n, r, 1] * tool[1] + R[n, r, 2] * tool[2]
    _point_jacobian(R, o, p, n - 1, J)
    dJ[:, :] = 0.0
    tmp = np.empty((3, n))
    for k in range(n):
        if dq[k] != 0.0:
            _point_jacobian_dq(R, o, p, n - 1, k, tmp)
            for r in range(3):
                for j in range(n):
                    dJ[r, j] += tmp[r, j] * dq[k]


@njit(cache=_CACHE)
def _link_jacobians(R, o, c, Jv):
    n = c.shape[0]
    for i in range(n):
        _point_jacobian(R, o, c[i], i, Jv[i])


@njit(cache=_CACHE)
def mass_matrix(dh, mass, com, inertia, armature, q, M):
    """Joint-space inertia M(q) (n, n), armature on the diagonal."""
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    c = np.empty((n, 3))
    Iw = np.empty((n, 3, 3))
    Jv = np.empty((n, 3, n))
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _assemble_mass(R, mass, Iw, armature, Jv, M)


@njit(cache=_CACHE)
def _assemble_mass(R, mass, Iw, armature, Jv, M):
    n = mass.shape[0]
    M[:, :] = 0.0
    for i in range(n):
        m = mass[i]
        I = Iw[i]
        for a in range(i + 1):
            za = R[a, :, 2]
            Iza0 = I[0, 0] * za[0] + I[0, 1] * za[1] + I[0, 2] * za[2]
            Iza1 = I[1, 0] * za[0] + I[1, 1] * za[1] + I[1, 2] * za[2]
            Iza2 = I[2, 0] * za[0] + I[2, 1] * za[1] + I[2, 2] * za[2]
            for b in range(a, i + 1):
                zb = R[b, :, 2]
                val = m * (
                    Jv[i, 0, a] * Jv[i, 0, b]
                    + Jv[i, 1, a] * Jv[i, 1, b]
                    + Jv[i, 2, a] * Jv[i, 2, b]
                )
                val += zb[0] * Iza0 + zb[1] * Iza1 + zb[2] * Iza2
                M[a, b] += val
    for a in range(n):
        M[a, a] += armature[a]
        for b in range(a + 1, n):
            M[b, a] = M[a, b]


@njit(cache=_CACHE)
def gravity(dh, mass, com, gvec, q, G):
    """Gravity torque G(q) (n,): the generalized force needed to hold the arm still."""
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    frames(dh, q, R, o)
    G[:] = 0.0
    cw = np.empty(3)
    v = np.empty(3)
    col = np.empty(3)
    for i in range(n):
        for r in range(3):
            cw[r] = (
                o[i + 1, r]
                + R[i + 1, r, 0] * com[i, 0]
                + R[i + 1, r, 1] * com[i, 1]
                + R[i + 1, r, 2] * com[i, 2]
            )
        for j in range(i + 1):
            for r in range(3):
                v[r] = cw[r] - o[j, r]
            _cross(R[j, :, 2], v, col)
            G[j] -= mass[i] * (col[0] * gvec[0] + col[1] * gvec[1] + col[2] * gvec[2])


@njit(cache=_CACHE)
def _mass_matrix_derivatives(R, o, c, mass, Iw, Jv, dM):
    """dM[k] = dM/dq_k (n, n, n), analytically from the Jacobian derivatives."""
    n = mass.shape[0]
    dM[:, :, :] = 0.0
    dJv = np.empty((3, n))
    dI = np.empty((3, 3))
    for k in range(n):
        for i in range(k, n):  # only links moved by joint k
            _point_jacobian_dq(R, o, c[i], i, k, dJv)
            m = mass[i]
            I = Iw[i]
            zk = R[k, :, 2]
            # dIw/dq_k = S(z_k) Iw - Iw S(z_k)
            for r in range(3):
                for s in range(3):
                    # (S(z) I)[r, s] = (z x I[:, s])[r]
                    r1 = (r + 1) % 3
                    r2 = (r + 2) % 3
                    s1 = (s + 1) % 3
                    s2 = (s + 2) % 3
                    SzI = zk[r1] * I[r2, s] - zk[r2] * I[r1, s]
                    ISz = I[r, s2] * zk[s1] - I[r, s1] * zk[s2]
                    dI[r, s] = SzI + ISz
            for a in range(i + 1):
                za = R[a, :, 2]
                # dz_a/dq_k = z_k x z_a if k < a else 0
                dza0 = 0.0
                dza1 = 0.0
                dza2 = 0.0
                if k < a:
                    dza0 = zk[1] * za[2] - zk[2] * za[1]
                    dza1 = zk[2] * za[0] - zk[0] * za[2]
                    dza2 = zk[0] * za[1] - zk[1] * za[0]
                for b in range(a, i + 1):
                    zb = R[b, :, 2]
                    dzb0 = 0.0
                    dzb1 = 0.0
                    dzb2 = 0.0
                    if k < b:
                        dzb0 = zk[1] * zb[2] - zk[2] * zb[1]
                        dzb1 = zk[2] * zb[0] - zk[0] * zb[2]
                        dzb2 = zk[0] * zb[1] - zk[1] * zb[0]
                    val = 0.0
                    for r in range(3):
                        val += m * (dJv[r, a] * Jv[i, r, b] + Jv[i, r, a] * dJv[r, b])
                    dza = (dza0, dza1, dza2)
                    dzb = (dzb0, dzb1, dzb2)
                    for r in range(3):
                        for s in range(3):
                            val += (dza[r] * zb[s] + za[r] * dzb[s]) * I[r, s] + za[r] * zb[s] * dI[
                                r, s
                            ]
                    dM[k, a, b] += val
        for a in range(n):
            for b in range(a + 1, n):
                dM[k, b, a] = dM[k, a, b]


@njit(cache=_CACHE)
def coriolis_matrix(dh, mass, com, inertia, q, dq, C):
    """Coriolis matrix C(q, dq) (n, n) from the Christoffel symbols of the first kind.

    ``C[i, j] = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k``; with this
    choice ``dM/dt - 2C`` is skew-symmetric (the paper's Property 2).
    """
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    c = np.empty((n, 3))
    Iw = np.empty((n, 3, 3))
    Jv = np.empty((n, 3, n))
    dM = np.empty((n, n, n))
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    _link_jacobians(R, o, c, Jv)
    _mass_matrix_derivatives(R, o, c, mass, Iw, Jv, dM)
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * dq[k]
            C[i, j] = 0.5 * acc


@njit(cache=_CACHE)
def bias_forces(dh, mass, com, inertia, gvec, q, dq, h):
    """Velocity-product plus gravity torques, ``h = C(q, dq) dq + G(q)``, in O(n^2).

    Outward recursion for each link's angular velocity, angular acceleration and
    COM acceleration at zero joint acceleration, then ``h = sum_i Jv_i^T m_i (a_ci - g)
    + Jw_i^T (Iw_i alpha_i + omega_i x Iw_i omega_i)``. This is what the plant needs;
    it avoids building C.
    """
    n = dh.shape[0]
    R = np.empty((n + 1, 3, 3))
    o = np.empty((n + 1, 3))
    c = np.empty((n, 3))
    Iw = np.empty((n, 3, 3))
    _link_state(dh, com, inertia, q, R, o, c, Iw)
    w = np.zeros(3)  # angular velocity of the current frame
    al = np.zeros(3)  # its angular acceleration (zero ddq)
    ao = np.zeros(3)  # acceleration of its origin
    t = np.empty(3)
    u = np.empty(3)
    rr = np.empty(3)
    f = np.empty((n, 3))  # m (a_c - g) per link
    tau_w = np.empty((n, 3))  # Iw alpha + w x Iw w per link
    for i in range(n):
        z = R[i, :, 2]
        # new angular acceleration uses the previous angular velocity: al += w x z dq_i
        _cross(w, z, t)
        for r in range(3):
            al[r] += t[r] * dq[i]
            w[r] += z[r] * dq[i]
        # COM acceleration: a_o(i) + al x (c - o_i) + w x (w x (c - o_i)), o_i on the joint axis
        for r in range(3):
            rr[r] = c[i, r] - o[i, r]
        _cross(al, rr, t)
        _cross(w, rr, u)
        _cross(w, u, rr)
        for r in range(3):
            f[i, r] = mass[i] * (ao[r] + t[r] + rr[r] - gvec[r])
        I = Iw[i]
        for r in range(3):
            u[r] = I[r, 0] * w[0] + I[r, 1] * w[1] + I[r, 2] * w[2]
        _cross(w, u, t)
        for r in range(3):
            tau_w[i, r] = I[r, 0] * al[0] + I[r, 1] * al[1] + I[r, 2] * al[2] + t[r]
        # advance the origin acceleration to o_{i+1}
        for r in range(3):
            rr[r] = o[i + 1, r] - o[i, r]
        _cross(al, rr, t)
        _cross(w, rr, u)
        _cross(w, u, rr)
        for r in range(3):
            ao[r] += t[r] + rr[r]
    # h_j = sum_{i >= j} (z_j x (c_i - o_j)) . f_i + z_j . tau_w_i
    #     = z_j . sum_{i >= j} [ (c_i - o_j) x f_i + tau_w_i ]
    for j in range(n):
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for i in range(j, n):
            for r in range(3):
                rr[r] = c[i, r] - o[j, r]
            _cross(rr, f[i], t)
            acc0 += t[0] + tau_w[i, 0]
            acc1 += t[1] + tau_w[i, 1]
            acc2 += t[2] + tau_w[i, 2]
        h[j] = R[j, 0, 2] * acc0 + R[j, 1, 2] * acc1 + R[j, 2, 2] * acc2


# ---------------------------------------------------------------- batch forms
# One state of shape (n,) or a batch of shape (B, n); the batch loops run in
# parallel over B.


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


@njit(cache=_CACHE, parallel=True)
def tool_position_batch(dh, tool, q, out):
    for b in prange(q.shape[0]):
        tool_position(dh, tool, q[b], out[b])


@njit(cache=_CACHE, parallel=True)
def tool_jacobian_batch(dh, tool, q, dq, p, J, dJ):
    for b in prange(q.shape[0]):
        tool_jacobian(dh, tool, q[b], dq[b], p[b], J[b], dJ[b])
