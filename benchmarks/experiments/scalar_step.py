"""Experiment: the one-lane ROSW2 step with the template's arrays as local scalars, with and
without Numba's reference counting.

Generates, from the same tableau and in the same floating-point order, a one-lane step
whose 4x4 Cholesky factors, solves and stage vectors are local variables instead of the
template's workspace arrays (the plant dynamics and the fault law are the generated
module's own), checks that it gives the template's step bit for bit over 3000 steps, and
times both in loops compiled as usual, and the template's also in one compiled with
``_nrt=False`` (the workspaces allocated outside it), as the loop template's ``run_lanes``
is.

What it showed: with reference counting both forms took the same time (738 / 738 ns,
759 / 759 ns in two runs), which an earlier version of this page read as "the step is
bound by its chain of dependent operations". It was bound by the atomic reference-count
updates both forms share (the views and tuples the inlined pieces bind: the plant's fault
arrays, the workspace tuple). With a test suite on the other core (load 3): template
989.9 ns, scalar 1027.7 ns, template without reference counts 473.5 ns.

Run: NUMBA_NUM_THREADS=1 python benchmarks/experiments/scalar_step.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from ftcarm import codegen
from ftcarm.config.scenario import load_scenario
from ftcarm.sim import run_inputs

INP = run_inputs.run_inputs(load_scenario("paper"), "smc_rbf")
K = codegen.kernels(INP.parts(1))
PLANT = run_inputs.stack_models([INP])[0]
FRICTION = [g for g, n in enumerate(INP.fault_names) if n.startswith("friction.")]
NJ = 4


def _sum(head: str, terms: list[str], op: str) -> str:
    """``((head op t1) op t2) ...``: the template's left-to-right accumulation."""
    for t in terms:
        head = f"({head} {op} {t})"
    return head


def _cholesky(w, A: str, L: str) -> None:
    for a in range(NJ):
        for b in range(a + 1):
            e = _sum(f"{A}{a}{b}", [f"{L}{a}{k} * {L}{b}{k}" for k in range(b)], "-")
            if a == b:
                w(f"    acc = {e}")
                w("    if not acc > 0.0:\n        ok[0] = False\n        acc = 1.0")
                w(f"    d = np.sqrt(acc)\n    {L}{a}{a} = d\n    {L}i{a} = 1.0 / d")
            else:
                w(f"    {L}{a}{b} = {e} * {L}i{b}")


def _solve(w, L: str, b: str, x: str) -> None:
    for a in range(NJ):
        w(f"    {x}{a} = {_sum(f'{b}{a}', [f'{L}{a}{k} * {x}{k}' for k in range(a)], '-')}"
          f" * {L}i{a}")  # fmt: skip
    for a in range(NJ - 1, -1, -1):
        e = _sum(f"{x}{a}", [f"{L}{k}{a} * {x}{k}" for k in range(a + 1, NJ)], "-")
        w(f"    {x}{a} = {e} * {L}i{a}")


def source() -> str:
    """The scalar step's source (``rosenbrock_step``'s operations, unrolled)."""
    TA, TC, TM, NS = K.TA, K.TC, K.TM, K.NS
    lines: list[str] = []
    w = lines.append
    w("def step_s(plant, runs, q, dq, tau_app, act, h, q_out, dq_out, ok, Mi, F, fst):")
    w("    ih0 = 1.0 / (h[0] * GAMMA)\n    ih1 = 1.0 / h[0]")
    w("    qi = np.empty((NJ, 1))\n    dqi = np.empty((NJ, 1))")
    for r in range(NJ):
        w(f"    q{r} = q[{r}, 0]\n    v{r} = dq[{r}, 0]")
    for i in range(NS):
        for r in range(NJ):
            eq = _sum(f"q{r}", [f"{TA[i, j]!r} * uq{j}_{r}" for j in range(i)], "+")
            ev = _sum(f"v{r}", [f"{TA[i, j]!r} * uv{j}_{r}" for j in range(i)], "+")
            w(f"    qi{r} = {eq}\n    dqi{r} = {ev}")
            w(f"    qi[{r}, 0] = qi{r}\n    dqi[{r}, 0] = dqi{r}")
        w("    plant_dynamics(plant.arm, runs, qi, dqi, Mi, F, None)")
        for r in range(NJ):
            w(f"    f, D{r} = fault_force(plant.faults, runs[0], act, 0, {r}, qi{r}, dqi{r})")
            w(f"    F{r} = (tau_app[{r}, 0] - F[{r}, 0]) - f")
        if i == 0:
            for r in range(NJ):
                for c in range(NJ):
                    w(f"    M0_{r}{c} = Mi[{r}, {c}, 0]\n    A{r}{c} = M0_{r}{c} * ih0")
                w(f"    A{r}{r} += D{r}")
            _cholesky(w, "A", "W")
            for r in range(NJ):
                w(f"    rhs{r} = F{r}")
        else:
            for r in range(NJ):
                for c in range(r + 1):
                    w(f"    B{r}{c} = Mi[{r}, {c}, 0]")
            _cholesky(w, "B", "L")
            _solve(w, "L", "F", "fv")
            for r in range(NJ):
                terms = [f"{TC[i, j]!r} * ih1 * uv{j}_{r}" for j in range(i)]
                w(f"    fv{r} = {_sum(f'fv{r}', terms, '+')}")
            for r in range(NJ):
                w(f"    rhs{r} = {_sum('0.0', [f'M0_{r}{c} * fv{c}' for c in range(NJ)], '+')}")
        _solve(w, "W", "rhs", "rhs")
        for r in range(NJ):
            rq = _sum(f"dqi{r}", [f"{TC[i, j]!r} * ih1 * uq{j}_{r}" for j in range(i)], "+")
            w(f"    uv{i}_{r} = rhs{r}\n    uq{i}_{r} = (h[0] * GAMMA) * ({rq} + rhs{r})")
    for r in range(NJ):
        eq = _sum(f"q{r}", [f"{TM[i]!r} * uq{i}_{r}" for i in range(NS)], "+")
        ev = _sum(f"v{r}", [f"{TM[i]!r} * uv{i}_{r}" for i in range(NS)], "+")
        w(f"    q_out[{r}, 0] = {eq}\n    dq_out[{r}, 0] = {ev}")
    return "\n".join(lines)


