"""Recursive dynamics of kinematic trees of revolute joints (Numba kernels).

Everything here is a Numba ``njit`` function over plain arrays, like
:mod:`ftcarm.dynamics.dh`, so the same code serves one state from Python, a batch
(the ``*_batch`` wrappers, ``prange`` over a leading axis) and a compiled loop
(the ``*_ws`` forms, which allocate nothing). The arm is the packed arrays of
:class:`ftcarm.model.tree.ArmModel` (``model.arrays()``); :mod:`ftcarm.dynamics.spatial` says
what they hold and holds the spatial algebra (Featherstone 2008, ch. 2) the passes
here are written in, and the kinematics (``forward_kinematics``, ``tool_jacobian``).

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
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ftcarm.dynamics.spatial import (
    backward,
    body_inertias,
    cross,
    cross_force,
    force_to_parent,
    inertia_times,
    local_rotations,
    motion_to_child,
    velocities,
)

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


# ---------------------------------------------------------------- recursive passes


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
        w0, w1, w2, u0, u1, u2 = motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2)
        b0, b1, b2, c0, c1, c2 = motion_to_child(E, p, i, b0, b1, b2, c0, c1, c2)
        s0, s1, s2 = axes[i, 0] * dq[i], axes[i, 1] * dq[i], axes[i, 2] * dq[i]
        # a_i = X a_λ + S ddq + v_i x S dq (v_i x S dq = v_λ' x S dq: S dq x S dq = 0)
        x0, x1, x2 = cross(w0, w1, w2, s0, s1, s2)
        y0, y1, y2 = cross(u0, u1, u2, s0, s1, s2)
        w0, w1, w2 = w0 + s0, w1 + s1, w2 + s2
        b0 += x0 + axes[i, 0] * ddq[i]
        b1 += x1 + axes[i, 1] * ddq[i]
        b2 += x2 + axes[i, 2] * ddq[i]
        c0, c1, c2 = c0 + y0, c1 + y1, c2 + y2
        V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, u0, u1, u2
        A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = b0, b1, b2, c0, c1, c2
        # f_i = I a_i + v_i x* I v_i
        n0, n1, n2, f0, f1, f2 = inertia_times(Io, h, mass, i, b0, b1, b2, c0, c1, c2)
        m0, m1, m2, g0, g1, g2 = inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2)
        z0, z1, z2, z3, z4, z5 = cross_force(w0, w1, w2, u0, u1, u2, m0, m1, m2, g0, g1, g2)
        F[i, 0], F[i, 1], F[i, 2] = n0 + z0, n1 + z1, n2 + z2
        F[i, 3], F[i, 4], F[i, 5] = f0 + z3, f1 + z4, f2 + z5
    backward(parents, p, axes, E, F, tau)


@njit(cache=_CACHE, inline=_INLINE)
def _ns_body(Io, h, mass, i, V, w0, w1, w2, u0, u1, u2, b0, b1, b2, c0, c1, c2, IV, W, dW, F):
    """Body i of a Niemeyer–Slotine pass: stores ``W_i = (w, u)``, ``dW_i = (b, c)`` and
    ``f_i = I dW + 1/2 [V x* (I W) - I (V x W) + W x* (I V)]`` for the body velocity
    ``V_i``, given ``IV = I_i V_i`` (six values)."""
    Vw0, Vw1, Vw2 = V[i, 0], V[i, 1], V[i, 2]
    Vu0, Vu1, Vu2 = V[i, 3], V[i, 4], V[i, 5]
    W[i, 0], W[i, 1], W[i, 2], W[i, 3], W[i, 4], W[i, 5] = w0, w1, w2, u0, u1, u2
    dW[i, 0], dW[i, 1], dW[i, 2], dW[i, 3], dW[i, 4], dW[i, 5] = b0, b1, b2, c0, c1, c2
    n0, n1, n2, f0, f1, f2 = inertia_times(Io, h, mass, i, b0, b1, b2, c0, c1, c2)
    m0, m1, m2, g0, g1, g2 = inertia_times(Io, h, mass, i, w0, w1, w2, u0, u1, u2)
    z0, z1, z2, z3, z4, z5 = cross_force(Vw0, Vw1, Vw2, Vu0, Vu1, Vu2, m0, m1, m2, g0, g1, g2)
    # V x W (motion cross)
    r0, r1, r2 = cross(Vw0, Vw1, Vw2, w0, w1, w2)
    t0, t1, t2 = cross(Vw0, Vw1, Vw2, u0, u1, u2)
    q0, q1, q2 = cross(Vu0, Vu1, Vu2, w0, w1, w2)
    m0, m1, m2, g0, g1, g2 = inertia_times(Io, h, mass, i, r0, r1, r2, t0 + q0, t1 + q1, t2 + q2)
    z0, z1, z2, z3, z4, z5 = z0 - m0, z1 - m1, z2 - m2, z3 - g0, z4 - g1, z5 - g2
    p0, p1, p2, p3, p4, p5 = IV
    y0, y1, y2, y3, y4, y5 = cross_force(w0, w1, w2, u0, u1, u2, p0, p1, p2, p3, p4, p5)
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
        w0, w1, w2, u0, u1, u2 = motion_to_child(E, p, i, w0, w1, w2, u0, u1, u2)
        b0, b1, b2, c0, c1, c2 = motion_to_child(E, p, i, b0, b1, b2, c0, c1, c2)
        s0, s1, s2 = axes[i, 0] * v[i], axes[i, 1] * v[i], axes[i, 2] * v[i]
        Vw0, Vw1, Vw2 = V[i, 0], V[i, 1], V[i, 2]
        Vu0, Vu1, Vu2 = V[i, 3], V[i, 4], V[i, 5]
        # dW_i = X dW_λ + S a_i + V_i x (S v_i)
        x0, x1, x2 = cross(Vw0, Vw1, Vw2, s0, s1, s2)
        y0, y1, y2 = cross(Vu0, Vu1, Vu2, s0, s1, s2)
        b0 += x0 + axes[i, 0] * a[i]
        b1 += x1 + axes[i, 1] * a[i]
        b2 += x2 + axes[i, 2] * a[i]
        c0, c1, c2 = c0 + y0, c1 + y1, c2 + y2
        w0, w1, w2 = w0 + s0, w1 + s1, w2 + s2
        IV = inertia_times(Io, h, mass, i, Vw0, Vw1, Vw2, Vu0, Vu1, Vu2)
        _ns_body(Io, h, mass, i, V, w0, w1, w2, u0, u1, u2, b0, b1, b2, c0, c1, c2, IV, W, dW, F)
    backward(parents, p, axes, E, F, tau)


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
        f0, f1, f2 = cross(x, y, z, ch[i, 0], ch[i, 1], ch[i, 2])
        M[i, i] = x * n0 + y * n1 + z * n2 + armature[i]
        j = i
        while parents[j] >= 0:
            n0, n1, n2, f0, f1, f2 = force_to_parent(E, p, j, n0, n1, n2, f0, f1, f2)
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
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)


@njit(cache=_CACHE, _nrt=False)
def rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, q, dq, ddq, tau, ws):
    """Inverse dynamics ``tau = M(q) ddq + C(q, dq) dq + G(q)`` by RNEA (no armature term)."""
    E, Io, h, V, A, _dW, F, _cI, _ch, _cm, _e, _t, _IV = ws
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, dq, ddq, V, A, F, tau)


@njit(cache=_CACHE, _nrt=False)
def mass_and_bias_ws(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, M, b, ws):
    """M(q) by CRBA and ``b = C(q, dq) dq + G(q)`` by RNEA from one kinematics pass."""
    E, Io, h, V, A, _dW, F, cI, ch, cm, e, _t, _IV = ws
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)
    e[:] = 0.0
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, dq, e, V, A, F, b)


@njit(cache=_CACHE, _nrt=False)
def ns_torque_ws(parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, v, a, tau, ws):
    """Niemeyer–Slotine ``tau = M(q) a + C(q, dq) v + G(q)`` (armature included in M)."""
    E, Io, h, V, W, dW, F, _cI, _ch, _cm, _e, _t, _IV = ws
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    velocities(parents, p, axes, E, dq, V)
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
        IV[i, 0], IV[i, 1], IV[i, 2], IV[i, 3], IV[i, 4], IV[i, 5] = inertia_times(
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
                b0, b1, b2 = cross(Vw0, Vw1, Vw2, w0, w1, w2)
                c0, c1, c2 = cross(Vu0, Vu1, Vu2, w0, w1, w2)
            elif k >= j and t[k] == 1.0:  # in the subtree: the parent's, transformed
                t[i] = 1.0
                w0, w1, w2, u0, u1, u2 = motion_to_child(
                    E, p, i, W[k, 0], W[k, 1], W[k, 2], W[k, 3], W[k, 4], W[k, 5]
                )
                b0, b1, b2, c0, c1, c2 = motion_to_child(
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
        backward(parents, p, axes, E, F, t)
        for i in range(n):
            C[i, j] = t[i]


@njit(cache=_CACHE, _nrt=False)
def coriolis_matrix_ws(parents, R, p, axes, mass, com, inertia, q, dq, C, ws):
    """Christoffel-consistent C(q, dq) (n, n): column j is the NS torque at v = e_j, a = 0."""
    E, Io, h, V, W, dW, F, _cI, _ch, _cm, _e, t, IV = ws
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    velocities(parents, p, axes, E, dq, V)
    _coriolis_columns(parents, p, axes, E, mass, Io, h, V, W, dW, F, IV, t, C)


@njit(cache=_CACHE, _nrt=False)
def controller_terms_ws(
    parents, R, p, axes, mass, com, inertia, armature, gravity, q, dq, M, C, G, ws
):
    """M(q), the Christoffel-consistent C(q, dq) and G(q) from one kinematics pass."""
    E, Io, h, V, W, dW, F, cI, ch, cm, e, t, IV = ws
    local_rotations(R, axes, q, E)
    body_inertias(mass, com, inertia, Io, h)
    _crba(parents, p, axes, E, mass, Io, h, armature, cI, ch, cm, M)
    e[:] = 0.0
    # gravity: RNEA at dq = ddq = 0 (NS at dq = v = a = 0 is the same arithmetic on
    # non-zero values, with twice the inertia products); V and W are its scratch
    _rnea_pass(parents, p, axes, E, mass, Io, h, gravity, e, e, V, W, F, G)
    velocities(parents, p, axes, E, dq, V)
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
