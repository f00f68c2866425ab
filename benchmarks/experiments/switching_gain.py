"""Experiment: the SMC rule's switching gain on the Panda (panda-faults), scaled.

The default-gain rule (ftcarm.components.controllers.rules) sets ``η_i = 0.5 rad/s · m_i / Ts``.
For η scaled by 1, 0.5 and 0.25 this runs SMC at 320 plant steps per sample (the
reference, docs/integrator.md §7) and at 10 and 40, and prints how far 10 and 40 are
from 320 per window (``max_j |RMSE_j / RMSE_ref,j - 1|``), the mean RMSE per window, and
the share of samples before the first fault whose joint-2 command exceeds the drive's
87 N·m.

    python benchmarks/experiments/switching_gain.py
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from check_convergence import windows

from ftcarm.config.scenario import load_scenario
from ftcarm.sim.simulator import simulate


def main() -> None:
    base = load_scenario("panda-faults")
    wins = [(t0, t1) for _, t0, t1 in windows(base)]
    limit = float(base.plant_arm.limits()["effort"][1])
    for scale in (1.0, 0.5, 0.25):
        p = base.controllers["smc"]
        sc = base.replace(
            controllers={"smc": dataclasses.replace(p, eta=tuple(x * scale for x in p.eta))}
        )
        runs = {}
        for n in (10, 40, 320):
            runs[n] = simulate(
                sc.replace(simulation=dataclasses.replace(sc.simulation, substeps=n)), "smc"
            )
        ref = runs[320]
        for n in (10, 40):
            rel = [
                np.max(np.abs(runs[n].rmse(t0=a, t1=b) / ref.rmse(t0=a, t1=b) - 1)) for a, b in wins
            ]
            print(f"eta x{scale}: x{n} against x320 " + " ".join(f"{100 * x:6.2f}%" for x in rel))
        means = [round(float(ref.rmse(t0=a, t1=b).mean()), 2) for a, b in wins]
        sat = float(np.mean(np.abs(ref.tau[ref.t < base.faults[0].onset, 1]) > limit))
        print(f"eta x{scale}: mean RMSE (deg) overall and per phase {means}; joint-2 command "
              f"beyond {limit:g} N·m before the first fault: {sat:.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
