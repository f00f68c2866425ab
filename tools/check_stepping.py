"""Stepping equals simulate, bit for bit, for every controller on the given scenarios.

    python tools/check_stepping.py [paper ur5-faults ...] [--controllers smc,pd_g]

For each scenario (with every registered controller, as ``ftcarm compare`` sets them
up) and each controller ``c``: ``Simulation(scenario, base=c)`` stepped one sample at a
time with a zero residual against ``simulate(scenario, c)``, every log (q, dq, tau, d,
the controller's signals, fault activity), the status and the final state compared with
``np.array_equal``; and one run driven from Python by the controller's own step
(``ftcarm.sim.controller.Controller.step``, ``Simulation(scenario)`` with no base), its
q, dq, tau and d compared the same way. Prints one line per pair; exits 1 if any differs.
The suite holds a few of these (tests/test_lanes.py, tests/test_fault_kinds.py,
tests/test_gym.py); this covers every controller, at the cost of compiling each one's
stepper (minutes).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ftcarm.analysis.compare import comparison_scenario
from ftcarm.components.faults import kinds_present
from ftcarm.sim.controller import Controller
from ftcarm.sim.simulator import LOGS, simulate
from ftcarm.sim.stepping import Simulation


def _same(a, b, fields) -> list[str]:
    return [f for f in fields if not np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)]


def _driven(sc, name: str):
    """A run driven from Python by the controller's own compiled step."""
    ts = sc.simulation.sample_time
    sim = Simulation(sc)
    obs = sim.reset()
    q_ref = sim.result(0).q_ref
    ctrl = Controller(sc.arm, sc.controller_params(name), ts,
                      q_range=(q_ref.min(axis=0), q_ref.max(axis=0)), seed=sc.seed,
                      fault_kinds=kinds_present(sc.faults),
                      integrator=sc.simulation.integrator)  # fmt: skip
    x = ctrl.initial_state()
    while not sim.done:
        tau, x, _ = ctrl.step(obs.t, obs.q[0], obs.dq[0], (obs.qd[0], obs.dqd[0], obs.ddqd[0]), x)
        obs = sim.step(tau)
    return sim.result(0, controller=name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["paper", "ur5-faults"])
    ap.add_argument("--controllers", help="comma-separated (default: every registered one)")
    args = ap.parse_args()
    names = None if args.controllers is None else args.controllers.split(",")
    bad = 0
    for scenario in args.scenarios:
        sc = comparison_scenario(scenario, names)
        for c in sc.controllers:
            ref = simulate(sc, c)
            sim = Simulation(sc, base=c)
            sim.reset()
            while not sim.done:
                sim.step()
            got = sim.result(0, controller=c)
            diff = _same(got, ref, (*LOGS[:4], "fault_active", "state_final"))
            for s, values in ref.signals.items():
                if not np.array_equal(got.signals[s], values, equal_nan=True):
                    diff.append(f"signal {s}")
            if got.status != ref.status:
                diff.append("status")
            driven = _same(_driven(sc, c), ref, LOGS[:4])
            ok = not diff and not driven
            bad += not ok
            print(f"{sc.name:12s} {c:8s} {ref.status:9s} stepped with base: "
                  f"{'bit-identical' if not diff else 'DIFFERS in ' + ', '.join(diff)}; "
                  f"driven by its step: "
                  f"{'bit-identical' if not driven else 'DIFFERS in ' + ', '.join(driven)}",
                  flush=True)  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
