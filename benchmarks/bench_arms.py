"""Any arm: the lean Python + Pinocchio baseline against ftcarm, per arm and controller.

    python benchmarks/bench_arms.py [--quick] [--repeat R] [--lanes L] [--threads T]
        [--batch-paper N] [--batch-ur5 N] [--batch-panda N] [--batch-repeat K]
        [--arms paper ur5 panda] [--substeps N] [--no-cold] [--no-fresh-install] [--json PATH]

What the issue "Any arm" asks under "Must show" -> Speed, measured in one process (the
cold-start parts in subprocesses it starts) and printed as one report. Arms and their
scenarios: paper (``paper``, 4-joint DH arm), ur5 (``ur5-faults``, 6-joint tree), panda
(``panda-faults``, 7-joint tree); every controller the scenario has (smc, smc_rbf, pd_g).

(1) lean baseline, as the issue defines it: a plain Python loop with Pinocchio
    (``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``) and NumPy,
    nothing else. Plant on the scenario's ``plant_arm``: semi-implicit Euler at
    h = 1 ms, the friction linearized once per step, i.e. solve
    ``(M/h + diag(b + c/psi sech^2(v/psi))) dv = alpha tau - C v - G - (b v + c tanh(v/psi))``
    with ``np.linalg.solve``, then ``v += dv``, ``q += h v``. Controller in NumPy on the
    Pinocchio M, C, G of the nominal ``arm`` every Ts, zero-order hold: smc / smc_rbf as
    bench_sim's ``baseline_control`` (eqs. 10, 13-15, 21, consistent law), pd_g
    ``tau = Kp (qd - q) + Kd (dqd - dq) + G``. Gains: the scenario's. Faults: the
    scenario's Friction and Efficiency (bench_sim's ``baseline_faults``), switched at the
    controller samples. One 30 s run each (``--quick``: 3 s, extrapolated x10; no fault
    acts in the first 3 s, so that extrapolation leaves out the friction terms' cost).
    The Pinocchio model: ``pinocchio_arm`` for a DH arm, ``pinocchio_tree`` for a tree
    (its joints in Pinocchio's depth-first order: the loop runs in that order and the
    log is permuted back; the built-in arms are chains, so the order is the identity).
(2) ftcarm: ``simulate(sc, controller)`` after warm-up, best of R; ratio baseline / ftcarm.
(3) batch: ``simulate_batch`` of N copies of the scenario with varied faults (bench_sim's
    ``robustness_scenarios``: alpha ~ U(0.2, 1), friction scale ~ U(0.5, 2), friction
    onset ~ U(5, 15) s, efficiency onset ~ U(15, 25) s) under smc_rbf, ``lanes`` runs per
    SIMD group, on ``--threads`` Numba threads: best of K batches, runs/s. A chunk of
    ``lanes`` runs goes to one thread, so N = lanes (the ur5 and panda defaults) runs on
    one core; such a batch is also timed at lanes = ceil(N / threads), for information.
(4) cold ``python -m ftcarm run NAME --out TMP --no-figures`` per scenario, in a
    subprocess: "cold" is a fresh empty ``FTCARM_CACHE_DIR`` (every generated kernel
    module written again, SymPy included, and compiled), with Numba's cache of ftcarm's
    own modules (``src/ftcarm/__pycache__``) as installed: that cache is not cleared.
    "warm" is a second run on the same cache. "fresh install" also points
    ``NUMBA_CACHE_DIR`` at an empty temporary folder (nothing is deleted; Numba then
    compiles ftcarm's own modules too, as after a fresh install).
(5) generation and compile time by arm, in one subprocess per arm with a fresh empty
    ``FTCARM_CACHE_DIR``, per controller in the scenario's order: ``codegen.kernels(parts)``
    split into ``module_source(parts)`` (timed by a wrapper around it inside that call:
    SymPy for the paper arm's generated dynamics and controller terms, none for tree
    arms; the plant part's SymPy results are cached within the process, so the first
    controller's row carries them) and the rest (write and import the module); then the
    first ``simulate`` (compiles ``run_chunk``) and a second one (the run alone):
    compile = first - second. Plus the ``lanes``-lane module for smc_rbf
    (``simulate_batch`` of two runs, first minus second call).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from _timing import best_of
from bench_sim import baseline_control, baseline_faults, baseline_run, robustness_scenarios
from bench_tree import cpu_name

from ftcarm.components.controllers import LAWS, rbf_centers
from ftcarm.components.metrics import rmse
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import Scenario, load_scenario
from ftcarm.model.tree import ArmModel
from ftcarm.sim import result, simulator
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate, simulate_batch

ARMS = {"paper": "paper", "ur5": "ur5-faults", "panda": "panda-faults"}
BATCH = {"paper": 64, "ur5": 32, "panda": 32}
TARGET_RATIO = 50.0
TARGET_RUNS_PER_S = {"paper": 100.0, "panda": 30.0}
TARGET_COLD_S = 30.0


# ---------------------------------------------------------------- (1) the lean baseline


def pinocchio_of(arm: Any) -> tuple[Any, Any, np.ndarray]:
    """``(model, data, order)`` of a Pinocchio model of ``arm``; ``order[k]`` is the arm's
    joint at Pinocchio's joint k (the identity for a DH arm and for a chain)."""
    if isinstance(arm, ArmModel):
        from ftcarm.oracles.pinocchio_tree import pinocchio_tree

        p = pinocchio_tree(arm)
        return p.model, p.data, np.asarray(p.order)
    from ftcarm.oracles.pinocchio_model import pinocchio_arm

    p = pinocchio_arm(arm)
    return p.model, p.data, np.arange(arm.n)


