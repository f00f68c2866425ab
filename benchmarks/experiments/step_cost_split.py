"""Experiment: how much of one ROS2 plant step is the arm's dynamics?

Copies the installed ``ftcarm`` package to a temporary folder, replaces the
plant-force evaluation inside ``rosenbrock_step_ws`` by a trivial stand-in
(same shapes, no dynamics), and times one step both ways on varying states
(so the compiler cannot hoist work out of the timing loop), one thread. The
step runs in the paper arm's kernels of :mod:`ftcarm._codegen` (generated
dynamics); with ``FTCARM_CODEGEN=0`` in the generic ones.

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/step_cost_split.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import ftcarm

CALL = "        plant_force(plant, qi, dqi, tau_eff, fb, fc, fpsi, friction_on, Mi, F, D, ws)\n"
STUB = """        for r in range(n):  # stand-in: same outputs, no dynamics
            F[r] = tau_eff[r] - qi[r]
            D[r] = 1.0
            for c in range(n):
                Mi[r, c] = 1.0 if r == c else 0.1
"""

TIMER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from numba import njit
    sys.path.insert(0, sys.argv[1])
    import ftcarm
    from ftcarm import _codegen
    from ftcarm.controllers import arm_tuple
    assert ftcarm.__file__.startswith(sys.argv[1]), ftcarm.__file__
    a = arm_tuple(ftcarm.load_arm("paper"))
    # the paper arm's kernels (generated dynamics; FTCARM_CODEGEN=0: the generic ones)
    L = _codegen.kernels(_codegen.structure_of(a[0], a[1], a[2], a[3], a[5]))
    ta, tc, tm, g = L.TABLEAUS["ros2"]

    @njit
    def steps(a, n, ta, tc, tm, g):
        rws = L.make_rosenbrock_workspace(4, 2)
        q = np.array([0.1, 0.5, -0.7, 0.2]); dq = np.array([0.3, -0.2, 0.5, 1.0])
        qo = np.empty(4); dqo = np.empty(4); tau = np.array([1.0, -2.0, 3.0, -1.0])
        b = np.full(4, 5.0); c = np.full(4, 50.0); psi = np.array([0.05, 0.05, 0.025, 0.35])
        for i in range(n):
            L.rosenbrock_step_ws(a, q, dq, tau, b, c, psi, True, 1e-4, qo, dqo, rws, ta, tc, tm, g)
            q[:] = qo; dq[:] = dqo
        return q

    steps(a, 10, ta, tc, tm, g)
    best = 1e9
    for _ in range(5):
        t = time.process_time(); steps(a, 100000, ta, tc, tm, g)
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
            assert CALL in text, "rosenbrock_step_ws changed: update this experiment"
            if variant == "no dynamics":
                text = text.replace(CALL, STUB)
            loop.write_text(text.replace("_CACHE = True", "_CACHE = False"))
            out = subprocess.run(
                [sys.executable, "-c", TIMER, str(root)], capture_output=True, text=True, check=True
            )
            times[variant] = float(out.stdout.strip().splitlines()[-1])
    full, rest = times["full"], times["no dynamics"]
    print(f"one ROS2 step (friction on), µs: full {full:.3f}, without the dynamics {rest:.3f}")
    print(f"two plant-force evaluations inside the step: {full - rest:.3f} µs "
          f"({(full - rest) / full:.0%} of the step)")  # fmt: skip


if __name__ == "__main__":
    main()
