"""Time the arm's dynamics and kinematics against Pinocchio, in one run.

    python benchmarks/bench_arm.py [--arm paper] [--repeat 7] [--batch 1024] [--threads N]

For M, C, G, the bias forces and the tool position it prints µs per call for

- ``ArmModel`` methods, one state: the public API (shape checks, output allocation);
- kernels, one state: ``ftcarm.dynamics.dh`` called from Python with
  preallocated outputs (Numba's dispatch, ~0.5 µs, included);
- kernels in a compiled loop: the same kernel called from an ``njit`` loop over
  B different states, the way the closed-loop simulator calls it (no dispatch),
  per call;
- ``ArmModel`` methods on a batch of B states: µs per batch and per state
  (``prange`` over B, on ``--threads`` Numba threads; a parallel batch waits
  for its slowest thread, so on a loaded machine time it with ``--threads 1``);
- Pinocchio's Python bindings (``crba``, ``computeCoriolisMatrix``,
  ``computeGeneralizedGravity``, ``nonLinearEffects``,
  ``framesForwardKinematics``), one state;

and the ratios Pinocchio / ours. Everything is compiled and warmed up before
timing; each figure is the best of ``--repeat`` rounds of ``time.perf_counter``
over a loop long enough to take about ``--round-ms`` milliseconds.
"""

from __future__ import annotations

import argparse
import platform
from collections.abc import Callable

import numba
import numpy as np
from _timing import best_us
from numba import njit

from ftcarm import load_arm
from ftcarm.dynamics import dh as K
from ftcarm.model.tree import ArmModel


# Compiled loops: each calls one kernel once per state of Q (so nothing is loop-invariant).
@njit(cache=False)
def _loop_mass(dh, m, c, Ii, arma, Q, out):
    for b in range(Q.shape[0]):
        K.mass_matrix(dh, m, c, Ii, arma, Q[b], out[b])


@njit(cache=False)
def _loop_coriolis(dh, m, c, Ii, Q, DQ, out):
    for b in range(Q.shape[0]):
        K.coriolis_matrix(dh, m, c, Ii, Q[b], DQ[b], out[b])


@njit(cache=False)
def _loop_gravity(dh, m, c, g, Q, out):
    for b in range(Q.shape[0]):
        K.gravity(dh, m, c, g, Q[b], out[b])


@njit(cache=False)
def _loop_bias(dh, m, c, Ii, g, Q, DQ, out):
    for b in range(Q.shape[0]):
        K.bias_forces(dh, m, c, Ii, g, Q[b], DQ[b], out[b])


@njit(cache=False)
def _loop_tool(dh, tool, Q, out):
    for b in range(Q.shape[0]):
        K.tool_position(dh, tool, Q[b], out[b])