def model_check(sc: Scenario) -> float:
    """Largest relative difference of Pinocchio's M and G against ftcarm's arm at 3 states:
    the baseline's model is the scenario's arm."""
    import pinocchio as pin

    model, data, order = pinocchio_of(sc.arm)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, sc.arm.n)
        qp = np.ascontiguousarray(q[order])
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(model, data, qp).copy()
        M_ours = np.asarray(sc.arm.mass_matrix(q))[np.ix_(order, order)]
        G_ours = np.asarray(sc.arm.gravity(q))[order]
        worst = max(
            worst,
            float(np.max(np.abs(M - M_ours)) / np.max(np.abs(M_ours))),
            float(np.max(np.abs(G - G_ours)) / max(np.max(np.abs(G_ours)), 1e-300)),
        )
    return worst


def lean_baseline(sc: Scenario, controller: str, duration: float, h: float = 1e-3) -> dict:
    """One closed-loop run as the issue's lean baseline: Python, NumPy, Pinocchio."""
    import pinocchio as pin

    pm, pdat, order = pinocchio_of(sc.plant_arm)
    nm, nd, order_nom = pinocchio_of(sc.arm)
    assert np.array_equal(order, order_nom), "plant and nominal arm in different joint orders"
    n = sc.arm.n
    P = order  # the run works in Pinocchio's order: arrays indexed by P
    ts = sc.simulation.sample_time
    n_samples = round(duration / ts) + 1
    steps_per_sample = round(ts / h)
    t = np.arange(n_samples) * ts
    ref = joint_reference(sc.arm, sc.reference, t)  # input data, outside the timing
    qr, dqr, ddqr = (np.ascontiguousarray(x[:, P]) for x in (ref.q, ref.dq, ref.ddq))
    fa = baseline_faults(sc)
    b, c, psi, alpha = fa.b[P], fa.c[P], fa.psi[P], fa.alpha[P]
    params = sc.controllers[controller]
    pdg = params.kind == "pd_g"
    generic = params.kind not in ("smc", "smc_rbf", "pd_g")
    lim = result.torque_limits(sc)[P]
    if generic:  # no NumPy law here: ftcarm's compiled step (faster than NumPy: a lower bound)
        assert np.array_equal(P, np.arange(n)), "the generic controller needs the model's order"
        n_full = result.sample_count(sc.simulation.duration, ts)
        q_range = simulator._reference_cached(sc.arm, sc.reference, ts, n_full)[1]
        ctrl = make_controller(params.kind, sc.arm, params, ts, q_range=q_range, seed=sc.seed)
        x = ctrl.initial_state()
        ctrl.step(0.0, qr[0], np.zeros(n), (qr[0], dqr[0], ddqr[0]), x)  # compiled before timing
        gains, net, W = None, None, None
    elif pdg:
        kp, kd = np.asarray(params.kp, dtype=float)[P], np.asarray(params.kd, dtype=float)[P]
        gains, net, W = None, None, None
    else:
        gains = tuple(np.asarray(x, dtype=float)[P] for x in (params.lam, params.k, params.eta))
        rbf = params.rbf
        if rbf is None:
            net, W = None, np.zeros((0, n))
        else:  # the simulator's centres: from the full run's reference range
            n_full = result.sample_count(sc.simulation.duration, ts)
            q_range = simulator._reference_cached(sc.arm, sc.reference, ts, n_full)[1]
            mu = rbf_centers(rbf, n, q_range, sc.seed)
            net = (
                mu[:, :n][:, P],
                mu[:, n:][:, P],
                1.0 / rbf.width**2,
                LAWS[rbf.law],
                rbf.gain,
                rbf.leakage,
            )
            W = np.zeros((rbf.neurons, n))
    diag = np.arange(n) * (n + 1)  # the diagonal of an (n, n) array, flat
    q_log = np.empty((n_samples, n))
    q, v = qr[0].copy(), np.zeros(n)

    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n_samples):
        q_log[k] = q
        if k == n_samples - 1:
            break
        # controller at t_k on the nominal arm's Pinocchio M, C, G; held over [t_k, t_k + Ts)
        if generic:
            tau, x, _ = ctrl.step(k * ts, q, v, (qr[k], dqr[k], ddqr[k]), x)
        elif pdg:
            G = pin.computeGeneralizedGravity(nm, nd, q)
            tau = kp * (qr[k] - q) + kd * (dqr[k] - v) + G
        else:
            tau, W = baseline_control(pin, nm, nd, gains, net, ts, q, v, qr[k], dqr[k], ddqr[k], W)
        tau = np.minimum(np.maximum(tau, -lim), lim)  # the drives' limits ([plant] torque_limit)
        tk = k * ts
        fric_on = fa.fric_onset <= tk < fa.fric_end
        tau_eff = alpha * tau if fa.eff_onset <= tk < fa.eff_end else tau
        # plant: semi-implicit Euler, friction linearized, one solve per step
        for _ in range(steps_per_sample):
            M = pin.crba(pm, pdat, q)
            A = (np.triu(M) + np.triu(M, 1).T) / h
            rhs = tau_eff - pin.computeCoriolisMatrix(pm, pdat, q, v) @ v
            rhs -= pin.computeGeneralizedGravity(pm, pdat, q)
            if fric_on:
                th = np.tanh(v / psi)
                rhs -= b * v + c * th
                A.flat[diag] += b + c / psi * (1.0 - th * th)
            v = v + np.linalg.solve(A, rhs)
            q = q + h * v
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    q_model = np.empty_like(q_log)
    q_model[:, P] = q_log
    steps = (n_samples - 1) * steps_per_sample
    return {
        "t": t,
        "q": q_model,
        "q_ref": ref.q,
        "wall_s": wall,
        "cpu_s": cpu,
        "plant_steps": steps,
        "samples": n_samples,
    }


