"""What a step of ``ftcarm/Arm-v0`` costs, single and vector, against the compiled run.

    python benchmarks/bench_gym.py [--scenario paper] [--lanes 32] [--repeat 3]
    python benchmarks/bench_gym.py --throughput [--scenarios paper,panda-faults]
        [--envs 1,32,256] [--duration 5]

Per step, best of ``--repeat`` episodes of a zero residual on ``smc_rbf`` (residual mode):
the single environment through ``gymnasium.make`` (its wrappers included) and bare
(``ArmEnv``), the vector environment per step and per lane-step, the ``Simulation`` step
under it, and ``simulate(scenario, "smc_rbf")`` per sample for scale.

``--throughput``: environment steps per second of the vector environment
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``, ``num_envs`` from
``--envs``, zero residual on smc_rbf, one episode of ``--duration`` s, best of
``--repeat``) beside ``simulate_batch`` of the same runs in samples per second (the same
lane-samples, without returning to Python each sample); their ratio is what returning to
Python costs.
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


def throughput(args: argparse.Namespace) -> None:
    from ftcarm.gym.env import shortened
    from ftcarm.sim.simulator import simulate_batch

    print(f"# bench_gym --throughput: CPU {cpu_name()}, zero residual on smc_rbf, "
          f"{args.duration:g} s episodes, best of {args.repeat}")  # fmt: skip
    print(f"{'scenario':14s} {'N':>5s} {'vector env steps/s':>19s} {'simulate_batch':>15s} "
          f"{'ratio':>6s}")  # fmt: skip
    for name in args.scenarios.split(","):
        sc = shortened(load_scenario(name), args.duration)
        for N in (int(x) for x in args.envs.split(",")):
            vec = gym.make_vec("ftcarm/Arm-v0", num_envs=N, vectorization_mode="vector_entry_point",
                               scenario=sc, mode="residual", base="smc_rbf")  # fmt: skip
            zero = np.zeros((N, sc.arm.n), np.float32)
            t_env, steps = _best(lambda vec=vec, zero=zero: _episode(vec, zero), args.repeat)
            t_batch, _ = _best(lambda sc=sc, N=N: len(simulate_batch([sc] * N, "smc_rbf")),
                               args.repeat)  # fmt: skip
            env_rate = N * steps / t_env
            batch_rate = N * steps / t_batch
            print(f"{name:14s} {N:5d} {env_rate:19,.0f} {batch_rate:15,.0f} "
                  f"{batch_rate / env_rate:6.2f}", flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--lanes", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--throughput", action="store_true")
    ap.add_argument("--scenarios", default="paper,panda-faults")
    ap.add_argument("--envs", default="1,32,256")
    ap.add_argument("--duration", type=float, default=5.0)
    args = ap.parse_args()
    if args.throughput:
        throughput(args)
        return
    sc = load_scenario(args.scenario)
    n, L = sc.arm.n, args.lanes
    zero = np.zeros(n, dtype=np.float32)
    kw = dict(scenario=sc, mode="residual", base="smc_rbf")
    made = gym.make("ftcarm/Arm-v0", **kw)
    bare = ArmEnv(**kw)
    vec = gym.make_vec("ftcarm/Arm-v0", num_envs=L, vectorization_mode="vector_entry_point", **kw)
    sim = Simulation(sc, base="smc_rbf")
    zeros_l = np.zeros((L, n), np.float32)

    def stepped() -> int:
        sim.reset()
        while not sim.done:
            sim.step()
        return sim.n_samples

    rows = [
        ("gymnasium.make env.step", *_best(lambda: _episode(made, zero), args.repeat), 1),
        ("ArmEnv.step (no wrappers)", *_best(lambda: _episode(bare, zero), args.repeat), 1),
        (f"vector env.step, {L} lanes", *_best(lambda: _episode(vec, zeros_l), args.repeat), L),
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
