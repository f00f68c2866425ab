"""Experiment: where one ROSW2 plant step's time goes: the arm's dynamics, the friction,
the rest (the W and M(q_i) factorizations, the solves, the stage sums).

Copies the installed ``ftcarm`` package to a temporary folder, replaces the
``plant_dynamics`` call inside the loop template's ``rosenbrock_step``
(:mod:`ftcarm.codegen.template`) by a trivial stand-in (same outputs, no dynamics), and times
one step both ways, with the scenario's friction acting and without it, one thread.
Each step starts near one state (joint speeds 0.2 - 0.05 i rad/s, where the friction's
tanh is neither flat nor linear), from a state that depends on the previous step's
result, so that the steps wait on each other as in a run and the compiler cannot hoist
work out of the timing loop. The step runs in the scenario's one-lane kernel module
(:mod:`ftcarm.codegen`: generated dynamics; with ``FTCARM_CODEGEN=0`` the generic
ones), written afresh into a temporary kernel folder for each variant, and is called
from a loop compiled without reference counts, as ``run_lanes`` calls it. Also timed:
``plant_dynamics`` alone in such a loop (one evaluation, M and C dq + G).

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/step_cost_split.py [SCENARIO ...]
(default: paper ur5-faults panda-faults)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import ftcarm

CALL = "        plant_dynamics(plant.arm, arm_runs, qi, dqi, Mi, F, dws)\n"
STUB = """        for ln in range(NL):  # stand-in: same outputs, no dynamics
            for r in range(NJ):
                F[r, ln] = qi[r, ln]
                for c in range(NJ):
                    Mi[r, c, ln] = (2.0 + 1e-3 * qi[r, ln]) if r == c else 0.1
"""

TIMER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from numba import njit
    sys.path.insert(0, sys.argv[1])
    import ftcarm
    from ftcarm import codegen, simulator
    from ftcarm.config.scenario import load_scenario
    assert ftcarm.__file__.startswith(sys.argv[1]), ftcarm.__file__
    inp = simulator._inputs(load_scenario(sys.argv[2]), "smc")
    L = codegen.kernels(inp.parts(1))
    n = inp.plant.tau_max.shape[1]
    friction = np.zeros((1, len(inp.fault_names)), dtype=np.bool_)
    friction[0, [g for g, nm in enumerate(inp.fault_names) if nm.startswith("friction.")]] = True

    @njit(_nrt=False)
    def steps(plant, act, N, sws, q, dq, tau, qo, dqo, h, ok, runs, q0, dq0):
        # each step starts near (q0, dq0), from a state that depends on the last step's
        # result: the steps wait on each other as in a run, and the states stay alike
        for k in range(N):
            L.rosenbrock_step(plant, runs, runs, q, dq, tau, act, h, qo, dqo, ok, sws)
            for i in range(q.shape[0]):
                q[i, 0] = q0[i, 0] + 1e-3 * (qo[i, 0] - q0[i, 0])
                dq[i, 0] = dq0[i, 0] + 1e-3 * (dqo[i, 0] - dq0[i, 0])
        return q[0, 0]

    @njit(_nrt=False)
    def dynamics(plant, N, dws, q, dq, M, F, runs):
        s = 0.0
        for k in range(N):
            for i in range(q.shape[0]):
                q[i, 0] = 0.1 * i - 0.3 + 1e-6 * k
            L.plant_dynamics(plant.arm, runs, q, dq, M, F, dws)
            s += M[0, 0, 0] + F[0, 0]
        return s

    def state():
        q = (0.1 * np.arange(n) - 0.3)[:, None].copy()
        dq = (0.2 - 0.05 * np.arange(n))[:, None].copy()
        return q, dq

    def best(run, N=100_000):
        run(10)
        return min(_timed(run, N) for _ in range(5)) / N * 1e6

    def _timed(run, N):
        t = time.process_time()
        run(N)
        return time.process_time() - t

    sws = L.make_step_workspace()
    h = np.full(1, inp.ts / inp.substeps)
    ok = np.ones(1, dtype=np.bool_)
    runs = np.zeros(1, dtype=np.int64)
    tau = np.full((n, 1), 0.5)
    out = []
    for act in (friction, np.zeros_like(friction)):
        q, dq = state()
        q0, dq0 = state()
        out.append(best(lambda N: steps(inp.plant, act, N, sws, q, dq, tau, np.empty((n, 1)),
                                        np.empty((n, 1)), h, ok, runs, q0, dq0)))
    q, dq = state()
    out.append(best(lambda N: dynamics(inp.plant, N, L.make_dynamics_workspace(), q, dq,
                                       np.empty((n, n, 1)), np.empty((n, 1)), runs)))
    print(" ".join(f"{x:.4f}" for x in out))
    """
)


def main() -> None:
    names = sys.argv[1:] or ["paper", "ur5-faults", "panda-faults"]
    src = Path(ftcarm.__file__).parent
    with tempfile.TemporaryDirectory() as tmp:
        roots = {}
        for variant in ("full", "no dynamics"):
            root = Path(tmp) / variant.replace(" ", "_")
            pkg = root / "ftcarm"
            shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
            loop = pkg / "codegen" / "template.py"
            text = loop.read_text()
            assert text.count(CALL) == 1, "rosenbrock_step changed: update this experiment"
            if variant == "no dynamics":
                loop.write_text(text.replace(CALL, STUB))
            roots[variant] = root
        print("µs per ROSW2 plant step, one lane, one thread (friction on / off):")
        for name in names:
            times = {}
            for variant, root in roots.items():
                env = dict(os.environ, FTCARM_CACHE_DIR=str(root / "cache"))
                cmd = [sys.executable, "-c", TIMER, str(root), name]
                out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
                times[variant] = [float(x) for x in out.stdout.strip().splitlines()[-1].split()]
            (full, full_off, dyn), (rest, rest_off, _) = times["full"], times["no dynamics"]
            print(f"  {name}: step {full:.3f} / {full_off:.3f}; without the dynamics "
                  f"{rest:.3f} / {rest_off:.3f}; so the friction {full - full_off:.3f}, "
                  f"the two dynamics evaluations {full - rest:.3f} ({(full - rest) / full:.0%}), "
                  f"the rest {rest_off:.3f}; one plant_dynamics alone {dyn:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
