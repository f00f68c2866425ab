"""Convergence of the plant integrator on a scenario (default: paper), against scipy's Radau.

For each controller, the sampled loop is run once with the plant integrated by
Radau (:func:`ftcarm.oracles.radau.simulate_radau`, the reference) and with the
fast path (:func:`ftcarm.sim.simulator.simulate`, ROSW2) at several ``substeps``. Per
run it prints the wall time, the largest relative RMSE difference over the
joints, ``max_j |RMSE_fast,j / RMSE_radau,j - 1|``, overall and in each phase
(``[0,10), [10,20), [20,30]`` for the paper), and ``max |q_fast - q_radau|``.
A second Radau run at a looser ``--check-rtol`` is compared the same way, to
show how far the reference itself is converged.

Acceptance (docs/integrator.md): 2% overall, 5% in each fault phase, 10% in
the fault-free first phase.

    python benchmarks/check_convergence.py                  # full 30 s, a few minutes
    python benchmarks/check_convergence.py --duration 2 --json out.json
    python benchmarks/check_convergence.py --scenario ur5-faults --reference-substeps 320 \
        --substeps 10 20 30 40                 # tree arms: a fine ROSW2 run as the reference
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

import numpy as np

from ftcarm.config.scenario import load_scenario
from ftcarm.oracles.radau import simulate_radau
from ftcarm.sim.result import SimResult
from ftcarm.sim.simulator import simulate

SUBSTEPS = (1, 2, 5, 10, 20, 40)
CONTROLLERS = ("smc", "smc_rbf")
TOL_OVERALL, TOL_FAULT, TOL_FIRST = 0.02, 0.05, 0.10


def windows(sc: Any) -> list[tuple[str, float | None, float | None]]:
    """``(label, t0, t1)``: all samples, then the scenario's phases (the last one closed)."""
    out: list[tuple[str, float | None, float | None]] = [("overall", None, None)]
    for ph in sc.phases():
        label = f"[{ph.t0:g},{ph.t1:g}{']' if ph.closed else ')'}"
        out.append((label, ph.t0, None if ph.closed else ph.t1))
    return out


def compare(run: SimResult, ref: SimResult, wins: list) -> dict[str, Any]:
    rel = {}
    for label, t0, t1 in wins:
        ratio = run.rmse(t0=t0, t1=t1) / ref.rmse(t0=t0, t1=t1)
        rel[label] = float(np.max(np.abs(ratio - 1.0)))
    return {"rel_rmse": rel, "max_q_diff": float(np.max(np.abs(run.q - ref.q)))}


