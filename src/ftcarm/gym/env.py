"""``ftcarm/Arm-v0``: a scenario's closed loop as a Gymnasium environment.

One environment step is one controller sample ``Ts`` of the scenario: the action is held
over the sample (zero-order hold) while the compiled plant integrates the arm with the
scenario's faults, torque limits and integrator (:class:`ftcarm.sim.stepping.Simulation`).
The vector environment steps its ``num_envs`` lanes in one compiled call per step.

Keyword arguments (``gymnasium.make("ftcarm/Arm-v0", **kwargs)``):

- ``scenario``: a built-in scenario's name or a scenario file (default ``"paper"``), or a
  :class:`~ftcarm.config.scenario.Scenario`;
- ``mode``: ``"torque"`` (the action is the whole torque) or ``"residual"`` (added to the
  torque of ``base``, compiled into the step);
- ``base``: any controller of the scenario (default ``"smc_rbf"``), used in residual mode;
- ``randomize``: a sweep spec (a built-in sweep's name or a file, docs/sweeps.md) whose
  distributions and ``[draw]`` give each episode its faults and parameters: episode ``i``
  is run ``index`` of the spec, ``index`` drawn from the environment's generator, which
  ``reset(seed=...)`` seeds, or given as ``reset(options={"run_index": i})`` (one per
  lane in the vector environment: held-out evaluation runs); its base scenario is the
  environment's;
- ``duration``: episode length in seconds (default the scenario's), at most the scenario's;
- ``error_scale`` (rad, default 0.01), ``effort_weight`` (default 0.01),
  ``fail_penalty`` (default 100): the reward's terms below;
- ``action_scale``: N·m per unit of action per joint (default: the joint's effort limit
  where the scenario has one, else twice the largest torque the reference needs on the
  nominal arm, ``max_k |M(q_d) q̈_d + C q̇_d + G|``); ``residual_fraction`` (default 0.2):
  in residual mode the action is scaled by this fraction of it.

**Observation** (float64, :func:`observation_names`): for ``n`` joints, ``7n + 1``
values — the tracking error ``e = q - q_d`` and ``ė = q̇ - q̇_d`` as the controller
measures them, the measured ``q`` and ``q̇`` (sensor faults applied), the reference
``q_d``, ``q̇_d``, ``q̈_d``, and ``t / T``. The true state and the faults never enter it.

**Action** (float32, in [-1, 1]^n, clipped): ``τ = a · action_scale`` (torque mode) or
``τ = τ_base + a · residual_fraction · action_scale`` (residual mode); the drive's torque
limit and the actuator faults act on it after, as in every ftcarm run.

**Reward** of the step from ``t_k`` to ``t_k+1``, with the true error ``e`` at ``t_k+1``::

    r = -mean_i (e_i / error_scale)^2 - effort_weight · mean_i a_i^2   (- fail_penalty)

the penalty where the run fails there (diverged or non-finite: ``terminated``). An episode
is the scenario's ``N = T / Ts + 1`` samples: its last step's action is logged at ``T``
and not held (the run ends there), and that step is ``truncated``.

**info**: the ground truth, for evaluation only — ``q_true``, ``dq_true``,
``fault_active`` (which fault instances act, named by ``fault_names``), ``d`` (the lumped
uncertainty of eq. (2) on the last sample), ``t``, ``k``, ``status`` and, after a
randomized reset, ``run_index``.

With ``mode="residual"`` and a zero action every step, an episode is
``simulate(scenario, base)``, bit for bit (tests/test_gym.py).

The vector environment's lanes run in lockstep (one time for all): when one lane's run
fails, the others are truncated at that step, and the next ``step`` resets all of them
(autoreset mode ``NEXT_STEP``, for the batch).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from ftcarm.analysis.sweep_load import load_sweep
from ftcarm.analysis.sweep_spec import run_scenario
from ftcarm.config.scenario import Scenario, load_scenario
from ftcarm.sim import sampled_loop
from ftcarm.sim.result import sample_count, torque_limits
from ftcarm.sim.run_inputs import reference_cached
from ftcarm.sim.stepping import Observation, Simulation

Array = NDArray[np.float64]
MODES = ("torque", "residual")
MAX_RUN_INDEX = 2**31 - 1


def observation_names(n: int) -> list[str]:
    """The observation's entries, in order, for ``n`` joints."""
    groups = ("e", "de", "q", "dq", "qd", "dqd", "ddqd")
    return [f"{g}{i + 1}" for g in groups for i in range(n)] + ["t_over_T"]


