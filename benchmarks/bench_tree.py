"""Time the tree kernels (ftcarm.dynamics.rnea) against Pinocchio, per built-in arm.

    python benchmarks/bench_tree.py [--arms paper ur5 panda] [--loop 100000] [--repeat 7]

For M (CRBA), the bias C dq + G (RNEA), the Niemeyer–Slotine M a + C v + G and
the C matrix it prints µs per evaluation of

- ours from Python: the single-state kernels with preallocated outputs
  (Numba's dispatch, about 0.5 µs, included);
- ours in a compiled loop: the allocation-free ``*_ws`` kernels called from an
  ``njit`` loop over ``--loop`` different states, per evaluation (no dispatch:
  what the simulation loop will pay);
- Pinocchio from Python (``crba``, ``rnea`` with ddq = 0 for the bias and with
  a for NS at v = dq, ``computeCoriolisMatrix``): its Python binding's call
  overhead is included;

and, first, the kernels' compile time: a fresh process with an empty Numba
cache compiles each kernel on its first call (timed per kernel), and a second
process loads them from that cache. Figures are best-of-``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from _timing import best_of, best_us
from numba import njit

from ftcarm.dynamics import rnea as K
from ftcarm.model.loader import builtin_arm_model

_COMPILE = r"""
import json, time, numpy as np
t0 = time.perf_counter()
from ftcarm.dynamics import rnea as K
from ftcarm.dynamics import spatial as S
from ftcarm.model.loader import builtin_arm_model
A = builtin_arm_model("panda").arrays()
body = (A.parents, A.R, A.p, A.axes, A.mass, A.com, A.inertia)
n = len(A.mass)
q = np.linspace(-1, 1, n); dq = q[::-1].copy(); out = np.empty(n); M = np.empty((n, n))
out_t = {"import": time.perf_counter() - t0}
calls = {
    "mass_matrix": lambda: K.mass_matrix(*body, A.armature, q, M),
    "bias_forces": lambda: K.bias_forces(*body, A.gravity, q, dq, out),
    "gravity_torque": lambda: K.gravity_torque(*body, A.gravity, q, out),
    "ns_torque": lambda: K.ns_torque(*body, A.armature, A.gravity, q, dq, dq, q, out),
    "coriolis_matrix": lambda: K.coriolis_matrix(*body, q, dq, M),
    "tool_jacobian": lambda: S.tool_jacobian(A.parents, A.R, A.p, A.axes, A.tool_frame,
        A.tool_point, q, dq, np.empty(3), np.empty((3, n)), np.empty((3, n))),
    "mass_matrix_batch": lambda: K.mass_matrix_batch(*body, A.armature, q[None], M[None]),
    "ns_torque_batch": lambda: K.ns_torque_batch(*body, A.armature, A.gravity, q[None],
        dq[None], dq[None], q[None], out[None]),
}
for name, call in calls.items():
    t0 = time.perf_counter(); call(); out_t[name] = time.perf_counter() - t0
print(json.dumps(out_t))
"""


def compile_times() -> tuple[dict[str, float], dict[str, float]]:
    """Per-kernel first-call times: cold (empty cache) and warm (loaded from the cache)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            res = subprocess.run(
                [sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True
            )
            if res.returncode:
                raise RuntimeError(res.stderr)
            runs.append(json.loads(res.stdout))
    return runs[0], runs[1]


@njit(cache=True)
def _loop_mass(parents, R, p, axes, mass, com, inertia, armature, Q, M, ws):
    for k in range(Q.shape[0]):
        K.mass_matrix_ws(parents, R, p, axes, mass, com, inertia, armature, Q[k], M, ws)


@njit(cache=True)
def _loop_bias(parents, R, p, axes, mass, com, inertia, gravity, Q, DQ, zero, out, ws):
    for k in range(Q.shape[0]):
        K.rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, Q[k], DQ[k], zero, out, ws)


@njit(cache=True)
def _loop_ns(parents, R, p, axes, mass, com, inertia, armature, gravity, Q, DQ, V, A, out, ws):
    for k in range(Q.shape[0]):
        K.ns_torque_ws(parents, R, p, axes, mass, com, inertia, armature, gravity,
                       Q[k], DQ[k], V[k], A[k], out, ws)  # fmt: skip


@njit(cache=True)
def _loop_coriolis(parents, R, p, axes, mass, com, inertia, Q, DQ, C, ws):
    for k in range(Q.shape[0]):
        K.coriolis_matrix_ws(parents, R, p, axes, mass, com, inertia, Q[k], DQ[k], C, ws)


