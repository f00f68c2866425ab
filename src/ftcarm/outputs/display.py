"""How ftcarm shows things to a person, whatever draws them (the matplotlib figures, the
HTML report, the animation, the tables): controller names and colours, a fault instance
as a :class:`FaultMark` (what it is, when and on which joints it acts), an arm's links
as one line. Imports no drawing library.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm import components

if TYPE_CHECKING:
    from ftcarm.components.faults import Fault

# Controllers without a colour of their own (:attr:`ftcarm.components.specs.ControllerSpec.colour`).
OTHER_COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")
REFERENCE_COLOR = "black"


def _spec(controller: str) -> Any:
    """The spec of registered controller ``controller``; None for another name."""
    return components.controller_spec(controller) if controller in components.CONTROLLERS else None


def display_name(controller: str) -> str:
    """A controller's label (its spec's: ``smc`` -> ``SMC``, ``smc_rbf`` -> ``SMC-RBFNN``);
    a name without one as is."""
    spec = _spec(controller)
    return spec.display if spec is not None else controller


def own_colour(controller: str) -> str | None:
    """A controller's own colour (its spec's), None where it has none."""
    spec = _spec(controller)
    return spec.colour or None if spec is not None else None


def controller_colors(names: Iterable[str]) -> dict[str, str]:
    """Each controller's own colour (the paper's blue SMC and red SMC-RBFNN); the others get
    the spare colours in turn."""
    out: dict[str, str] = {}
    spare = 0
    for name in names:
        colour = own_colour(name)
        if colour is not None:
            out[name] = colour
        else:
            out[name] = OTHER_COLORS[spare % len(OTHER_COLORS)]
            spare += 1
    return out


@dataclass(frozen=True)
class FaultMark:
    """One fault instance as a person reads it: in the figures, the HTML report and the
    animation (:func:`fault_marks`).

    It acts for ``onset <= t < end`` (s; ``end`` infinite: to the end of the run) on
    ``joints``, numbered from 1 (None: every joint), as the simulator applies it
    (:mod:`ftcarm.components.faults`). ``label`` names it: ``"friction"``, ``"α = 0.5"``.
    """

    label: str
    onset: float
    end: float = math.inf
    joints: tuple[int, ...] | None = None

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` (s): ``onset <= t < end``."""
        return self.onset <= t < self.end

    def acts_on(self, joint: int) -> bool:
        """Whether the fault acts on ``joint`` (numbered from 1)."""
        return self.joints is None or joint in self.joints

    @property
    def where(self) -> str:
        """``"joint 2"``, ``"joints 1, 4"``, or ``""`` for every joint."""
        if self.joints is None:
            return ""
        s = "s" if len(self.joints) > 1 else ""
        return f"joint{s} " + ", ".join(str(j) for j in self.joints)

    @property
    def when(self) -> str:
        """``"from 10 s"``, or ``"5-8 s"`` for a fault that ends."""
        if math.isfinite(self.end):
            return f"{self.onset:g}-{self.end:g} s"
        return f"from {self.onset:g} s"

    def describe(self) -> str:
        """The whole fault in a few words: ``"torque_bias on joint 2, 5-8 s"``,
        ``"friction from 10 s"``."""
        where = f" on {self.where}" if self.where else ""
        sep = "," if math.isfinite(self.end) else ""
        return f"{self.label}{where}{sep} {self.when}"


def fault_marks(faults: Sequence[Fault]) -> list[FaultMark]:
    """Each fault of a scenario as a :class:`FaultMark`, in the scenario's order, labelled as
    its kind's spec says (:meth:`ftcarm.components.specs.FaultSpec.label`: the kind, ``"friction"``;
    for efficiency its α, ``"α = 0.5"``)."""
    marks = []
    for f in faults:
        label = components.fault_spec(f.kind).label(f)
        joints = None if f.joints is None else tuple(int(j) for j in f.joints)
        marks.append(FaultMark(label, float(f.onset), float(f.end), joints))
    return marks


def active_faults(marks: Sequence[FaultMark], t: float) -> str:
    """The faults acting at time ``t``, for a title: ``"friction from 10 s; torque_bias on
    joint 2, 5-8 s"``, or ``"none"``."""
    return "; ".join(m.describe() for m in marks if m.active(t)) or "none"


def link_path(parents: Sequence[int]) -> np.ndarray:
    """Point indices that draw an arm's links as one line with breaks: ``parents[k]`` is
    the point that point k's segment starts from (-1: none;
    :attr:`ftcarm.model.tree.ArmModel.link_parents`). A chain is drawn in order, ``0, 1, ..., K-1``;
    at a branch the line breaks (-1) and starts again at the branching point, so every
    segment is drawn parent -> child once (depth first, children in point order)."""
    children: list[list[int]] = [[] for _ in parents]
    roots = []
    for k, p in enumerate(parents):
        (children[p] if p >= 0 else roots).append(k)
    path: list[int] = []
    stack = [(r, i > 0) for i, r in reversed(list(enumerate(roots)))]
    while stack:
        k, restart = stack.pop()
        if restart:  # a new stroke: break, then from the parent (if any)
            path.append(-1)
            if parents[k] >= 0:
                path.append(parents[k])
        path.append(k)
        stack += [(c, i > 0) for i, c in reversed(list(enumerate(children[k])))]
    return np.array(path, dtype=np.int64)


def link_polyline(points: np.ndarray, parents: Sequence[int]) -> np.ndarray:
    """``points`` (..., K, 3) along :func:`link_path`: (..., L, 3), NaN at the breaks
    (matplotlib and Plotly leave a gap there)."""
    path = link_path(parents)
    out = np.asarray(points, dtype=float)[..., np.maximum(path, 0), :]
    out[..., path < 0, :] = np.nan
    return out