# ---------------------------------------------------------------- (4) cold `ftcarm run`


def _run_cli(name: str, out: Path, env: dict[str, str]) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "ftcarm", "run", name, "--out", str(out), "--no-figures"]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode:
        tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
        return {"s": math.nan, "rc": res.returncode, "error": " | ".join(tail)}
    return {"s": wall, "rc": 0}


def cli_times(name: str, fresh_install: bool) -> dict[str, dict[str, Any]]:
    """``ftcarm run NAME`` wall times: cold (fresh FTCARM_CACHE_DIR), warm (same cache) and,
    with ``fresh_install``, with a fresh NUMBA_CACHE_DIR as well."""
    out: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-arms-") as tmp:
        env = dict(os.environ, FTCARM_CACHE_DIR=f"{tmp}/ftcarm-cache")
        out["cold"] = _run_cli(name, Path(tmp, "r0"), env)
        out["warm"] = _run_cli(name, Path(tmp, "r1"), env)
        if fresh_install:
            env2 = dict(
                os.environ,
                FTCARM_CACHE_DIR=f"{tmp}/ftcarm-cache2",
                NUMBA_CACHE_DIR=f"{tmp}/numba-cache",
            )
            out["fresh_install"] = _run_cli(name, Path(tmp, "r2"), env2)
    return out


