"""``friction``: viscous plus smooth Coulomb friction in the joints, eq. (5).

``tau_fric = b q̇ + c tanh(q̇ / ψ)`` per joint, a force the plant feels (docs/paper.md §2.2):
``M q̈ + C q̇ + G + tau_fric = tau``. Its slope ``b + c/ψ sech²(q̇/ψ)`` (up to 2000 N·m·s/rad
on the paper arm) goes into the integrator's W matrix, so the stiffness costs no step limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "friction"


@dataclass(frozen=True, kw_only=True)
class Friction(FaultParams):
    """Viscous plus smooth Coulomb friction, eq. (5), from ``onset`` (s) on."""

    viscous: tuple[float, ...] = param(doc="viscous coefficient b", unit="N·m·s/rad",
                                       per_joint=True, min=0.0)  # fmt: skip
    coulomb: tuple[float, ...] = param(doc="Coulomb level c", unit="N·m", per_joint=True,
                                       min=0.0)  # fmt: skip
    psi: tuple[float, ...] = param(doc="smoothing velocity ψ", unit="rad/s", per_joint=True,
                                   positive=True)  # fmt: skip
    kind = NAME


Params = Friction


@njit(cache=True, inline="always")
def force(viscous, coulomb, psi, q, dq):
    """``(b dq + c tanh(dq/ψ), b + c/ψ sech²(dq/ψ))`` of one joint."""
    th = np.tanh(dq / psi)
    return viscous * dq + coulomb * th, viscous + coulomb / psi * (1.0 - th * th)


SPEC = FaultSpec(
    name=NAME,
    summary="viscous + smooth Coulomb joint friction, b dq + c tanh(dq / psi)",
    equations="docs/paper.md §2.2, eq. (5)",
    params=Params,
    effect="force",
    order=10,
    law=force,
    levels=("viscous", "coulomb", "psi"),
    scaled=("viscous", "coulomb"),
    diagnosis="friction",
)