def _scenario(scenario: Any) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def shortened(sc: Scenario, duration: float | None) -> Scenario:
    """``sc`` with its duration ``duration`` s (None: as it is), at most its own."""
    if duration is None:
        return sc
    full = sc.simulation.duration
    if not 0.0 < float(duration) <= full:
        raise ValueError(f"duration: expected a time in (0, {full:g}] s, got {duration!r}")
    return sampled_loop.shortened(sc, float(duration))


def reference_torque(sc: Scenario, every: int = 10) -> Array:
    """``max_k |M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d)|`` per joint on the nominal arm,
    over every ``every``-th sample of the reference (the default action scale where the
    scenario has no effort limits)."""
    ts = sc.simulation.sample_time
    ref, _ = reference_cached(sc.arm, sc.reference, ts, sample_count(sc.simulation.duration, ts))
    q, dq, ddq = ref.q[::every], ref.dq[::every], ref.ddq[::every]
    return np.abs(sc.arm.ns_torque(q, dq, dq, ddq)).max(axis=0)  # inverse dynamics, batched


class _Lanes:
    """What the single and the vector environment share: ``num`` lanes of a Simulation,
    the scaling of actions, the observation and the reward."""

    def __init__(
        self, num: int, scenario: Any = "paper", mode: str = "torque", base: str = "smc_rbf",
        randomize: Any = None, duration: float | None = None, error_scale: float = 0.01,
        effort_weight: float = 0.01, fail_penalty: float = 100.0,
        action_scale: Any = None, residual_fraction: float = 0.2,
    ) -> None:  # fmt: skip
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        for name, value in (("error_scale", error_scale), ("residual_fraction", residual_fraction)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive number, got {value!r}")
        for name, value in (("effort_weight", effort_weight), ("fail_penalty", fail_penalty)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a number >= 0, got {value!r}")
        self.spec = None
        if randomize is not None:
            self.spec = load_sweep(randomize, controllers=[base]) if mode == "residual" else (
                load_sweep(randomize))  # fmt: skip
            sc = self.spec.base
        else:
            sc = _scenario(scenario)
        self.duration = duration
        self.scenario = shortened(sc, duration)
        self.mode, self.base = mode, base
        self.n = n = self.scenario.arm.n
        self.error_scale, self.effort_weight = float(error_scale), float(effort_weight)
        self.fail_penalty = float(fail_penalty)
        if action_scale is None:
            lim = torque_limits(self.scenario)
            scale = np.where(np.isfinite(lim), lim, 2.0 * reference_torque(self.scenario))
        else:
            scale = np.broadcast_to(np.asarray(action_scale, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise ValueError(f"action_scale: expected positive numbers per joint, got {scale}")
        self.scale = scale * (residual_fraction if mode == "residual" else 1.0)
        self.sim = Simulation(self.scenario, batch=num,
                              base=base if mode == "residual" else None)  # fmt: skip
        self.num = num
        self.T = self.sim.n_samples - 1
        self.run_index = np.full(num, -1)
        self.obs_size = 7 * n + 1

    def spaces(self) -> tuple[spaces.Box, spaces.Box]:
        obs = spaces.Box(-np.inf, np.inf, (self.obs_size,), dtype=np.float64)
        act = spaces.Box(-1.0, 1.0, (self.n,), dtype=np.float32)
        return obs, act

    def reset(self, rng: np.random.Generator, options: dict[str, Any] | None = None) -> Array:
        scenarios = None
        chosen = (options or {}).get("run_index")
        if chosen is not None and self.spec is None:
            raise ValueError("reset(options={'run_index': ...}) needs randomize=")
        if self.spec is not None:
            if chosen is None:
                self.run_index = rng.integers(0, MAX_RUN_INDEX, self.num)
            else:
                idx = np.broadcast_to(np.asarray(chosen, dtype=np.int64), (self.num,))
                if np.any((idx < 0) | (idx > MAX_RUN_INDEX)):
                    raise ValueError(f"run_index: expected runs in [0, {MAX_RUN_INDEX}]")
                self.run_index = idx.copy()
            scenarios = [shortened(run_scenario(self.spec, int(i)), self.duration)
                         for i in self.run_index]  # fmt: skip
        self.last = self.sim.reset(scenarios=scenarios)
        self.truth = self.sim.truth()
        return self._obs(self.last)

    def _obs(self, o: Observation) -> Array:
        frac = np.full((self.num, 1), o.k / max(self.T, 1))
        return np.concatenate([o.q - o.qd, o.dq - o.dqd, o.q, o.dq, o.qd, o.dqd, o.ddqd, frac],
                              axis=1)  # fmt: skip

    def step(self, action: Any) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_]]:
        a = np.asarray(action, dtype=np.float64).reshape(self.num, self.n)
        if not np.all(np.isfinite(a)):
            raise ValueError("action: must be finite")
        a = np.clip(a, -1.0, 1.0)
        was_alive = self.sim.alive()
        o = self.sim.step(a * self.scale)
        truth = self.truth = self.sim.truth()
        e = truth.q - o.qd
        e *= 1.0 / self.error_scale
        reward = (-(e * e).sum(axis=1) - self.effort_weight * (a * a).sum(axis=1)) / self.n
        failed = ~self.sim.ok() & was_alive
        reward = np.where(failed, -self.fail_penalty, reward)  # (e is NaN there)
        truncated = ~failed & (self.sim.k >= self.sim.n_samples) & was_alive
        self.last = o
        return self._obs(o), reward, failed, truncated

    def info(self) -> dict[str, Any]:
        """The ground truth now (after :meth:`reset` or :meth:`step`)."""
        o, truth = self.last, self.truth
        info = {"t": o.t, "k": o.k, "q_true": truth.q, "dq_true": truth.dq,
                "fault_active": truth.fault_active, "d": truth.d,
                "status": np.array(truth.status), "fault_names": self.sim.fault_names}  # fmt: skip
        if self.spec is not None:
            info["run_index"] = self.run_index.copy()
        return info


class ArmEnv(gymnasium.Env):
    """``ftcarm/Arm-v0``, one run (the module's docstring)."""

    metadata = {"render_modes": []}  # noqa: RUF012 (Gymnasium's own class attribute)

    def __init__(self, **kwargs: Any) -> None:
        self._lanes = _Lanes(1, **kwargs)
        self.observation_space, self.action_space = self._lanes.spaces()
        self.scenario = self._lanes.scenario

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        super().reset(seed=seed)
        obs = self._lanes.reset(self.np_random, options)
        return obs[0], _row(self._lanes.info())

    def step(self, action: Any) -> tuple[Array, float, bool, bool, dict[str, Any]]:
        if self._lanes.sim.done:
            raise RuntimeError("ArmEnv.step after the episode ended: reset() first")
        obs, reward, term, trunc = self._lanes.step(action)
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), _row(self._lanes.info())

    def result(self, controller: str | None = None) -> Any:
        """The episode's logs as a :class:`~ftcarm.sim.result.SimResult` (metrics, plots)."""
        return self._lanes.sim.result(0, controller or self._label())

    def _label(self) -> str:
        return f"{self._lanes.base}+residual" if self._lanes.mode == "residual" else "policy"


def _row(info: dict[str, Any]) -> dict[str, Any]:
    """A vector info's first lane, for the single environment."""
    keep = ("t", "k", "fault_names")
    return {k: (v if k in keep else v[0]) for k, v in info.items()}


class ArmVectorEnv(VectorEnv):
    """``ftcarm/Arm-v0``'s vector environment: ``num_envs`` lanes stepped in one compiled
    call per step (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        kwargs.pop("render_mode", None)
        self._lanes = _Lanes(int(num_envs), **kwargs)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = self._lanes.spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.scenario = self._lanes.scenario
        self._ended = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        super().reset(seed=seed)
        self._ended = False
        return self._lanes.reset(self.np_random, options), self._lanes.info()

    def step(
        self, actions: Any
    ) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        N = self.num_envs
        if self._ended:  # the batch's episodes ended at the last step: start new ones
            obs, info = self.reset()
            return obs, np.zeros(N), np.zeros(N, bool), np.zeros(N, bool), info
        obs, reward, term, trunc = self._lanes.step(actions)
        if term.any():  # lockstep: a failed lane ends the batch's episode
            trunc = ~term
        self._ended = bool(np.all(term | trunc))
        return obs, reward, term, trunc, self._lanes.info()

    def result(self, lane: int, controller: str = "policy") -> Any:
        """Lane ``lane``'s episode as a :class:`~ftcarm.sim.result.SimResult`."""
        return self._lanes.sim.result(lane, controller)
