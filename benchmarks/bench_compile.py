"""What one kernel module costs to compile, and what the plant step's inlining buys.

Each measurement is a fresh Python process with a kernel folder and a Numba cache of its
own (a temporary folder): the scenario's first ``simulate`` is timed (ftcarm's own
compiled functions are first loaded from a warm-up process's cache, so the time is the
kernel module's: generation and compile), then the best of 7 warm runs, per sample.
Run twice per case: the plant step inlined into each sample (what users get) and compiled
as a function of its own (``FTCARM_SEPARATE_PLANT_STEP=1``, what the test suite sets).

    python benchmarks/bench_compile.py [--scenarios paper panda-faults] [--controller smc_rbf]
                                       [--opt 1 3]

The compile times are wall times of one process on an otherwise idle machine; they
scale with the load of the machine (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[3])
from _timing import best_of
from ftcarm.config.scenario import load_scenario
from ftcarm.sim.simulator import simulate
sc = load_scenario(sys.argv[1])
t0 = time.perf_counter()
r = simulate(sc, sys.argv[2])
cold = time.perf_counter() - t0
best = best_of(lambda: simulate(sc, sys.argv[2]), 7)
print(json.dumps({"cold_s": cold, "us_per_sample": best / len(r.t) * 1e6,
                  "q_end": [float(v) for v in r.q[-1]]}))
"""


def _measure(cache: Path, scenario: str, controller: str, opt: int, separate: bool) -> dict:
    env = dict(os.environ, FTCARM_CACHE_DIR=str(cache), NUMBA_CACHE_DIR=str(cache / "numba"),
               FTCARM_COMPILE_AHEAD="0", NUMBA_OPT=str(opt),
               FTCARM_SEPARATE_PLANT_STEP="1" if separate else "0")  # fmt: skip
    here = str(Path(__file__).resolve().parent)  # benchmarks/_timing.py for the child
    out = subprocess.run([sys.executable, "-c", CHILD, scenario, controller, here], env=env,
                         check=True, capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def _clear_kernels(cache: Path) -> None:
    """Remove the generated kernel modules and their Numba caches, keep the rest (ftcarm's
    own compiled functions, the generated-expression stores)."""
    kernels = cache / "kernels"
    for p in kernels.glob("ftcarm_kernels_*.py"):
        p.unlink()
    shutil.rmtree(kernels / "__pycache__", ignore_errors=True)
    for p in (cache / "numba").glob("kernels_*"):
        shutil.rmtree(p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper", "panda-faults"])
    ap.add_argument("--controller", default="smc_rbf")
    ap.add_argument("--opt", nargs="+", type=int, default=[1, 3], help="NUMBA_OPT levels")
    args = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}")  # fmt: skip
    print("| scenario | NUMBA_OPT | plant step | compile (s) | run (µs/sample) | same q_end |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="ftcarm-bench-compile-") as tmp:
        cache = Path(tmp)
        for sc in args.scenarios:
            for opt in args.opt:
                _measure(cache, sc, args.controller, opt, False)  # warm ftcarm's own caches
                rows = {}
                for separate in (False, True):
                    _clear_kernels(cache)
                    rows[separate] = _measure(cache, sc, args.controller, opt, separate)
                same = rows[False]["q_end"] == rows[True]["q_end"]
                for separate, r in rows.items():
                    print(
                        f"| {sc} | {opt} | {'separate' if separate else 'inline'} | "
                        f"{r['cold_s']:.1f} | {r['us_per_sample']:.2f} | {same} |"
                    )


if __name__ == "__main__":
    main()
