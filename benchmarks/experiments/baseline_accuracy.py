"""Experiment: how close the lean baseline and ftcarm come to a converged run.

For each scenario and controller: the fast path at 320 substeps is the reference
(docs/integrator.md §7: it agrees with Radau on shortened versions of the tree
scenarios); then ftcarm at ``--substeps`` and the lean baseline of
``benchmarks/bench_arms.py`` (semi-implicit Euler at 1 ms, Pinocchio, NumPy) are
compared with it per window, as ``benchmarks/check_convergence.py`` does:
``max_j |RMSE_j / RMSE_ref,j - 1|`` overall and per phase, and ``max |q - q_ref|``.

    python benchmarks/experiments/baseline_accuracy.py [--scenarios ur5-faults panda-faults]
        [--controllers pd_g smc smc_rbf] [--substeps 10 40]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_arms import lean_baseline
from check_convergence import windows

from ftcarm.components.metrics import rmse
from ftcarm.config.scenario import load_scenario
from ftcarm.sim.simulator import simulate

REFERENCE_SUBSTEPS = 320


def row(label: str, t: np.ndarray, err: np.ndarray, q: np.ndarray, ref: Any, wins: list) -> str:
    """One line: the relative RMSE deviation per window from ``ref``, and max |q - q_ref|."""
    rel = [float(np.max(np.abs(rmse(t, err, a, b) / ref.rmse(t0=a, t1=b) - 1))) for a, b in wins]
    cells = " ".join(f"{100 * x:7.2f}%" for x in rel)
    return f"{label:26s} {cells}   max|Δq| {np.max(np.abs(q - ref.q)):.1e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["ur5-faults", "panda-faults"])
    ap.add_argument("--controllers", nargs="+", default=["pd_g", "smc", "smc_rbf"])
    ap.add_argument("--substeps", type=int, nargs="+", default=[10, 40])
    args = ap.parse_args()
    for name in args.scenarios:
        sc = load_scenario(name)
        labels = [label for label, _, _ in windows(sc)]
        wins = [(t0, t1) for _, t0, t1 in windows(sc)]
        print(f"{name}: max_j |RMSE_j / RMSE_ref,j - 1| per window ({', '.join(labels)}), "
              f"reference ftcarm x{REFERENCE_SUBSTEPS}")  # fmt: skip
        for ctl in args.controllers:
            runs = {}
            for n in (REFERENCE_SUBSTEPS, *args.substeps):
                sim = dataclasses.replace(sc.simulation, substeps=n)
                runs[n] = simulate(sc.replace(simulation=sim), ctl)
            ref = runs[REFERENCE_SUBSTEPS]
            for n in args.substeps:
                r = runs[n]
                print(row(f"  {ctl} ftcarm x{n}", r.t, r.error, r.q, ref, wins))
            bl = lean_baseline(sc, ctl, sc.simulation.duration)
            print(
                row(f"  {ctl} baseline, 1 ms", bl["t"], bl["q"] - bl["q_ref"], bl["q"], ref, wins)
            )


if __name__ == "__main__":
    main()