def verdict(rel: dict[str, float]) -> bool:
    labels = list(rel)
    limits = [TOL_OVERALL, TOL_FIRST] + [TOL_FAULT] * (len(labels) - 2)
    return all(rel[lab] <= lim for lab, lim in zip(labels, limits, strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper", help="built-in name or TOML path")
    ap.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    ap.add_argument("--rtol", type=float, default=1e-10, help="reference Radau rtol")
    ap.add_argument("--atol", type=float, default=1e-12, help="reference Radau atol")
    ap.add_argument("--check-rtol", type=float, default=1e-8, help="second Radau, compared")
    ap.add_argument("--substeps", type=int, nargs="+", default=list(SUBSTEPS))
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    ap.add_argument("--integrator", default="rosw2", help="fast-path plant integrator")
    ap.add_argument(
        "--reference-substeps",
        type=int,
        default=None,
        metavar="N",
        help="reference: the fast path at N substeps instead of Radau (checked "
        "against N/2); for 30 s tree-arm runs, where Radau takes an hour",
    )
    ap.add_argument("--json", default=None, help="save the numbers here")
    args = ap.parse_args()

    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = sc.replace(simulation=dataclasses.replace(sc.simulation, duration=args.duration))
    wins = windows(sc)
    labels = [w[0] for w in wins]
    print(f"scenario {sc.name}, {sc.simulation.duration:g} s, Ts = {sc.simulation.sample_time} s")
    if args.reference_substeps:
        print(f"reference: {args.integrator} at {args.reference_substeps} substeps")
    else:
        print(f"reference: Radau rtol={args.rtol:g} atol={args.atol:g}")
    print("rel = max over joints |RMSE/RMSE_ref - 1|; max|Δq| = max |q - q_ref| (rad)\n")

    # Warm the compiled loop so the timings below are run time, not compile time.
    simulate(sc.replace(simulation=dataclasses.replace(sc.simulation, duration=0.1)), "smc")

    out: dict[str, Any] = {
        "scenario": sc.name,
        "duration": sc.simulation.duration,
        "radau": {"rtol": args.rtol, "atol": args.atol, "check_rtol": args.check_rtol},
        "reference_substeps": args.reference_substeps,
        "integrator": args.integrator,
        "controllers": {},
    }
    head = f"{'run':>18} {'wall s':>8} " + " ".join(f"{lab:>10}" for lab in labels)
    fine = args.reference_substeps

    def fast(name: str, n: int) -> SimResult:
        sim = dataclasses.replace(sc.simulation, substeps=n, integrator=args.integrator)
        return simulate(sc.replace(simulation=sim), name)

    for name in args.controllers:
        t_start = time.perf_counter()
        if fine:
            ref = fast(name, fine)
        else:
            ref = simulate_radau(sc, name, rtol=args.rtol, atol=args.atol)
        radau_wall = time.perf_counter() - t_start
        if not ref.success:
            raise SystemExit(f"reference run failed: {ref.message}")
        entry: dict[str, Any] = {
            "radau_wall_s": radau_wall,
            "radau_rmse_deg": {lab: ref.rmse(t0=t0, t1=t1).tolist() for lab, t0, t1 in wins},
            "runs": [],
        }
        what = f"{args.integrator} x{fine}" if fine else "Radau"
        print(f"== {name}: {what} wall {radau_wall:.1f} s; its RMSE (deg) per joint:")
        for lab in labels:
            print(f"   {lab:>10}: " + " ".join(f"{x:8.4f}" for x in entry["radau_rmse_deg"][lab]))
        print(head + f" {'max|Δq|':>10}  ok")

        def row(label: str, wall: float, res: dict[str, Any]) -> None:
            rel = res["rel_rmse"]
            cells = " ".join(f"{100 * rel[lab]:9.3f}%" for lab in labels)
            ok = "yes" if verdict(rel) else "NO"
            print(f"{label:>18} {wall:8.2f} {cells} {res['max_q_diff']:10.2e}  {ok}")

        t_start = time.perf_counter()
        if fine:
            chk = fast(name, fine // 2)
        else:
            chk = simulate_radau(sc, name, rtol=args.check_rtol, atol=args.check_rtol * 1e-2)
        wall = time.perf_counter() - t_start
        res = compare(chk, ref, wins)
        check = {"substeps": fine // 2} if fine else {"rtol": args.check_rtol}
        entry["radau_check"] = {**check, "wall_s": wall, **res}
        row(f"{args.integrator} x{fine // 2}" if fine else f"radau {args.check_rtol:g}", wall, res)

        for n in args.substeps:
            t_start = time.perf_counter()
            run = fast(name, n)
            wall = time.perf_counter() - t_start
            if not run.success:
                print(f"{args.integrator + ' x' + str(n):>18} failed: {run.message}")
                entry["runs"].append({"substeps": n, "wall_s": wall, "failed": run.message})
                continue
            res = compare(run, ref, wins)
            res["meets_tolerance"] = verdict(res["rel_rmse"])
            entry["runs"].append({"substeps": n, "wall_s": wall, **res})
            row(f"{args.integrator} x{n}", wall, res)
        out["controllers"][name] = entry
        print()

    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"saved {args.json}")


if __name__ == "__main__":
    main()