# ---------------------------------------------------------------- (5) generation + compile

_COMPILE = r"""
import json, sys, time
t0 = time.perf_counter()
from ftcarm import codegen, simulator
from ftcarm.config.scenario import load_scenario
from ftcarm.sim.simulator import simulate, simulate_batch
from bench_sim import robustness_scenarios
name, lanes = sys.argv[1], int(sys.argv[2])
sc = load_scenario(name)
rows = [{"what": "import + load_scenario", "s": time.perf_counter() - t0}]
gen = []  # (seconds, lines) of each module_source call, as codegen.load makes it
source = codegen.module_source

def timed_source(parts):
    t0 = time.perf_counter()
    src = source(parts)
    gen.append((time.perf_counter() - t0, src.count("\n")))
    return src

codegen.load.module_source = timed_source  # looked up as a global by codegen.load

def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0

def row(what, nl, parts, first, second):
    gen.clear()
    _, t_mod = timed(lambda: codegen.kernels(parts))
    assert len(gen) == 1, gen
    r1, t_first = timed(first)
    _, t_second = timed(second)
    ok = all(r.success for r in (r1 if isinstance(r1, list) else [r1]))
    rows.append({"what": what, "lanes": nl, "generated": bool(parts.generated),
                 "kind": parts.kind, "source_lines": gen[0][1], "module_source_s": gen[0][0],
                 "kernels_s": t_mod, "write_import_s": t_mod - gen[0][0],
                 "first_simulate_s": t_first, "second_simulate_s": t_second,
                 "compile_s": t_first - t_second, "ok": bool(ok)})

for c in sc.controllers:
    run = lambda c=c: simulate(sc, c)
    row(c, 1, simulator._inputs(sc, c).parts(1), run, run)
if "smc_rbf" in sc.controllers and lanes > 1:
    two = robustness_scenarios(sc, 2, seed=99)
    run = lambda: simulate_batch(two, "smc_rbf", lanes=lanes)
    row("smc_rbf", lanes, simulator._inputs(sc, "smc_rbf").parts(lanes), run, run)
print(json.dumps(rows))
"""


