"""``gear_wear``: a wearing gear train: its efficiency falls linearly from the onset, to a floor.

The model. A gear's loss at the tooth mesh is, to first order, sliding (Coulomb) friction
under the mesh load, so it is proportional to the torque transmitted: the gear delivers
``η u`` of the drive's torque ``u``, ``η`` its efficiency. Wear (abrasion and pitting of the
flanks, a lubricant that breaks down) lowers ``η`` while the gear runs. From ``onset`` to
``end``, per joint it names:

    loss(t)      = min(rate · (t - onset), max_loss)
    η(t)         = 1 - loss(t)
    τ_applied(t) = η(t) · u

so the loss grows at ``rate`` (1/s) from zero at the onset and stays at ``max_loss`` from
``t = onset + max_loss / rate`` on; ``max_loss = 1`` lets the gear wear until it transmits
nothing. Lumped uncertainty (eq. 2), with no other fault on the joint: ``d = loss(t) · τ``.

Assumptions, each a simplification a user should know of:

- the loss is proportional to the torque, whatever its sign and the direction of the power
  flow: no lower efficiency when the load back-drives the gear, no speed-dependent
  (churning, viscous) loss, no temperature;
- the wear is linear in time with a constant rate: an accelerated-life picture (a real
  gear loses efficiency over months; ``rate`` compresses that into a run), not a wear law
  in load and sliding distance;
- the efficiency is read at the start of each held piece of a sample interval
  (docs/faults.md): the actuator holds ``η(t_piece) u`` over the piece, as every
  actuator fault holds its torque, so the loss rises in steps of ``rate · Ts`` (1e-4 at
  0.01/s and Ts = 10 ms);
- at ``end`` the gear is as new (replaced), as every fault's end restores its joint;
- the gear sits after the motor and its drive: it applies after every other actuator
  kind (its ``order``), on what they deliver.

Diagnosis: a torque-proportional loss is the ``efficiency`` signature of
:mod:`ftcarm.analysis.diagnosis` (docs/diagnosis.md, "Fault class"); the fitted ``alpha`` is the
mean of ``η`` over the fit window.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from ftcarm.components import FaultParams, FaultSpec, param

NAME = "gear_wear"


@dataclass(frozen=True, kw_only=True)
class GearWear(FaultParams):
    """A gear whose efficiency falls by ``rate`` per second from ``onset``, by at most
    ``max_loss``, until ``end``."""

    rate: tuple[float, ...] = param(doc="efficiency lost per second of wear", unit="1/s",
                                    per_joint=True, min=0.0)  # fmt: skip
    max_loss: tuple[float, ...] | float = param(
        1.0, "the largest loss of efficiency (1: until it transmits nothing)", per_joint=True,
        min=0.0, max=1.0,
    )  # fmt: skip
    kind = NAME

    def __post_init__(self) -> None:
        if not isinstance(self.max_loss, tuple):  # the default: one number for every joint
            object.__setattr__(self, "max_loss", (float(self.max_loss),) * len(self.rate))


Params = GearWear


@njit(cache=True, inline="always")
def actuator(rate, max_loss, tau, age):
    """``(1 - min(rate · age, max_loss)) · tau``, ``age = t - onset`` (s)."""
    return (1.0 - min(rate * age, max_loss)) * tau


SPEC = FaultSpec(
    name=NAME,
    summary="gear wear: efficiency 1 - min(rate (t - onset), max_loss), falling from the onset",
    equations="docs/faults.md (gear_wear); the module docstring",
    params=Params,
    effect="actuator",
    order=65,
    law=actuator,
    levels=("rate", "max_loss"),
    scaled=("rate",),
    timed=True,
    diagnosis="efficiency",
)
