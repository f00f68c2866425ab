"""What generated code bakes in of an arm: its structure (:class:`Structure` for a DH arm,
:class:`TreeStructure` for a tree arm), read from the arm's kernel arrays or its model.

The structure is the geometry (or the tree) and which parameters are exactly zero or
exactly ±1; the values themselves stay run-time arguments, so arms that differ only in
their values share one generated module.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

CODEGEN_VERSION = 2  # printed in the generated docstrings, part of the tree modules' names
# Above this many joints the symbolic expressions grow past what is worth generating
# (SymPy time grows quickly); the generic kernels serve such arms.
MAX_JOINTS = 8
INERTIA_IDX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
"""The six independent entries of an inertia tensor, in the order xx, yy, zz, xy, xz, yz."""


@dataclasses.dataclass(frozen=True)
class Structure:
    """What generated code bakes in: geometry and which parameters are exactly zero."""

    dh: tuple[tuple[float, float, float, float], ...]
    mass: tuple[bool, ...]  # non-zero flags
    com: tuple[tuple[bool, bool, bool], ...]
    inertia: tuple[tuple[bool, ...], ...]  # xx, yy, zz, xy, xz, yz
    gravity: tuple[bool, bool, bool]

    @property
    def n(self) -> int:
        return len(self.dh)


def structure_of(dh: Any, mass: Any, com: Any, inertia: Any, gvec: Any) -> Structure:
    """The :class:`Structure` of one arm's kernel arrays (``ArmArrays`` order)."""
    dh = np.asarray(dh, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    return Structure(
        dh=tuple(tuple(float(x) for x in row) for row in dh),
        mass=tuple(bool(x != 0.0) for x in np.asarray(mass)),
        com=tuple(tuple(bool(x != 0.0) for x in row) for row in np.asarray(com)),
        inertia=tuple(tuple(bool(I[a, b] != 0.0) for a, b in INERTIA_IDX) for I in inertia),
        gravity=tuple(bool(x != 0.0) for x in np.asarray(gvec)),  # type: ignore[arg-type]
    )


@dataclasses.dataclass(frozen=True)
class TreeStructure:
    """What a tree arm's generated plant dynamics bake in (:func:`tree_dynamics_source`):
    the joint count and each joint's parent, and which values are exactly constant.

    ``axes`` and ``R`` hold, per entry, its value where it is exactly 0, 1 or -1 (in every
    row of the run's arm) and None where it is read at run time; ``p``, ``mass``, ``com``,
    ``inertia`` (xx, yy, zz, xy, xz, yz) and ``gravity`` are non-zero flags, as in
    :class:`Structure`. Nothing is snapped: a value is baked in only where it *is* that
    number, so generated code computes what :mod:`ftcarm.dynamics.rnea` computes up to rounding.
    The flags left None (a structure of ``parents`` alone) mean "anything": every value
    is read at run time.
    """

    parents: tuple[int, ...]
    axes: tuple[tuple[float | None, ...], ...] | None = None
    R: tuple[tuple[float | None, ...], ...] | None = None  # row-major 3 x 3 per joint
    p: tuple[tuple[bool, ...], ...] | None = None
    mass: tuple[bool, ...] | None = None
    com: tuple[tuple[bool, ...], ...] | None = None
    inertia: tuple[tuple[bool, ...], ...] | None = None
    gravity: tuple[bool, ...] | None = None

    @property
    def n(self) -> int:
        return len(self.parents)


def _exact_units(x: Any) -> tuple[tuple[float | None, ...], ...]:
    """Per joint (axis 1 of ``x``, rows on axis 0), each entry's value where it is exactly
    0, 1 or -1 in every row, else None."""
    x = np.asarray(x, dtype=float)
    flat = x.reshape(x.shape[0], x.shape[1], -1)
    first = flat[0]
    exact = np.all(flat == first, axis=0) & ((first == 0.0) | (np.abs(first) == 1.0))
    values = (first + 0.0).tolist()  # + 0.0: -0.0 as 0.0
    return tuple(
        tuple(v if e else None for v, e in zip(vs, es, strict=True))
        for vs, es in zip(values, exact.tolist(), strict=True)
    )


def _nonzero(x: Any) -> Any:
    """Non-zero flags of ``x`` over its leading (row) axis: True where any row is non-zero."""
    return _tuples(np.any(np.asarray(x, dtype=float) != 0.0, axis=0).tolist())


def _tuples(x: Any) -> Any:
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else bool(x)


def tree_structure_of(parents: Any, R: Any = None, p: Any = None, axes: Any = None,
                      mass: Any = None, com: Any = None, inertia: Any = None,
                      gravity: Any = None, rows: bool = False) -> TreeStructure:  # fmt: skip
    """The :class:`TreeStructure` of one tree arm's kernel arrays (``TreeArrays`` order);
    ``rows``: the arrays have a leading axis of rows (a run's empty and loaded arm),
    and the structure covers them all. With ``parents`` alone: the topology only."""
    parents = np.asarray(parents)
    if rows:
        if any(not np.array_equal(r, parents[0]) for r in parents):
            raise ValueError("the rows of one run's arm must share its tree")
        parents = parents[0]
    topo = tuple(int(k) for k in parents)
    if R is None:
        return TreeStructure(topo)
    arrays = [np.asarray(a, dtype=float) for a in (R, p, axes, mass, com, inertia, gravity)]
    if not rows:
        arrays = [a[None] for a in arrays]
    R_, p_, axes_, mass_, com_, inertia_, gravity_ = arrays
    i6 = np.stack([inertia_[:, :, a, b] for a, b in INERTIA_IDX], axis=-1)
    return TreeStructure(
        topo,
        axes=_exact_units(axes_),
        R=_exact_units(R_),
        p=_nonzero(p_),
        mass=_nonzero(mass_),
        com=_nonzero(com_),
        inertia=_nonzero(i6),
        gravity=_nonzero(gravity_),
    )


def arm_structure(arm: Any) -> Structure | TreeStructure:
    """The structure of a run's arm arrays (``ArmArrays`` or ``TreeArmArrays``): of every
    row at once (a plant with a payload has two arms, empty and loaded), a parameter
    being non-zero where it is in any row, so that the generated code covers them all."""
    if hasattr(arm, "parents"):
        return tree_structure_of(arm.parents, arm.R, arm.p, arm.axes, arm.mass, arm.com,
                                 arm.inertia, arm.gravity, rows=True)  # fmt: skip
    rows = [structure_of(arm.dh[r], arm.mass[r], arm.com[r], arm.inertia[r], arm.gvec[r])
            for r in range(arm.dh.shape[0])]  # fmt: skip
    if any(st.dh != rows[0].dh for st in rows):
        raise ValueError("the rows of one run's arm must share its geometry")

    def either(a: Any, b: Any) -> Any:
        if isinstance(a, tuple):
            return tuple(either(x, y) for x, y in zip(a, b, strict=True))
        return a or b

    out = rows[0]
    for st in rows[1:]:
        out = Structure(out.dh, either(out.mass, st.mass), either(out.com, st.com),
                        either(out.inertia, st.inertia),
                        either(out.gravity, st.gravity))  # fmt: skip
    return out


def model_structure(arm: Any) -> Structure | TreeStructure:
    """The structure of an :class:`~ftcarm.model.tree.ArmModel`: of its kernel arrays
    (:meth:`~ftcarm.model.tree.ArmModel.kernel_arrays`, as :func:`arm_structure` of one row)."""
    values = arm.kernel_arrays()
    if len(values) == 6:  # dh, mass, com, inertia, armature, gvec
        dh, mass, com, inertia, _armature, gvec = values
        return structure_of(dh, mass, com, inertia, gvec)
    parents, R, p, axes, mass, com, inertia, _armature, gravity = values
    return tree_structure_of(parents, R, p, axes, mass, com, inertia, gravity)


def enabled(st: Structure | TreeStructure) -> bool:
    """Whether straight-line code is generated for ``st``: arms of up to MAX_JOINTS joints
    (DH or tree; a tree's structure must carry its constants, not its topology alone)."""
    if isinstance(st, TreeStructure) and st.R is None:
        return False
    return os.environ.get("FTCARM_CODEGEN", "1") != "0" and 1 <= st.n <= MAX_JOINTS
