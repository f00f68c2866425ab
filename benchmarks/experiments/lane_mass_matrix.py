"""Experiment: the mass matrix for L runs in lockstep (ftcarm._lanes) against one run at a time.

Both sides use ftcarm's own kernels (the lane-major mirror in
:mod:`ftcarm._lanes` and the one-run kernels of :mod:`ftcarm._dynamics`) on
states that change every call, so the compiler cannot hoist work out of the
timing loop. It sizes what the SIMD-lane layout buys on the dynamics alone.
Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/lane_mass_matrix.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from ftcarm import _dynamics as K
from ftcarm import _lanes as LN
from ftcarm import load_arm


@njit
def lanes_mass(dh, mass, com, inertia, armature, q, reps):
    n, nl = q.shape
    ws = LN.make_lane_workspace(n, 2, nl)
    R, o, c, Iw, Jv, _f, _tw, st, M, _Wf, _Mi, _U, _vec, _inv_h = ws
    for k in range(reps):
        for ln in range(nl):
            q[0, ln] += 1e-6 * (k % 7)  # a new state every call
        LN._link_state(dh, com, inertia, q, R, o, c, Iw, st)
        LN._link_jacobians(R, o, c, Jv)
        LN._assemble_mass(R, mass, Iw, armature, Jv, M)
    return M


@njit
def scalar_mass(dh, mass, com, inertia, armature, q, reps):
    n, nl = q.shape
    R, o, c, Iw, Jv, _f, _tw, _dJ, _dM = K.make_workspace(n)
    M = np.empty((n, n))
    qs = np.empty(n)
    for k in range(reps):
        for ln in range(nl):
            for i in range(n):
                qs[i] = q[i, ln]
            qs[0] += 1e-6 * (k % 7)
            K._link_state(dh, com, inertia, qs, R, o, c, Iw)
            K._link_jacobians(R, o, c, Jv)
            K._assemble_mass(R, mass, Iw, armature, Jv, M)
    return M


def _lane(x: np.ndarray, nl: int) -> np.ndarray:
    return np.ascontiguousarray(np.repeat(x[..., None], nl, axis=-1))


def main() -> None:
    arm = load_arm("paper")
    rng = np.random.default_rng(0)
    reps = 20000
    for nl in (8, 16, 32):
        q = np.ascontiguousarray(rng.uniform(-1, 1, (4, nl)))
        lane_args = [_lane(a, nl) for a in (arm.dh, arm.masses, arm.coms, arm.inertias)]
        lane_args.append(_lane(arm.armatures, nl))
        M = lanes_mass(*lane_args, q.copy(), 1)
        np.testing.assert_allclose(M[:, :, 3], arm.mass_matrix(q[:, 3]), atol=1e-12)
        scalar_mass(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q.copy(), 1)
        t = time.process_time()
        lanes_mass(*lane_args, q.copy(), reps)
        lane_us = (time.process_time() - t) / reps / nl * 1e6
        t = time.process_time()
        scalar_mass(arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, q.copy(), reps)
        one_us = (time.process_time() - t) / reps / nl * 1e6
        print(f"{nl:2d} lanes: M {lane_us:.3f} µs per state in lanes, {one_us:.3f} µs one by one "
              f"({one_us / lane_us:.2f}x)")  # fmt: skip


if __name__ == "__main__":
    main()
