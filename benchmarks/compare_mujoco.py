"""The built-in plant against the MuJoCo plant on the full paper and ur5-faults scenarios.

    python benchmarks/compare_mujoco.py [--scenarios paper,ur5-faults] [--timestep 1e-4]
                                        [--substeps 10,160,640] [--methods] [--json PATH]

For every controller of each scenario: MuJoCo (``simulate_mujoco``, RK4, fault forces in
every stage, step ``--timestep``) and the built-in plant at each of ``--substeps``; per-joint
RMSE (deg), overall and per phase, and the largest per-joint relative deviation
``|RMSE_builtin / RMSE_mujoco - 1|`` per row; wall times (after a warm-up run, so the
built-in's compile is not counted; MuJoCo runs once). ``--methods`` also runs the paper's
smc_rbf with the other force treatments (``implicitfast``, ``held``) and steps.
Markdown on stdout (docs/mujoco.md quotes it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from ftcarm.config.scenario import load_scenario
from ftcarm.sim.mujoco_plant import simulate_mujoco
from ftcarm.sim.simulator import simulate


def table(res) -> np.ndarray:
    """(1 + phases, n): RMSE (deg) overall, then per phase."""
    e = np.degrees(res.error)
    rows = [e] + [e[p.mask(res.t)] for p in res.phases]
    return np.array([np.sqrt(np.mean(x**2, axis=0)) for x in rows])


def labels(sc) -> list[str]:
    return ["overall"] + [f"[{p.t0:g}, {p.t1:g}{']' if p.closed else ')'}" for p in sc.phases()]


def timed(fn, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper,ur5-faults")
    ap.add_argument("--timestep", type=float, default=1e-4)
    ap.add_argument("--substeps", default="10,160,640")
    ap.add_argument("--methods", action="store_true")
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    subs = [int(x) for x in args.substeps.split(",")]
    out: dict = {}
    for name in args.scenarios.split(","):
        sc = load_scenario(name)
        for ctrl in sc.controllers:
            mj, t_mj = timed(simulate_mujoco, sc, ctrl, timestep=args.timestep)
            assert mj.success, mj.message
            M = table(mj)
            rows = {"mujoco": {"rmse": M.tolist(), "seconds": t_mj}}
            print(f"\n### {name} / {ctrl}\n")
            print(f"MuJoCo RK4, step {args.timestep:g} s: {t_mj:.2f} s")
            hdr = " | ".join(f"J{i + 1}" for i in range(M.shape[1]))
            print(f"\n| plant | window | {hdr} | max rel. dev. |")
            print("|---|---|" + "---|" * M.shape[1] + "---|")
            for i, lab in enumerate(labels(sc)):
                print(f"| MuJoCo | {lab} | " + " | ".join(f"{x:.4f}" for x in M[i]) + " | |")
            for s in subs:
                s_sc = sc.replace(simulation=dataclasses.replace(sc.simulation, substeps=s))
                simulate(s_sc, ctrl)  # compile / warm
                b, t_b = timed(simulate, s_sc, ctrl)
                B = table(b)
                dev = np.abs(B / M - 1.0).max(axis=1)
                rows[f"builtin{s}"] = {"rmse": B.tolist(), "seconds": t_b, "dev": dev.tolist()}
                for i, lab in enumerate(labels(sc)):
                    cells = " | ".join(f"{x:.4f}" for x in B[i])
                    print(
                        f"| built-in {s} ({t_b:.2f} s) | {lab} | {cells} | {100 * dev[i]:.2f} % |"
                    )
            out[f"{name}/{ctrl}"] = rows
    if args.methods:
        sc = load_scenario("paper")
        ref = table(simulate_mujoco(sc, "smc_rbf", timestep=2.5e-5))
        print("\n### paper / smc_rbf: force treatment and step, against RK4 at 2.5e-5 s\n")
        print("| method | step (s) | time (s) | max rel. dev. overall | per phase |")
        print("|---|---|---|---|---|")
        for method, h in [("rk4", 1e-4), ("rk4", 2e-4), ("implicitfast", 1e-4),
                          ("implicitfast", 2.5e-5), ("held", 1e-4)]:  # fmt: skip
            r, t_r = timed(simulate_mujoco, sc, "smc_rbf", timestep=h, method=method)
            if not r.success:
                print(f"| {method} | {h:g} | {t_r:.2f} | {r.message} | |")
                continue
            dev = np.abs(table(r) / ref - 1.0).max(axis=1)
            print(f"| {method} | {h:g} | {t_r:.2f} | {100 * dev[0]:.2f} % | "
                  + ", ".join(f"{100 * x:.2f} %" for x in dev[1:]) + " |")  # fmt: skip
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
