"""Experiment: one plant step and one dynamics evaluation per lane in the lane kernels.

Times ``_step`` (one ROS2 step for 32 lanes, friction on) and the generated
``lane_mass_and_bias`` of the paper arm's kernels (:mod:`ftcarm._codegen`) on
changing states, one thread, and reports ns per lane. ``--asm`` compiles them
afresh (a temporary Numba cache) and counts scalar and packed multiplies in
their assembly: packed ones (``mulpd``) mean the lane loop vectorized.

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/lane_step.py [--asm]
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

if "--asm" in sys.argv:  # before Numba is imported: compile, do not load from a cache
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()
    os.environ["FTCARM_CACHE_DIR"] = tempfile.mkdtemp()

import numpy as np
from numba import njit

import ftcarm
from ftcarm import _codegen
from ftcarm.controllers import arm_tuple

LANES = 32
ARM = arm_tuple(ftcarm.load_arm("paper"))
K = _codegen.kernels(_codegen.structure_of(ARM[0], ARM[1], ARM[2], ARM[3], ARM[5]))


@njit
def _states(L):
    q, dq = np.empty((4, L)), np.empty((4, L))
    for ln in range(L):
        for i in range(4):
            q[i, ln] = 0.1 * i + 0.01 * ln
            dq[i, ln] = 0.3 - 0.1 * i
    return q, dq


@njit
def steps(plant, nsteps, ta, tc, tm, g):
    L = plant[1].shape[1]
    ws = K.make_lane_workspace(4, 2, L)
    q, dq = _states(L)
    qo, dqo, tau = np.empty((4, L)), np.empty((4, L)), np.ones((4, L))
    b, c, psi = np.full((4, L), 5.0), np.full((4, L), 50.0), np.full((4, L), 0.05)
    fric, ok, h = np.ones(L, dtype=np.bool_), np.ones(L, dtype=np.bool_), np.full(L, 1e-3)
    for _ in range(nsteps):
        K._step(plant, q, dq, tau, b, c, psi, fric, h, qo, dqo, ws, ta, tc, tm, g, ok)
        q[:, :] = qo
        dq[:, :] = dqo
    return q


@njit
def dynamics(plant, nsteps):
    L = plant[1].shape[1]
    ws = K.make_lane_workspace(4, 2, L)
    q, dq = _states(L)
    M, h = np.empty((4, 4, L)), np.empty((4, L))
    for _ in range(nsteps):
        K.lane_mass_and_bias(plant, q, dq, M, h, ws)
        q[0, 0] += 1e-9 * h[0, 0]
    return q


def best_ns_per_lane(fn, *args, n=20000, repeat=5) -> float:
    fn(*args[:-1], 2)
    best = 1e9
    for _ in range(repeat):
        t = time.process_time()
        fn(*args[:-1], n)
        best = min(best, time.process_time() - t)
    return best / n / LANES * 1e9


def main() -> None:
    plant = tuple(np.ascontiguousarray(np.moveaxis(np.stack([x] * LANES), 0, -1)) for x in ARM)
    ta, tc, tm, g = K.TABLEAUS["ros2"]
    print(f"kernels {K.__name__}, {LANES} lanes")
    step = best_ns_per_lane(lambda p, n: steps(p, n, ta, tc, tm, g), plant, None)
    dyn = best_ns_per_lane(dynamics, plant, None)
    print(f"one ROS2 step: {step:.1f} ns per lane; one M, C dq + G: {dyn:.1f} ns per lane")
    if "--asm" in sys.argv:
        for name in ("lane_mass_and_bias", "_step"):
            for asm in getattr(K, name).inspect_asm().values():
                counts = {k: asm.count(k) for k in ("mulsd", "mulpd")}
                print(f"{name}: scalar multiplies {counts['mulsd']}, packed {counts['mulpd']}")


if __name__ == "__main__":
    main()
