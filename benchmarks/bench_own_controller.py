"""What a controller of one's own costs in the loop, per sample, above its own time.

    python benchmarks/bench_own_controller.py [--scenario paper] [--repeat 3]

``ftcarm.simulate(scenario, controller=obj)`` runs ``obj.step`` in the Python sampled
loop on the compiled engine's plant step (docs/controllers.md, "Your own controller").
For a PD+G written in NumPy it prints, best of ``--repeat``:

- the whole run's wall time and µs per sample;
- the controller's own time: the same ``step`` called on the run's logged states,
  as many times, outside the loop;
- the loop's overhead per sample: the difference (the sensor/actuator fault handling,
  the ``substeps`` plant steps called from Python, the logs);
- for scale, ``simulate`` of the registered ``pd_g`` on the same scenario (compiled
  loop) and the ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_tree import cpu_name

from ftcarm import load_scenario, simulate
from ftcarm.components.controllers.pd_g import PDGParams


class PDG:
    """PD plus gravity in NumPy: pd_g's law, ``Kp e + Kd ė + G(q)``."""

    name = "numpy_pd_g"

    def __init__(self, arm, params: PDGParams) -> None:
        self.arm, self.kp, self.kd = arm, np.array(params.kp), np.array(params.kd)

    def step(self, t, q, dq, ref, state):
        qd, dqd, _ = ref
        return self.kp * (qd - q) + self.kd * (dqd - dq) + self.arm.gravity(q), state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    params = sc.controllers.get("pd_g") or PDGParams()
    sc = sc.replace(controllers={"pd_g": params})
    ctrl = PDG(sc.arm, params)
    simulate(sc, "pd_g"), simulate(sc, ctrl)  # compile and warm up
    best_own = best_pd = best_step = np.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        run = simulate(sc, ctrl)
        best_own = min(best_own, time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate(sc, "pd_g")
        best_pd = min(best_pd, time.perf_counter() - t0)
        refs = [(run.q_ref[k], run.dq_ref[k], np.zeros(sc.arm.n)) for k in range(len(run.t))]
        t0 = time.perf_counter()
        for k in range(len(run.t)):
            ctrl.step(run.t[k], run.q[k].copy(), run.dq[k].copy(), refs[k], None)
        best_step = min(best_step, time.perf_counter() - t0)
    n_samples = len(run.t)
    us = 1e6 / n_samples
    print(
        f"# bench_own_controller: CPU {cpu_name()}, "
        f"{sc.name}, {n_samples} samples, {sc.simulation.substeps} plant steps per sample"
    )
    print(f"simulate(sc, {ctrl.name}): {best_own:.3f} s, {best_own * us:.1f} µs per sample")
    print(f"  its step alone:         {best_step:.3f} s, {best_step * us:.1f} µs per sample")
    print(f"  the loop's overhead:    {(best_own - best_step) * us:.1f} µs per sample")
    print(
        f"simulate(sc, 'pd_g'), compiled loop: {best_pd:.4f} s, {best_pd * us:.2f} µs per "
        f"sample ({best_own / best_pd:.0f}x faster than the Python loop)"
    )


if __name__ == "__main__":
    main()