def compile_table(name: str, lanes: int) -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory(prefix="bench-arms-cc-") as tmp:
        env = dict(os.environ, FTCARM_CACHE_DIR=tmp)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(Path(__file__).resolve().parent), *filter(None, [env.get("PYTHONPATH")])]
        )
        res = subprocess.run(
            [sys.executable, "-c", _COMPILE, name, str(lanes)],
            env=env,
            capture_output=True,
            text=True,
        )
    if res.returncode:
        raise RuntimeError(f"compile-time subprocess for {name} failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- the report


def batch_lanes(runs: int, lanes: int, threads: int) -> tuple[int, ...]:
    """The lanes (3) times: ``lanes``, and ``ceil(runs / threads)`` too where ``runs`` make
    fewer chunks of ``lanes`` than there are threads (a chunk runs on one thread)."""
    if -(-runs // lanes) < threads:
        return (lanes, -(-runs // threads))
    return (lanes,)


def _yes(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 s baseline runs, extrapolated x10")
    ap.add_argument("--repeat", type=int, default=5, help="rounds of simulate (best kept)")
    ap.add_argument(
        "--lanes",
        type=int,
        default=simulator.DEFAULT_LANES,
        help=f"runs per SIMD group in (3) (default {simulator.DEFAULT_LANES})",
    )
    ap.add_argument("--threads", type=int, default=2, help="Numba threads for (3) (default 2)")
    for arm, n in BATCH.items():
        ap.add_argument(f"--batch-{arm}", type=int, default=n, help=f"runs in (3), default {n}")
    ap.add_argument("--batch-repeat", type=int, default=3, help="batches in (3) (best kept)")
    ap.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    ap.add_argument("--no-cold", action="store_true", help="skip (4) and (5) (subprocesses)")
    ap.add_argument(
        "--no-fresh-install", action="store_true", help="skip the fresh-NUMBA_CACHE_DIR runs in (4)"
    )
    ap.add_argument("--json", help="also write every number to this JSON file")
    ap.add_argument(
        "--substeps", type=int, default=None,
        help="plant steps per sample for every scenario (default: each scenario's own, "
        "paper 10, ur5 and panda 40; 10 is the baseline's 1 ms step)",
    )  # fmt: skip
    ap.add_argument(
        "--all-controllers", action="store_true",
        help="every registered controller on each arm's scenario (ftcarm compare's set), "
        "not only the scenario's own",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.lanes <= 0:
        ap.error("--lanes must be > 0")
    import pinocchio as pin

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    threads = numba.get_num_threads()
    base_duration = 3.0 if args.quick else 30.0
    load0 = os.getloadavg()
    report: dict[str, Any] = {
        "quick": args.quick,
        "machine": {
            "cpu": cpu_name(),
            "cpus": os.cpu_count(),
            "numba_threads": threads,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "pinocchio": pin.__version__,
            "loadavg_start": list(load0),
        },
        "arms": {},
    }
    print("# bench_arms: per arm and controller, lean baseline (Python + Pinocchio) vs ftcarm")
    print(
        f"# CPU: {report['machine']['cpu']} ({os.cpu_count()} logical CPUs, {platform.machine()})"
    )
    print(
        f"# Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
        f", pinocchio {pin.__version__}; numba threads {threads}"
    )
    print(
        f"# load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} (1, 5, 15 min; other "
        "processes share these cores: in-process times are best-of)"
    )
    print(f"# FTCARM_CACHE_DIR={os.environ.get('FTCARM_CACHE_DIR', '(default)')}")
    if args.all_controllers:
        from ftcarm.analysis.compare import comparison_scenario

        scs = {arm: comparison_scenario(ARMS[arm], None) for arm in args.arms}
    else:
        scs = {arm: load_scenario(ARMS[arm]) for arm in args.arms}
    if args.substeps is not None:
        for arm, sc in scs.items():
            sim = dataclasses.replace(sc.simulation, substeps=args.substeps)
            scs[arm] = sc.replace(simulation=sim)

    # ---- warm-up: every module this process runs (compiled, or loaded from the cache)
    t0 = time.perf_counter()
    for arm, sc in scs.items():
        for c in sc.controllers:
            simulate(sc, c)
        for lanes in batch_lanes(getattr(args, f"batch_{arm}"), args.lanes, threads):
            simulate_batch(robustness_scenarios(sc, 2, seed=99), "smc_rbf", lanes=lanes)
    print(f"# warm-up (cache load or compile + first runs): {time.perf_counter() - t0:.2f} s")
    for arm, sc in scs.items():
        print(
            f"# {arm}: scenario {sc.name!r}, {type(sc.arm).__name__} n = {sc.arm.n}, "
            f"{sc.simulation.duration:g} s, Ts = {sc.simulation.sample_time:g} s, "
            f"{sc.simulation.substeps} {sc.simulation.integrator} steps per sample; "
            f"controllers {', '.join(sc.controllers)}; Pinocchio model vs ftcarm's arm "
            f"(M, G at 3 states): {model_check(sc):.1e} relative"
        )

    # ---- (1) and (2)
    print()
    print(
        "## (1) lean baseline (Python loop, Pinocchio crba + computeCoriolisMatrix + "
        "computeGeneralizedGravity, NumPy solve, semi-implicit Euler h = 1 ms) and"
    )
    print(f"## (2) ftcarm.simulate (warm, best of {args.repeat}); ratio = baseline / ftcarm")
    if args.quick:
        print(
            f"#   --quick: baseline runs of {base_duration:g} s, times extrapolated x"
            f"{30.0 / base_duration:g} to 30 s (no fault acts before 10 s: the friction "
            "terms are not in the measured part)"
        )
    print(
        "#   baseline: one run, wall time (CPU time of the process beside it: if the two "
        "differ, other work took the core); ftcarm: best wall time; the ratio is wall / wall"
    )
    print(
        f"  {'arm':6s} {'ctrl':8s} {'baseline s':>10s} {'(cpu s)':>8s} {'µs/step':>8s} "
        f"{'ftcarm ms':>10s} {'ratio':>7s} {'(cpu)':>7s} {'>= 50x':>6s}   RMSE deg (mean over "
        "joints) baseline / ftcarm; max |q_baseline - q_ftcarm| deg"
    )
    for arm, sc in scs.items():
        T = sc.simulation.duration
        rows: dict[str, Any] = {}
        for c in sc.controllers:
            b = lean_baseline(sc, c, base_duration)
            b30 = b["wall_s"] * T / base_duration
            c30 = b["cpu_s"] * T / base_duration
            one = best_of(lambda sc=sc, c=c: simulate(sc, c), args.repeat)
            res = simulate(sc, c)
            k = b["t"].size
            rb = rmse(b["t"], b["q"] - b["q_ref"])
            rf = rmse(b["t"], res.q[:k] - res.q_ref[:k])
            dq = float(np.degrees(np.nanmax(np.abs(b["q"] - res.q[:k]))))
            ratio = b30 / one
            rows[c] = {
                "baseline_s_per_run": b30,
                "baseline_cpu_s_per_run": c30,
                "baseline_measured_s": b["wall_s"],
                "baseline_duration_s": base_duration,
                "plant_steps": b["plant_steps"],
                "baseline_us_per_step": b["wall_s"] / b["plant_steps"] * 1e6,
                "simulate_s": one,
                "ratio": ratio,
                "ratio_baseline_cpu": c30 / one,
                "target_met": ratio >= TARGET_RATIO,
                "rmse_deg_baseline": rb.tolist(),
                "rmse_deg_ftcarm": rf.tolist(),
                "max_dq_deg": dq,
                "ftcarm_success": bool(res.success),
            }
            print(
                f"  {arm:6s} {c:8s} {b30:10.3f} {c30:8.3f} "
                f"{rows[c]['baseline_us_per_step']:8.1f} {one * 1e3:10.2f} {ratio:6.1f}x "
                f"{c30 / one:6.1f}x {'ok' if ratio >= TARGET_RATIO else 'NO':>6s}   "
                f"{np.mean(rb):.4f} / {np.mean(rf):.4f}; {dq:.4f}"
                + ("" if res.success else f"  (ftcarm: {res.message})")
            )
        report["arms"][arm] = {"scenario": sc.name, "n": sc.arm.n, "runs": rows}
        if arm == "paper":  # the Newton baseline docs/performance.md's ratios are against
            for c in (c for c in sc.controllers if sc.controllers[c].kind in ("smc", "smc_rbf")):
                nb = baseline_run(sc, c, base_duration)
                n30 = nb.wall_s * T / base_duration
                rows[c]["bench_sim_newton_baseline_s"] = n30
                print(
                    f"  {'':6s} {c:8s} for reference, bench_sim.baseline_run (nonLinearEffects, "
                    f"Newton on the implicit friction, {nb.newton_iterations:.2f} solves per "
                    f"step): {n30:.3f} s, {n30 / rows[c]['simulate_s']:.1f}x"
                )

    # ---- (2b) the controller step from Python
    print()
    print("## (2b) one controller step from Python (Controller.step: the compiled law and its "
          "nominal terms, array checks included), best of 5 x 2000 calls, µs")  # fmt: skip
    for arm, sc in scs.items():
        ts = sc.simulation.sample_time
        n_full = result.sample_count(sc.simulation.duration, ts)
        q_range = simulator._reference_cached(sc.arm, sc.reference, ts, n_full)[1]
        ref = joint_reference(sc.arm, sc.reference, np.array([1.0]))
        cells = []
        for c, params in sc.controllers.items():
            ctrl = make_controller(params.kind, sc.arm, params, ts, q_range=q_range, seed=sc.seed)
            x0 = ctrl.initial_state()
            args3 = (ref.q[0] + 0.01, ref.dq[0], (ref.q[0], ref.dq[0], ref.ddq[0]))

            def calls(ctrl=ctrl, x0=x0, a=args3) -> None:
                for _ in range(2000):
                    ctrl.step(1.0, a[0], a[1], a[2], x0)

            us = best_of(calls, 5) / 2000 * 1e6
            report["arms"][arm]["runs"].setdefault(c, {})["python_step_us"] = us
            cells.append(f"{c} {us:.2f}")
        print(f"  {arm:6s} " + ", ".join(cells))

    # ---- (3)
    print()
    print(
        f"## (3) simulate_batch, smc_rbf, lanes={args.lanes}, {threads} numba threads, N "
        f"copies with varied faults; best of {args.batch_repeat} batches"
    )
    print(
        "#   chunks = ceil(N / lanes) groups of lanes, one thread each; with fewer chunks than "
        "threads the batch is also timed at lanes = ceil(N / threads) (information only)"
    )
    for arm, sc in scs.items():
        N = getattr(args, f"batch_{arm}")
        scen = robustness_scenarios(sc, N, seed=0)
        target = TARGET_RUNS_PER_S.get(arm)
        for lanes in batch_lanes(N, args.lanes, threads):
            walls, ok = [], 0
            for _ in range(args.batch_repeat):
                t0 = time.perf_counter()
                res = simulate_batch(scen, "smc_rbf", lanes=lanes)
                walls.append(time.perf_counter() - t0)
                ok = sum(bool(r.success) for r in res)
                del res
            best = min(walls)
            rate = N / best
            chunks = -(-N // lanes)
            row = {
                "runs": N,
                "lanes": lanes,
                "chunks": chunks,
                "threads": threads,
                "threads_used": min(threads, chunks),
                "walls_s": walls,
                "best_s": best,
                "runs_per_s": rate,
                "runs_per_s_median": N / statistics.median(walls),
                "succeeded": ok,
            }
            if lanes == args.lanes:
                met = None if target is None else rate >= target
                row.update(target=target, target_met=met)
                report["arms"][arm]["batch"] = row
                tgt = "no target" if target is None else f"target >= {target:g}: {_yes(bool(met))}"
            else:
                report["arms"][arm]["batch_alt_lanes"] = row
                tgt = "information only"
            print(
                f"  {arm:6s} {N:4d} runs, lanes={lanes:<3d} ({chunks} chunk{'s' * (chunks > 1)} on "
                f"{min(threads, chunks)} thread{'s' * (min(threads, chunks) > 1)}): {best:6.3f} s, "
                f"{rate:7.1f} runs/s (median of batches {N / statistics.median(walls):.1f}); "
                f"{ok}/{N} succeeded; {tgt}; load {os.getloadavg()[0]:.2f}"
            )

    # ---- (4) and (5)
    if not args.no_cold:
        print()
        print("## (4) `python -m ftcarm run NAME --out TMP --no-figures`, subprocess wall time")
        print(
            "#   cold: fresh empty FTCARM_CACHE_DIR (kernel modules generated and compiled; "
            "Numba's cache of ftcarm's own modules kept as installed); warm: second run, "
            "same cache"
        )
        if not args.no_fresh_install:
            print(
                "#   fresh install: fresh FTCARM_CACHE_DIR and NUMBA_CACHE_DIR (an empty "
                "temporary folder; nothing deleted): ftcarm's own modules compiled too"
            )
        for arm, sc in scs.items():
            cli = cli_times(sc.name, not args.no_fresh_install)
            report["arms"][arm]["cli"] = cli
            parts = [f"{k.replace('_', ' ')} {v['s']:6.2f} s" for k, v in cli.items()]
            cold = cli["cold"]["s"]
            print(
                f"  {arm:6s} {sc.name:13s} "
                + ", ".join(parts)
                + f"   (target cold <= {TARGET_COLD_S:g} s: {_yes(cold <= TARGET_COLD_S)})"
            )
            for k, v in cli.items():
                if v["rc"]:
                    print(f"    {k}: exit {v['rc']}: {v['error']}")
        print()
        print(
            "## (5) generation and compile time by arm (subprocess per arm, fresh "
            "FTCARM_CACHE_DIR; s)"
        )
        print(
            "#   module_source: the kernel module's text, timed inside codegen.kernels (SymPy "
            "for generated DH dynamics; the arm's plant part is cached in-process after its "
            "first row); write + import: the rest of codegen.kernels;"
        )
        print(
            "#   compile = first simulate - second simulate (run_chunk compiled on the first); "
            "cold total = module_source + write + import + compile"
        )
        print(
            f"  {'arm':6s} {'controller':18s} {'dynamics':18s} {'lines':>5s} "
            f"{'module_source':>13s} {'write+import':>12s} {'1st sim':>8s} {'2nd sim':>8s} "
            f"{'compile':>8s} {'cold total':>10s}"
        )
        for arm, sc in scs.items():
            rows_c = compile_table(sc.name, args.lanes)
            report["arms"][arm]["compile"] = rows_c
            head, rest = rows_c[0], rows_c[1:]
            for r in rest:
                dyn = (
                    "generated (SymPy)"
                    if r["generated"]
                    else "tree (rnea)"
                    if r["kind"] == "tree"
                    else "generic DH"
                )
                label = r["what"] + (f", {r['lanes']} lanes" if r["lanes"] > 1 else "")
                r["cold_total_s"] = r["kernels_s"] + r["compile_s"]
                print(
                    f"  {arm:6s} {label:18s} {dyn:18s} {r['source_lines']:5d} "
                    f"{r['module_source_s']:13.2f} {r['write_import_s']:12.2f} "
                    f"{r['first_simulate_s']:8.2f} {r['second_simulate_s']:8.3f} "
                    f"{r['compile_s']:8.2f} {r['cold_total_s']:10.2f}"
                )
            one = [r for r in rest if r["lanes"] == 1]
            tot = {
                k: sum(r[k] for r in one)
                for k in ("module_source_s", "write_import_s", "compile_s", "cold_total_s")
            }
            report["arms"][arm]["compile_total_1_lane"] = tot
            print(
                f"  {arm:6s} {'sum, 1-lane rows':18s} {'':18s} {'':5s} "
                f"{tot['module_source_s']:13.2f} {tot['write_import_s']:12.2f} {'':8s} "
                f"{'':8s} {tot['compile_s']:8.2f} {tot['cold_total_s']:10.2f}"
                f"   (+ import, load_scenario {head['s']:.2f} s)"
            )

    # ---- summary
    print()
    print(f"## summary (load average now {os.getloadavg()[0]:.2f}, at start {load0[0]:.2f})")
    verdicts: list[bool] = []
    for arm in scs:
        a = report["arms"][arm]
        ratios = {c: r["ratio"] for c, r in a["runs"].items()}
        ok = all(r >= TARGET_RATIO for r in ratios.values())
        verdicts.append(ok)
        print(
            f"  ratio >= {TARGET_RATIO:g}x, {arm:6s}: "
            + ", ".join(f"{c} {r:.1f}x" for c, r in ratios.items())
            + f" -> {_yes(ok)}"
            + (" (--quick: baseline extrapolated)" if args.quick else "")
        )
    for arm in scs:
        bt = report["arms"][arm]["batch"]
        if bt["target"] is None:
            print(
                f"  batch {arm:6s}: {bt['runs_per_s']:.1f} runs/s on {bt['threads_used']} of "
                f"{threads} threads (lanes={bt['lanes']}, {bt['chunks']} chunk(s)), no target"
            )
            continue
        verdicts.append(bool(bt["target_met"]))
        alt = report["arms"][arm].get("batch_alt_lanes")
        note = ""
        if alt is not None:
            note = (
                f" (lanes={alt['lanes']} on {alt['threads_used']} threads: "
                f"{alt['runs_per_s']:.1f} runs/s, information only)"
            )
        print(
            f"  batch {arm:6s}: {bt['runs_per_s']:.1f} runs/s on {bt['threads_used']} of "
            f"{threads} threads (lanes={bt['lanes']}, {bt['chunks']} chunk(s)), target "
            f">= {bt['target']:g} -> {_yes(bool(bt['target_met']))}{note}"
        )
    if not args.no_cold:
        for arm in scs:
            cli = report["arms"][arm]["cli"]
            cold = cli["cold"]["s"]
            verdicts.append(cold <= TARGET_COLD_S)
            extra = ""
            if "fresh_install" in cli:
                fi = cli["fresh_install"]["s"]
                extra = f"; fresh install {fi:.1f} s: {_yes(fi <= TARGET_COLD_S)}"
            print(
                f"  cold `ftcarm run` {arm:6s}: {cold:.1f} s (fresh FTCARM_CACHE_DIR), target "
                f"<= {TARGET_COLD_S:g} s -> {_yes(cold <= TARGET_COLD_S)}{extra}"
            )
    print(f"  all targets: {_yes(all(verdicts))}")
    report["loadavg_end"] = list(os.getloadavg())
    report["all_targets_met"] = all(verdicts)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2, default=float)
        print(f"# wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
