"""Experiment: how much of one ROS2 plant step is the arm's dynamics?

Copies the installed ``ftcarm`` package to a temporary folder, replaces the
``plant_dynamics`` call inside the loop template's ``rosenbrock_step``
(:mod:`ftcarm._loop`) by a trivial stand-in (same outputs, no dynamics), and times
one step both ways on varying states (so the compiler cannot hoist work out of the
timing loop), one thread. The step runs in the paper scenario's one-lane kernel module
(:mod:`ftcarm._codegen`, generated dynamics, friction on), written afresh into a
temporary kernel folder for each variant; with ``FTCARM_CODEGEN=0`` in the generic ones.

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/step_cost_split.py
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
                    Mi[r, c, ln] = 1.0 if r == c else 0.1
"""

TIMER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from numba import njit
    sys.path.insert(0, sys.argv[1])
    import ftcarm
    from ftcarm import _codegen, simulator
    from ftcarm.scenario import load_scenario
    assert ftcarm.__file__.startswith(sys.argv[1]), ftcarm.__file__
    inp = simulator._inputs(load_scenario("paper"), "smc_rbf")
    # the paper scenario's one-lane kernels (generated dynamics; FTCARM_CODEGEN=0: generic)
    L = _codegen.kernels(inp.parts(1))
    act = np.zeros((1, len(inp.fault_names)), dtype=np.bool_)
    act[0, [g for g, nm in enumerate(inp.fault_names) if nm.startswith("friction.")]] = True

    @njit
    def steps(plant, act, n):
        sws = L.make_step_workspace()
        q = np.array([[0.1], [0.5], [-0.7], [0.2]]); dq = np.array([[0.3], [-0.2], [0.5], [1.0]])
        qo = np.empty((4, 1)); dqo = np.empty((4, 1))
        tau = np.array([[1.0], [-2.0], [3.0], [-1.0]])
        h = np.full(1, 1e-4); ok = np.ones(1, dtype=np.bool_); runs = np.zeros(1, dtype=np.int64)
        for i in range(n):
            L.rosenbrock_step(plant, runs, runs, q, dq, tau, act, h, qo, dqo, ok, sws)
            q[:, :] = qo; dq[:, :] = dqo
        return q

    steps(inp.plant, act, 10)
    best = 1e9
    for _ in range(5):
        t = time.process_time(); steps(inp.plant, act, 100000)
        best = min(best, (time.process_time() - t) / 1e5 * 1e6)
    print(f"{best:.3f}")
    """
)


def main() -> None:
    src = Path(ftcarm.__file__).parent
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in ("full", "no dynamics"):
            root = Path(tmp) / variant.replace(" ", "_")
            pkg = root / "ftcarm"
            shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
            loop = pkg / "_loop.py"
            text = loop.read_text()
            assert text.count(CALL) == 1, "rosenbrock_step changed: update this experiment"
            if variant == "no dynamics":
                loop.write_text(text.replace(CALL, STUB))
            env = dict(os.environ, FTCARM_CACHE_DIR=str(root / "cache"))
            out = subprocess.run(
                [sys.executable, "-c", TIMER, str(root)],
                capture_output=True,
                text=True,
                check=True,
                env=env,
            )
            times[variant] = float(out.stdout.strip().splitlines()[-1])
    full, rest = times["full"], times["no dynamics"]
    print(f"one ROS2 step (friction on), µs: full {full:.3f}, without the dynamics {rest:.3f}")
    print(f"two plant_dynamics evaluations inside the step: {full - rest:.3f} µs "
          f"({(full - rest) / full:.0%} of the step)")  # fmt: skip


if __name__ == "__main__":
    main()
