"""``encoder_noise``: white Gaussian noise on the joint's measured angle and velocity.

A sensor fault (a damaged encoder, electrical interference): from ``onset`` to ``end``
the controller measures ``q + σ z`` and ``q̇ + σ_v z'`` on the joints it names, ``z, z'``
independent standard normal draws per joint and sample. The draws are a pure function
of (``seed``, joint, sample): the same in a single run and in a lane of a batch, on any
machine, and independent of everything else (a counter-based generator: SplitMix64,
Steele, Lea & Flood 2014, then Box-Muller). The plant and the metrics use the true
state; the measured one is logged as ``q_meas``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "encoder_noise"
JOINT_STREAMS = 64  # stream = seed * 64 + joint: distinct per joint and seed


@dataclass(frozen=True, kw_only=True)
class EncoderNoise(FaultParams):
    """Gaussian noise of standard deviation ``sigma`` on the angle and ``sigma_rate`` on the
    velocity of the chosen joints, from ``onset`` to ``end``; ``seed`` picks the draws."""

    sigma: tuple[float, ...] = param(doc="standard deviation on the angle", unit="rad",
                                     per_joint=True, min=0.0)  # fmt: skip
    sigma_rate: tuple[float, ...] | float = param(
        0.0, "standard deviation on the velocity", unit="rad/s", per_joint=True, min=0.0
    )
    seed: int = param(0, "seed of the draws", integer=True, min=0, max=2**40, sweep=False)
    kind = NAME

    def __post_init__(self) -> None:
        if not isinstance(self.sigma_rate, tuple):  # the default: one number for every joint
            object.__setattr__(self, "sigma_rate", (float(self.sigma_rate),) * len(self.sigma))

    @property
    def stream(self) -> tuple[float, ...]:
        """Per joint, the generator's stream (exact as a float: below 2⁵³)."""
        return tuple(float(self.seed * JOINT_STREAMS + j) for j in range(len(self.sigma)))


Params = EncoderNoise


@njit(cache=True, inline="always")
def _mix(x):
    """SplitMix64's finaliser of a uint64."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True, inline="always")
def normal_pair(stream, k):
    """Two independent standard normal draws for (stream, sample k)."""
    golden = np.uint64(0x9E3779B97F4A7C15)
    base = _mix(np.uint64(stream) * golden + np.uint64(k) * np.uint64(0xD1B54A32D192ED03))
    a = _mix(base + golden)
    b = _mix(base + golden + golden)
    u1 = (float(a >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)  # (0, 1]
    u2 = float(b >> np.uint64(11)) * (1.0 / 9007199254740992.0)  # [0, 1)
    r = np.sqrt(-2.0 * np.log(u1))
    return r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)


@njit(cache=True, inline="always")
def sensor(sigma, sigma_rate, stream, q, dq, k):
    z1, z2 = normal_pair(int(stream), k)
    return q + sigma * z1, dq + sigma_rate * z2


SPEC = FaultSpec(
    name=NAME,
    summary="encoder noise: the controller measures q + sigma z, dq + sigma_rate z' (seeded)",
    equations="docs/faults.md (encoder_noise)",
    params=Params,
    effect="sensor",
    order=90,
    law=sensor,
    levels=("sigma", "sigma_rate", "stream"),
    scaled=("sigma", "sigma_rate"),
)