_NS = {"np": np, "NJ": NJ, "GAMMA": K.GAMMA, "plant_dynamics": K.plant_dynamics,
       "fault_force": K.fault_force}  # fmt: skip
exec(compile(source(), "<scalar_step>", "exec"), _NS)
step_s = njit(inline="always")(_NS["step_s"])


@njit
def _states():
    q, dq = np.empty((4, 1)), np.empty((4, 1))
    for i in range(4):
        q[i, 0] = 0.1 * i
        dq[i, 0] = 0.3 - 0.1 * i
    return q, dq


@njit
def _scratch():
    """The loops' arrays: state, outputs, torque, flags, step, runs, and the scalar step's
    M(q_i), F and fault memory (the template's step brings its own workspace)."""
    q, dq = _states()
    return (q, dq, np.empty((4, 1)), np.empty((4, 1)), np.ones((4, 1)),
            np.ones(1, dtype=np.bool_), np.full(1, 1e-3), np.zeros(1, dtype=np.int64),
            np.empty((4, 4, 1)), np.empty((4, 1)), np.zeros(1))  # fmt: skip


def _scalar_steps(plant, act, n, q, dq, qo, dqo, tau, ok, h, runs, Mi, F, fst, sws):
    for _ in range(n):
        step_s(plant, runs, q, dq, tau, act, h, qo, dqo, ok, Mi, F, fst)
        for i in range(4):  # not q[:, :] = qo, which may copy (allocate) first
            q[i, 0] = qo[i, 0]
            dq[i, 0] = dqo[i, 0]


def _template_steps(plant, act, n, q, dq, qo, dqo, tau, ok, h, runs, Mi, F, fst, sws):
    for _ in range(n):
        K.rosenbrock_step(plant, runs, runs, q, dq, tau, act, h, qo, dqo, ok, sws)
        for i in range(4):  # not q[:, :] = qo, which may copy (allocate) first
            q[i, 0] = qo[i, 0]
            dq[i, 0] = dqo[i, 0]


def _loop(steps):
    """A compiled loop of ``steps`` over fresh scratch, which returns the final state."""

    @njit
    def loop(plant, act, n):
        a = _scratch()
        steps(plant, act, n, *a, K.make_step_workspace())
        return a[0], a[1]

    return loop


# each step form in a loop compiled as usual; the template's also in one without
# reference counts (the scalar form allocates its locals' arrays, which needs them)
loop_scalar = _loop(njit(_scalar_steps))
loop_template = _loop(njit(_template_steps))
loop_template_nonrt = _loop(njit(_nrt=False)(_template_steps))


def best_ns(fn, n: int = 30000) -> float:
    best = 1e9
    for _ in range(7):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e9


def main() -> None:
    act = np.zeros((1, len(INP.fault_names)), dtype=np.bool_)
    act[:, FRICTION] = True
    loops = {
        "template": loop_template,
        "scalar": loop_scalar,
        "template, _nrt=False": loop_template_nonrt,
    }
    ref = loop_template(PLANT, act, 3000)
    for name, loop in loops.items():
        a = loop(PLANT, act, 3000)
        same = np.array_equal(a[0], ref[0]) and np.array_equal(a[1], ref[1])
        print(f"{name}: bit-identical to the template over 3000 steps: {same}")
    print("one ROSW2 step, friction on:")
    for name, loop in loops.items():
        print(f"  {name:22s} {best_ns(lambda n, loop=loop: loop(PLANT, act, n)):7.1f} ns")


if __name__ == "__main__":
    main()
