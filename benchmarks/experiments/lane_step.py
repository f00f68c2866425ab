"""Experiment: one plant step and one dynamics evaluation per lane in the lane kernels.

Times the loop template's ``rosenbrock_step`` (one ROSW2 step for 32 lanes, friction on)
and the generated ``plant_dynamics`` of the paper scenario's 32-lane kernel module
(:mod:`ftcarm.codegen`, what ``simulate_batch`` runs) on changing states, one thread,
and reports ns per lane. Each lane is its own run of a stacked model (as in a batch).
``--asm`` compiles them afresh (a temporary Numba cache and kernel folder) and counts
scalar and packed multiplies in the assembly of the two timing loops, into which the
pieces are inlined: packed ones (``mulpd``) mean the lane loops vectorized.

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

from ftcarm import codegen
from ftcarm.config.scenario import load_scenario
from ftcarm.sim import run_inputs

LANES = 32
_INP = run_inputs.run_inputs(load_scenario("paper"), "smc_rbf")
K = codegen.kernels(_INP.parts(LANES))
PLANT = run_inputs.stack_models([_INP] * LANES)[0]  # one run per lane
FRICTION = [g for g, name in enumerate(_INP.fault_names) if name.startswith("friction.")]


@njit
def _states(L):
    q, dq = np.empty((4, L)), np.empty((4, L))
    for ln in range(L):
        for i in range(4):
            q[i, ln] = 0.1 * i + 0.01 * ln
            dq[i, ln] = 0.3 - 0.1 * i
    return q, dq


@njit
def steps(plant, act, nsteps):
    L = K.NL
    sws = K.make_step_workspace()
    q, dq = _states(L)
    qo, dqo, tau = np.empty((4, L)), np.empty((4, L)), np.ones((4, L))
    ok, h = np.ones(L, dtype=np.bool_), np.full(L, 1e-3)
    runs = np.arange(L)
    for _ in range(nsteps):
        K.rosenbrock_step(plant, runs, runs, q, dq, tau, act, h, qo, dqo, ok, sws)
        q[:, :] = qo
        dq[:, :] = dqo
    return q


@njit
def dynamics(plant, nsteps):
    L = K.NL
    dws = K.make_dynamics_workspace()
    q, dq = _states(L)
    M, h = np.empty((4, 4, L)), np.empty((4, L))
    runs = np.arange(L)
    for _ in range(nsteps):
        K.plant_dynamics(plant.arm, runs, q, dq, M, h, dws)
        q[0, 0] += 1e-9 * h[0, 0]
    return q


def best_ns_per_lane(fn, n=20000, repeat=5) -> float:
    fn(2)
    best = 1e9
    for _ in range(repeat):
        t = time.process_time()
        fn(n)
        best = min(best, time.process_time() - t)
    return best / n / LANES * 1e9


def main() -> None:
    act = np.zeros((LANES, len(_INP.fault_names)), dtype=np.bool_)
    act[:, FRICTION] = True
    print(f"kernels {K.__name__}, {K.NL} lanes")
    step = best_ns_per_lane(lambda n: steps(PLANT, act, n))
    dyn = best_ns_per_lane(lambda n: dynamics(PLANT, n))
    print(f"one ROSW2 step: {step:.1f} ns per lane; one M, C dq + G: {dyn:.1f} ns per lane")
    if "--asm" in sys.argv:
        for name, fn in (("plant_dynamics (in its loop)", dynamics),
                         ("rosenbrock_step (in its loop)", steps)):  # fmt: skip
            for asm in fn.inspect_asm().values():
                counts = {k: asm.count(k) for k in ("mulsd", "mulpd")}
                print(f"{name}: scalar multiplies {counts['mulsd']}, packed {counts['mulpd']}")


if __name__ == "__main__":
    main()
