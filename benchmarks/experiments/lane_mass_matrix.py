"""Experiment: the mass matrix with a SIMD lane axis (many runs in lockstep) vs one state.

Not used by ftcarm. It measures how much a lane-major layout (arrays shaped
(..., L), L runs advanced together so LLVM vectorizes the innermost loop)
would gain over the scalar kernels, to size issue 4's remaining work.
Run: python benchmarks/experiments/lane_mass_matrix.py
"""

import time

import numpy as np
from numba import njit

from ftcarm import _dynamics as K
from ftcarm import load_arm

arm = load_arm("paper")


@njit(fastmath={"contract"})
def frames_lane(dh, q, R, o):
    n = dh.shape[0]
    nl = q.shape[1]
    for r in range(3):
        for c in range(3):
            for ln in range(nl):
                R[0, r, c, ln] = 1.0 if r == c else 0.0
        for ln in range(nl):
            o[0, r, ln] = 0.0
    ct = np.empty(nl)
    st = np.empty(nl)
    for i in range(n):
        a = dh[i, 0]
        ca = np.cos(dh[i, 1])
        sa = np.sin(dh[i, 1])
        d = dh[i, 2]
        for ln in range(nl):
            th = q[i, ln] + dh[i, 3]
            ct[ln] = np.cos(th)
            st[ln] = np.sin(th)
        for r in range(3):
            for ln in range(nl):
                P0 = R[i, r, 0, ln]
                P1 = R[i, r, 1, ln]
                P2 = R[i, r, 2, ln]
                c_ = ct[ln]
                s_ = st[ln]
                R[i + 1, r, 0, ln] = P0 * c_ + P1 * s_
                R[i + 1, r, 1, ln] = -P0 * s_ * ca + P1 * c_ * ca + P2 * sa
                R[i + 1, r, 2, ln] = P0 * s_ * sa - P1 * c_ * sa + P2 * ca
                o[i + 1, r, ln] = o[i, r, ln] + P0 * a * c_ + P1 * a * s_ + P2 * d


@njit(fastmath={"contract"})
def mass_lane(dh, mass, com, inertia, armature, q, M, R, o, c, Iw, Jv):
    n = dh.shape[0]
    nl = q.shape[1]
    frames_lane(dh, q, R, o)
    for i in range(n):
        for r in range(3):
            for ln in range(nl):
                c[i, r, ln] = (
                    o[i + 1, r, ln]
                    + R[i + 1, r, 0, ln] * com[i, 0]
                    + R[i + 1, r, 1, ln] * com[i, 1]
                    + R[i + 1, r, 2, ln] * com[i, 2]
                )
        for r in range(3):
            for s in range(3):
                for ln in range(nl):
                    acc = 0.0
                    for u in range(3):
                        t = (
                            R[i + 1, r, 0, ln] * inertia[i, 0, u]
                            + R[i + 1, r, 1, ln] * inertia[i, 1, u]
                            + R[i + 1, r, 2, ln] * inertia[i, 2, u]
                        )
                        acc += t * R[i + 1, s, u, ln]
                    Iw[i, r, s, ln] = acc
        for j in range(i + 1):
            for ln in range(nl):
                z0 = R[j, 0, 2, ln]
                z1 = R[j, 1, 2, ln]
                z2 = R[j, 2, 2, ln]
                v0 = c[i, 0, ln] - o[j, 0, ln]
                v1 = c[i, 1, ln] - o[j, 1, ln]
                v2 = c[i, 2, ln] - o[j, 2, ln]
                Jv[i, 0, j, ln] = z1 * v2 - z2 * v1
                Jv[i, 1, j, ln] = z2 * v0 - z0 * v2
                Jv[i, 2, j, ln] = z0 * v1 - z1 * v0
    for a in range(n):
        for b in range(n):
            for ln in range(nl):
                M[a, b, ln] = 0.0
    for i in range(n):
        m = mass[i]
        for a in range(i + 1):
            for b in range(a, i + 1):
                for ln in range(nl):
                    za0 = R[a, 0, 2, ln]
                    za1 = R[a, 1, 2, ln]
                    za2 = R[a, 2, 2, ln]
                    zb0 = R[b, 0, 2, ln]
                    zb1 = R[b, 1, 2, ln]
                    zb2 = R[b, 2, 2, ln]
                    val = m * (
                        Jv[i, 0, a, ln] * Jv[i, 0, b, ln]
                        + Jv[i, 1, a, ln] * Jv[i, 1, b, ln]
                        + Jv[i, 2, a, ln] * Jv[i, 2, b, ln]
                    )
                    val += (
                        za0
                        * (Iw[i, 0, 0, ln] * zb0 + Iw[i, 0, 1, ln] * zb1 + Iw[i, 0, 2, ln] * zb2)
                        + za1
                        * (Iw[i, 1, 0, ln] * zb0 + Iw[i, 1, 1, ln] * zb1 + Iw[i, 1, 2, ln] * zb2)
                        + za2
                        * (Iw[i, 2, 0, ln] * zb0 + Iw[i, 2, 1, ln] * zb1 + Iw[i, 2, 2, ln] * zb2)
                    )
                    M[a, b, ln] += val
    for a in range(n):
        for ln in range(nl):
            M[a, a, ln] += armature[a]
        for b in range(a + 1, n):
            for ln in range(nl):
                M[b, a, ln] = M[a, b, ln]


@njit
def bench(dh, mass, com, inertia, armature, q, reps):
    n = dh.shape[0]
    nl = q.shape[1]
    R = np.empty((n + 1, 3, 3, nl))
    o = np.empty((n + 1, 3, nl))
    c = np.empty((n, 3, nl))
    Iw = np.empty((n, 3, 3, nl))
    Jv = np.zeros((n, 3, n, nl))
    M = np.empty((n, n, nl))
    for _ in range(reps):
        mass_lane(dh, mass, com, inertia, armature, q, M, R, o, c, Iw, Jv)
    return M


@njit
def bench_scalar(dh, mass, com, inertia, armature, q, reps):
    ws = K.make_workspace(4)
    M = np.empty((4, 4))
    for _ in range(reps):
        R, o, c, Iw, Jv, _f, _tw, _dJ, _dM = ws
        K._link_state(dh, com, inertia, q, R, o, c, Iw)
        K._link_jacobians(R, o, c, Jv)
        K._assemble_mass(R, mass, Iw, armature, Jv, M)
    return M


rng = np.random.default_rng(0)
for nl in [8, 16]:
    q = np.ascontiguousarray(rng.uniform(-1, 1, (4, nl)))
    M = bench(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q, 1)
    print("check", np.abs(M[:, :, 3] - arm.mass_matrix(q[:, 3])).max())
    t = time.perf_counter()
    bench(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q, 100000)
    el = time.perf_counter() - t
    print(nl, "lanes: per lane", el / 1e5 / nl * 1e6, "us")
q1 = np.array([0.1, 0.5, -0.7, 0.2])
bench_scalar(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q1, 1)
t = time.perf_counter()
bench_scalar(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q1, 200000)
print("scalar", (time.perf_counter() - t) / 2e5 * 1e6, "us")
