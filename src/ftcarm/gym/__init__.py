"""Gymnasium environments of ftcarm's scenarios, for learning fault-tolerant control.

``import ftcarm.gym`` registers ``ftcarm/Arm-v0`` (a single environment and a vector
environment whose lanes step in one compiled call)::

    import gymnasium as gym
    import ftcarm.gym  # registers ftcarm/Arm-v0

    env = gym.make("ftcarm/Arm-v0", scenario="paper", mode="residual", base="smc_rbf")
    envs = gym.make_vec("ftcarm/Arm-v0", num_envs=8,
                        vectorization_mode="vector_entry_point", scenario="paper")

The observation, action, reward and ``info`` are documented in :mod:`ftcarm.gym.env` and
docs/gym.md. Gymnasium is an optional dependency: ``pip install "ftcarm[gym]"``.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # the extra is not installed
    raise ImportError(
        'ftcarm.gym needs Gymnasium: pip install "ftcarm[gym]" (or pip install gymnasium)'
    ) from exc

from ftcarm.gym.env import ArmEnv, ArmVectorEnv, observation_names

ENV_ID = "ftcarm/Arm-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="ftcarm.gym.env:ArmEnv",
        vector_entry_point="ftcarm.gym.env:ArmVectorEnv",
    )

__all__ = ["ENV_ID", "ArmEnv", "ArmVectorEnv", "observation_names"]
