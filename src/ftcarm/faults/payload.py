"""``payload``: a point mass picked up at the tool from the onset.

A plant fault (an unexpected load, a grasped object heavier than planned): from ``onset``
to ``end`` the plant is the arm with a point mass ``mass`` at its tool point, i.e. its tool
link's mass, centre of mass and inertia change
(:func:`with_payload`); the controller keeps its nominal arm. It changes M(q), C(q, q̇) q̇
and G(q) together, so it is not a force law: the loop switches the plant's dynamics to
the loaded arm while it acts. At most one payload per scenario. The logged lumped
uncertainty ``d`` (eq. 2) covers the force and actuator faults, not the payload's share
``ΔM q̈ + Δ(C q̇ + G)``, which needs q̈.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..components import FaultParams, FaultSpec, param

NAME = "payload"


@dataclass(frozen=True, kw_only=True)
class Payload(FaultParams):
    """A point mass ``mass`` at the tool point from ``onset`` to ``end``. ``joints`` is not
    used: the mass sits on the tool link."""

    mass: float = param(doc="the payload's mass", unit="kg", positive=True)
    kind = NAME


Params = Payload


def _shifted(mass: float, com: np.ndarray, inertia: np.ndarray, m_p: float, r: np.ndarray):
    """Mass, centre of mass and inertia (about the new centre) of a body plus a point mass
    ``m_p`` at ``r``, all in the body's frame (parallel-axis theorem)."""
    m = mass + m_p
    c = (mass * com + m_p * r) / m

    def about(d: np.ndarray) -> np.ndarray:
        return float(d @ d) * np.eye(3) - np.outer(d, d)

    inertia_new = inertia + mass * about(com - c) + m_p * about(r - c)
    return m, c, inertia_new


def with_payload(arm: Any, mass: float, point: Any = None) -> Any:
    """The arm (a DH :class:`~ftcarm.arm.Arm` or a tree :class:`~ftcarm.tree.ArmModel`) with
    a point mass ``mass`` at ``point`` in its tool link's frame (default: the tool point)."""
    from ..arm import Arm
    from ..tree import ArmModel, inertia6

    if isinstance(arm, ArmModel):
        k = arm.tool_frame
        r = np.asarray(arm.tool_point if point is None else point, dtype=float)
    elif isinstance(arm, Arm):
        k = arm.n - 1
        r = np.asarray(arm.tool if point is None else point, dtype=float)
    else:  # pragma: no cover - every arm is one of the two
        raise TypeError(f"not an arm: {type(arm).__name__}")
    j = arm.joints[k]
    m, c, inertia = _shifted(j.mass, np.asarray(j.com, float), j.inertia_matrix(), mass, r)
    joint = dataclasses.replace(j, mass=float(m), com=tuple(float(x) for x in c),
                                inertia=tuple(float(x) for x in inertia6(inertia)))  # fmt: skip
    joints = (*arm.joints[:k], joint, *arm.joints[k + 1 :])
    name = f"{arm.name}+{mass:g}kg"
    if isinstance(arm, ArmModel):
        return dataclasses.replace(arm, name=name, joints=joints)
    return Arm.from_joints(name, list(joints), arm.gravity_vector, arm.tool, arm.description,
                           arm.source)  # fmt: skip


def loaded_arm(arm: Any, faults: Any) -> Any:
    """The plant ``arm`` as the scenario's payload fault loads it, or None without one (at
    most one per scenario: the loop has two arms to switch between, empty and loaded)."""
    loads = [f for f in faults if f.kind == NAME]
    if len(loads) > 1:
        raise ValueError("at most one payload fault per scenario")
    return with_payload(arm, loads[0].mass) if loads else None


SPEC = FaultSpec(
    name=NAME,
    summary="payload: a point mass at the tool changes the plant's M, C and G",
    equations="docs/faults.md (payload)",
    params=Params,
    effect="plant",
    order=110,
    scaled=("mass",),
    at_most_one=True,  # the loop switches between two arms, empty and loaded
)