def bench_arm(name: str, loop: int, repeat: int) -> dict[str, dict[str, float]]:
    import pinocchio as pin

    from ftcarm.oracles.pinocchio_tree import pinocchio_tree

    model = builtin_arm_model(name)
    A = model.arrays()
    n = model.n
    body = (A.parents, A.R, A.p, A.axes, A.mass, A.com, A.inertia)
    rng = np.random.default_rng(0)
    q, dq, v, a = (rng.normal(size=n) for _ in range(4))
    M, C, out, zero = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.zeros(n)
    Q, DQ, V, AA = (rng.normal(size=(loop, n)) for _ in range(4))
    ws = K.make_workspace(n)
    rows: dict[str, dict[str, float]] = {}

    def per_eval(fn) -> float:
        fn()  # compile / warm up
        return best_of(fn, repeat) / loop * 1e6

    rows["M (CRBA)"] = {
        "ours_py": best_us(lambda: K.mass_matrix(*body, A.armature, q, M), repeat),
        "ours_loop": per_eval(lambda: _loop_mass(*body, A.armature, Q, M, ws)),
    }
    rows["bias C dq + G (RNEA)"] = {
        "ours_py": best_us(lambda: K.bias_forces(*body, A.gravity, q, dq, out), repeat),
        "ours_loop": per_eval(lambda: _loop_bias(*body, A.gravity, Q, DQ, zero, out, ws)),
    }
    rows["NS M a + C v + G"] = {
        "ours_py": best_us(
            lambda: K.ns_torque(*body, A.armature, A.gravity, q, dq, v, a, out), repeat
        ),
        "ours_loop": per_eval(
            lambda: _loop_ns(*body, A.armature, A.gravity, Q, DQ, V, AA, out, ws)
        ),
    }
    rows["C matrix"] = {
        "ours_py": best_us(lambda: K.coriolis_matrix(*body, q, dq, C), repeat),
        "ours_loop": per_eval(lambda: _loop_coriolis(*body, Q, DQ, C, ws)),
    }
    ref = pinocchio_tree(model)
    pm, pd = ref.model, ref.data
    rows["M (CRBA)"]["pinocchio"] = best_us(lambda: pin.crba(pm, pd, q), repeat)
    rows["bias C dq + G (RNEA)"]["pinocchio"] = best_us(
        lambda: pin.rnea(pm, pd, q, dq, zero), repeat
    )
    rows["NS M a + C v + G"]["pinocchio"] = best_us(lambda: pin.rnea(pm, pd, q, dq, a), repeat)
    rows["C matrix"]["pinocchio"] = best_us(
        lambda: pin.computeCoriolisMatrix(pm, pd, q, dq), repeat
    )
    return rows


def cpu_name() -> str:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    except OSError:
        return "unknown"
    for line in text.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", nargs="+", default=["paper", "ur5", "panda"])
    ap.add_argument("--loop", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time runs")
    args = ap.parse_args()
    import pinocchio as pin

    print(f"CPU: {cpu_name()} ({os.cpu_count()} logical CPUs)")
    print(f"Python {sys.version.split()[0]}, numpy {np.__version__}, pinocchio {pin.__version__}")
    if not args.no_compile:
        t0 = time.perf_counter()
        cold, warm = compile_times()
        print(f"\nCompile (first call, s), cold cache vs loaded from cache "
              f"[{time.perf_counter() - t0:.1f} s]:")  # fmt: skip
        for key in cold:
            print(f"  {key:<18} {cold[key]:7.2f}  {warm[key]:7.3f}")
        kernels = [k for k in cold if k != "import"]
        print(f"  {'all kernels':<18} {sum(cold[k] for k in kernels):7.2f}  "
              f"{sum(warm[k] for k in kernels):7.3f}")  # fmt: skip
    for name in args.arms:
        model = builtin_arm_model(name)
        rows = bench_arm(name, args.loop, args.repeat)
        print(f"\n{name} (n = {model.n}), µs per evaluation; loop = {args.loop} states")
        print(
            f"  {'':<22} {'ours, Python':>13} {'ours, loop':>11} {'Pinocchio':>10} {'Pin/loop':>9}"
        )
        for key, r in rows.items():
            ratio = r["pinocchio"] / r["ours_loop"]
            print(f"  {key:<22} {r['ours_py']:13.2f} {r['ours_loop']:11.3f} "
                  f"{r['pinocchio']:10.2f} {ratio:9.1f}")  # fmt: skip
    print(
        "\nPinocchio's NS column is rnea(q, dq, a) (v = dq): it has no M a + C v + G for v != dq."
    )


if __name__ == "__main__":
    main()
