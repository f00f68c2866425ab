"""A learning baseline: PPO (stable-baselines3) in residual mode on the paper scenario with
randomized faults, evaluated on held-out fault draws against SMC and SMC-RBFNN.

    pip install "ftcarm[gym]" stable-baselines3
    python examples/ppo_residual.py [--minutes 8] [--envs 32] [--eval-runs 20]
        [--out results/ppo-residual]

Training: ``ftcarm/Arm-v0`` with ``mode="residual"``, ``base="smc_rbf"`` and
``randomize="paper-robustness"`` (each episode a run of that sweep: efficiency loss
α ~ U(0.2, 1), friction ×U(0.5, 2), onsets ~ U(5, 15) and U(15, 25) s), ``--envs`` lanes
stepped in one compiled call (the vector environment behind a small stable-baselines3
``VecEnv`` adapter, observations and rewards normalized by ``VecNormalize``), PPO with an
MLP policy for ``--minutes`` of wall time on the CPU, seed 0.

Evaluation: ``--eval-runs`` runs of the sweep drawn with another seed (their indices
checked against every index the training drew), each under SMC, SMC-RBFNN
(``simulate``) and SMC-RBFNN plus the trained residual (the policy's mean action); per
controller the mean and the spread over the runs of the RMSE over each phase (mean over
joints, degrees, eq. (31)) and of the mean absolute torque, and the share of runs in
which the residual's overall RMSE beats SMC-RBFNN's. Writes ``ppo.md`` and ``ppo.json``
into ``--out`` and prints the table. stable-baselines3 and torch are not ftcarm's
dependencies; this script is the only place that uses them.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

TRAIN_SEED = 0
EVAL_SEED = 20261222
SPEC = "paper-robustness"


def _adapter():
    from stable_baselines3.common.vec_env import VecEnv

    class LaneVecEnv(VecEnv):
        """ftcarm's vector environment as a stable-baselines3 VecEnv: its lanes end
        together (one clock), so a finished batch is reset in the same step and each
        lane's last observation goes in ``terminal_observation``."""

        def __init__(self, env) -> None:
            self.env = env
            super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
            self._actions = None
            self._seed = TRAIN_SEED

        def reset(self):
            obs, _ = self.env.reset(seed=self._seed)
            self._seed = None  # seeded once; later episodes continue the generator
            return obs.astype(np.float32)

        def step_async(self, actions) -> None:
            self._actions = actions

        def step_wait(self):
            obs, reward, term, trunc, _ = self.env.step(self._actions)
            dones = term | trunc
            infos = [{} for _ in range(self.num_envs)]
            if dones.all():
                for i in range(self.num_envs):
                    infos[i]["terminal_observation"] = obs[i].astype(np.float32)
                    infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                obs, _ = self.env.reset()
            return obs.astype(np.float32), reward.astype(np.float32), dones, infos

        def close(self) -> None:
            pass

        def get_attr(self, name, indices=None):
            return [getattr(self.env, name)] * self.num_envs

        def set_attr(self, name, value, indices=None) -> None:
            setattr(self.env, name, value)

        def env_method(self, name, *args, indices=None, **kwargs):
            return [getattr(self.env, name)(*args, **kwargs)] * self.num_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

    return LaneVecEnv