def cases(arm: ArmModel, batch: int, seed: int) -> dict[str, dict[str, Callable[[], object]]]:
    """Per quantity: the callables to time, keyed by column (``arm`` read from DH: the
    kernels take its table's arrays)."""
    import pinocchio as pin

    from ftcarm.oracles.pinocchio_model import pinocchio_arm

    rng = np.random.default_rng(seed)
    n = arm.n
    q, dq = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)
    Q, DQ = rng.uniform(-np.pi, np.pi, (batch, n)), rng.uniform(-3.0, 3.0, (batch, n))
    t = arm.dh
    dh, m, c, Ii, arma = t.dh, t.masses, t.coms, t.inertias, t.armatures
    g, tool = t.gvec, t.tool_point
    out_nn, out_n, out_3 = np.empty((n, n)), np.empty(n), np.empty(3)
    OUT_nn, OUT_n, OUT_3 = np.empty((batch, n, n)), np.empty((batch, n)), np.empty((batch, 3))
    oracle = pinocchio_arm(arm)
    model, data, frame = oracle.model, oracle.data, oracle.tool_frame

    def pin_tool() -> object:
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[frame].translation

    return {
        "M": {
            "method": lambda: arm.mass_matrix(q),
            "kernel": lambda: K.mass_matrix(dh, m, c, Ii, arma, q, out_nn),
            "loop": lambda: _loop_mass(dh, m, c, Ii, arma, Q, OUT_nn),
            "batch": lambda: arm.mass_matrix(Q),
            "pinocchio": lambda: pin.crba(model, data, q),
        },
        "C": {
            "method": lambda: arm.coriolis_matrix(q, dq),
            "kernel": lambda: K.coriolis_matrix(dh, m, c, Ii, q, dq, out_nn),
            "loop": lambda: _loop_coriolis(dh, m, c, Ii, Q, DQ, OUT_nn),
            "batch": lambda: arm.coriolis_matrix(Q, DQ),
            "pinocchio": lambda: pin.computeCoriolisMatrix(model, data, q, dq),
        },
        "G": {
            "method": lambda: arm.gravity(q),
            "kernel": lambda: K.gravity(dh, m, c, g, q, out_n),
            "loop": lambda: _loop_gravity(dh, m, c, g, Q, OUT_n),
            "batch": lambda: arm.gravity(Q),
            "pinocchio": lambda: pin.computeGeneralizedGravity(model, data, q),
        },
        "bias_forces": {
            "method": lambda: arm.bias_forces(q, dq),
            "kernel": lambda: K.bias_forces(dh, m, c, Ii, g, q, dq, out_n),
            "loop": lambda: _loop_bias(dh, m, c, Ii, g, Q, DQ, OUT_n),
            "batch": lambda: arm.bias_forces(Q, DQ),
            "pinocchio": lambda: pin.nonLinearEffects(model, data, q, dq),
        },
        "tool_position": {
            "method": lambda: arm.tool_position(q),
            "kernel": lambda: K.tool_position(dh, tool, q, out_3),
            "loop": lambda: _loop_tool(dh, tool, Q, OUT_3),
            "batch": lambda: arm.tool_position(Q),
            "pinocchio": pin_tool,
        },
    }


PINOCCHIO_NAMES = {
    "M": "crba",
    "C": "computeCoriolisMatrix",
    "G": "computeGeneralizedGravity",
    "bias_forces": "nonLinearEffects",
    "tool_position": "framesForwardKinematics",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arm", default="paper", help="built-in arm name or TOML path")
    parser.add_argument("--repeat", type=int, default=7, help="rounds per figure (best kept)")
    parser.add_argument("--batch", type=int, default=1024, help="states per batched call")
    parser.add_argument("--round-ms", type=float, default=20.0, help="length of one round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads", type=int, default=None, help="Numba threads for the batch (default: all)"
    )
    args = parser.parse_args(argv)
    if args.threads is not None:
        numba.set_num_threads(args.threads)

    import pinocchio as pin

    arm = load_arm(args.arm)
    table = cases(arm, args.batch, args.seed)
    B = args.batch
    print(
        f"# arm {arm.name!r}, n = {arm.n}; batch B = {B}; best of {args.repeat} rounds of "
        f"~{args.round_ms:g} ms"
    )
    print(
        f"# numba {numba.__version__} ({numba.get_num_threads()} threads), numpy "
        f"{np.__version__}, pinocchio {pin.__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}"
    )
    print("# times in µs; ratio = Pinocchio time / ours (> 1: ours is faster)")
    print()
    head = (
        "| quantity | Arm method | kernel | kernel in njit loop | batch / call | batch / state "
        "| Pinocchio | Pinocchio call | ratio method | ratio kernel | ratio njit loop "
        "| ratio batch/state |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name, fns in table.items():
        t = {col: best_us(fn, args.repeat, args.round_ms / 1e3) for col, fn in fns.items()}
        loop, per_state, pin_t = t["loop"] / B, t["batch"] / B, t["pinocchio"]
        print(
            f"| {name} | {t['method']:.2f} | {t['kernel']:.2f} | {loop:.2f} | {t['batch']:.1f} "
            f"| {per_state:.3f} | {pin_t:.2f} | {PINOCCHIO_NAMES[name]} "
            f"| {pin_t / t['method']:.2f} | {pin_t / t['kernel']:.2f} | {pin_t / loop:.2f} "
            f"| {pin_t / per_state:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
