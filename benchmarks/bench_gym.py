"""What a step of ``ftcarm/Arm-v0`` costs, single and vector, against the compiled run.

    python benchmarks/bench_gym.py [--scenario paper] [--lanes 32] [--repeat 3]

Per step, best of ``--repeat`` episodes of a zero residual on ``smc_rbf`` (residual mode):
the single environment through ``gymnasium.make`` (its wrappers included) and bare
(``ArmEnv``), the vector environment per step and per lane-step, the ``Simulation`` step
under it, and ``simulate(scenario, "smc_rbf")`` per sample for scale.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from bench_tree import cpu_name

import ftcarm.gym  # noqa: F401  (registers ftcarm/Arm-v0)
from ftcarm import load_scenario, simulate
from ftcarm.gym.env import ArmEnv
from ftcarm.sim.stepping import Simulation


def _episode(env, action) -> int:
    env.reset(seed=0)
    steps = 0
    while True:
        *_, term, trunc, _ = env.step(action)
        steps += 1
        if np.all(np.asarray(term) | np.asarray(trunc)):
            return steps


def _best(fn, repeat: int) -> tuple[float, int]:
    fn()  # compile, warm up
    best, count = np.inf, 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = fn()
        best = min(best, time.perf_counter() - t0)
    return best, count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--lanes", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    n, L = sc.arm.n, args.lanes
    zero = np.zeros(n, dtype=np.float32)
    kw = dict(scenario=sc, mode="residual", base="smc_rbf")
    made = gym.make("ftcarm/Arm-v0", **kw)
    bare = ArmEnv(**kw)
    vec = gym.make_vec("ftcarm/Arm-v0", num_envs=L, vectorization_mode="vector_entry_point", **kw)
    sim = Simulation(sc, base="smc_rbf")

    def stepped() -> int:
        sim.reset()
        while not sim.done:
            sim.step()
        return sim.n_samples

    rows = [
        ("gymnasium.make env.step", *_best(lambda: _episode(made, zero), args.repeat), 1),
        ("ArmEnv.step (no wrappers)", *_best(lambda: _episode(bare, zero), args.repeat), 1),
        (f"vector env.step, {L} lanes", *_best(lambda: _episode(vec, np.zeros((L, n), np.float32)),
                                              args.repeat), L),  # fmt: skip
        ("Simulation.step", *_best(stepped, args.repeat), 1),
    ]
    t_sim, _ = _best(lambda: simulate(sc, "smc_rbf") and 0, args.repeat)
    N = sim.n_samples
    print(f"# bench_gym: CPU {cpu_name()}, {sc.name}, {N} samples, residual on smc_rbf")
    for name, secs, steps, lanes in rows:
        per = secs / steps * 1e6
        extra = f", {per / lanes:.2f} µs per lane-step" if lanes > 1 else ""
        print(f"{name:28s} {per:8.2f} µs per step{extra}")
    print(f"{'simulate(sc, smc_rbf)':28s} {t_sim / N * 1e6:8.2f} µs per sample (compiled run)")


if __name__ == "__main__":
    main()