def _phase_rmse(res) -> list[float]:
    """RMSE (deg) over each phase of the run, mean over joints."""
    err = np.degrees(res.error)
    out = []
    for ph in res.phases:
        m = ph.mask(res.t)
        out.append(float(np.mean(np.sqrt(np.mean(err[m] ** 2, axis=0)))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=8.0)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--eval-runs", type=int, default=20)
    ap.add_argument("--residual-fraction", type=float, default=0.05)
    ap.add_argument("--out", default="results/ppo-residual")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from ftcarm.analysis.sweep_load import load_sweep
    from ftcarm.analysis.sweep_spec import run_scenario
    from ftcarm.gym.env import ArmEnv, ArmVectorEnv
    from ftcarm.sim.simulator import simulate

    torch.set_num_threads(2)
    kw = dict(mode="residual", base="smc_rbf", randomize=SPEC,
              residual_fraction=args.residual_fraction)  # fmt: skip
    lanes = ArmVectorEnv(num_envs=args.envs, **kw)
    venv = VecNormalize(_adapter()(lanes), norm_obs=True, norm_reward=True, gamma=0.99)
    seen: set[int] = set()

    class Budget(BaseCallback):
        """Stops training after the wall-time budget; records the run indices drawn."""

        def __init__(self, seconds: float) -> None:
            super().__init__()
            self.end = time.perf_counter() + seconds

        def _on_step(self) -> bool:
            seen.update(int(i) for i in lanes._lanes.run_index)
            return time.perf_counter() < self.end

    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=2048, n_epochs=5, learning_rate=3e-4,
                gamma=0.99, policy_kwargs=dict(log_std_init=-1.5, net_arch=[64, 64]),
                seed=TRAIN_SEED, device="cpu", verbose=0)  # fmt: skip
    t0 = time.perf_counter()
    model.learn(total_timesteps=10**9, callback=Budget(60.0 * args.minutes))
    train_s = time.perf_counter() - t0
    steps = int(model.num_timesteps)
    print(
        f"# trained {steps:,} steps ({steps / 3001:.0f} episodes of 30 s) in {train_s:.0f} s "
        f"({steps / train_s:,.0f} steps/s), {len(seen)} distinct runs of {SPEC}",
        flush=True,
    )

    rng = np.random.default_rng(EVAL_SEED)
    held_out = [
        int(i) for i in rng.integers(0, 2**31 - 1, 4 * args.eval_runs) if int(i) not in seen
    ]
    held_out = held_out[: args.eval_runs]
    spec = load_sweep(SPEC, controllers=["smc", "smc_rbf"])
    env = ArmEnv(**kw)
    venv.training = False
    rows: dict[str, list[list[float]]] = {"smc": [], "smc_rbf": [], "smc_rbf+ppo": []}
    effort: dict[str, list[float]] = {k: [] for k in rows}
    for index in held_out:
        sc = run_scenario(spec, index)
        for c in ("smc", "smc_rbf"):
            res = simulate(sc, c)
            rows[c].append([float(np.mean(res.rmse())), *_phase_rmse(res)])
            effort[c].append(float(np.mean(np.abs(res.tau))))
        obs, _ = env.reset(options={"run_index": index})
        done = False
        while not done:
            action, _ = model.predict(venv.normalize_obs(obs.astype(np.float32)),
                                      deterministic=True)  # fmt: skip
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
        res = env.result("smc_rbf+ppo")
        ok = res.success
        rows["smc_rbf+ppo"].append([float(np.mean(res.rmse())), *_phase_rmse(res)] if ok
                                   else [float("nan")] * 4)  # fmt: skip
        effort["smc_rbf+ppo"].append(float(np.mean(np.abs(res.tau))) if ok else float("nan"))
    a = np.array(rows["smc_rbf+ppo"])[:, 0]
    b = np.array(rows["smc_rbf"])[:, 0]
    wins = float(np.mean(a < b))
    header = ("| controller | RMSE overall (deg) | [0, fault 1) | [fault 1, fault 2) | "
              "[fault 2, 30] | mean abs torque (N·m) |")  # fmt: skip
    lines = [header, "|---|---|---|---|---|---|"]
    for c, vals in rows.items():
        v = np.array(vals)
        cells = [f"{np.nanmean(v[:, j]):.4f} ± {np.nanstd(v[:, j]):.4f}" for j in range(4)]
        e = np.array(effort[c])
        lines.append(f"| {c} | {' | '.join(cells)} | {np.nanmean(e):.2f} |")
    text = "\n".join([
        f"PPO residual on smc_rbf, {steps:,} training steps in {train_s:.0f} s, "
        f"{len(held_out)} held-out runs of {SPEC} (mean ± std over runs):", "",
        *lines, "",
        f"smc_rbf+ppo beats smc_rbf's overall RMSE in {100 * wins:.0f} % of the held-out runs.",
    ])  # fmt: skip
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ppo.md").write_text(text + "\n")
    (out / "ppo.json").write_text(json.dumps({
        "train_steps": steps, "train_seconds": train_s, "held_out": held_out,
        "rmse": rows, "effort": effort, "win_rate_vs_smc_rbf": wins,
    }, indent=2) + "\n")  # fmt: skip


if __name__ == "__main__":
    main()
