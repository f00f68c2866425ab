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

from dataclasses import dataclass
from typing import Any

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "payload"


@dataclass(frozen=True, kw_only=True)
class Payload(FaultParams):
    """A point mass ``mass`` at the tool point from ``onset`` to ``end``. ``joints`` is not
    used: the mass sits on the tool link."""

    mass: float = param(doc="the payload's mass", unit="kg", positive=True)
    kind = NAME


Params = Payload


def with_payload(arm: Any, mass: float, point: Any = None) -> Any:
    """The arm with a point mass ``mass`` at ``point`` in its tool's frame (default: the
    tool point): :meth:`ftcarm.model.tree.ArmModel.with_point_mass`."""
    return arm.with_point_mass(mass, point)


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
