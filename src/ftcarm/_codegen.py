"""Per-arm generated plant dynamics: M(q) and ``h = C(q, dq) dq + G(q)`` as straight-line code.

The generic kernels of :mod:`ftcarm._dynamics` loop over links and keep frames,
Jacobians and inertias in workspace arrays. For one fixed geometry most of that
work multiplies by the zeros and ones of the DH table (a planar joint has
``alpha = 0``; many links have ``a = 0`` or ``d = 0``) and by the zero centre-of-mass
components and products of inertia of the arm file. Here the same world-frame
algorithms (``_dynamics._link_state``, ``_assemble_mass``, ``_bias_from_state``) are
run once on SymPy symbols, with the geometry as numbers and every non-zero
inertial parameter as a symbol, and the result is printed after common
subexpression elimination as one Numba function without loops or arrays in
between. On the paper arm that is about 0.6 k operations instead of 2 k, and,
because it is one flat expression graph, the compiler can schedule it freely:
inside the integrator every evaluation waits on the previous one, so that
latency, not the operation count alone, sets the speed (docs/performance.md).

What is baked in is the *structure*: the DH table, the number of joints and
which inertial parameters are exactly zero (:class:`Structure`). The values
(masses, centres of mass, inertias, armatures, gravity) stay run-time arguments,
so ``mass_scale``, payload sweeps and a plant that differs from the nominal arm
share one generated module. The sines and cosines of the twists are used as the
exact 0 or ±1 when they are within 1e-12 of it (``cos(pi/2)`` is 6e-17 in floating
point); this moves results by ~1e-16 relative against the generic kernels.

Why a generated *module* and not a generated function passed to the loop kernels:
Numba cannot cache a kernel that takes a jitted function as an argument across
processes (the cache key holds the dispatcher's address, numba#2956), and a warm
``ftcarm run`` must not recompile. So the loop's source (:mod:`ftcarm._loop`,
:mod:`ftcarm._lanes`) is written into a file beside the generated dynamics, whose
definitions replace the generic ``mass_and_bias_ws`` and ``lane_mass_and_bias``
before anything compiles (Numba resolves globals at compile time). The file is
named by a hash of its own text, lives in the folder ``kernels`` of the user's
cache directory (``$FTCARM_CACHE_DIR``, else ``$XDG_CACHE_HOME/ftcarm`` or
``~/.cache/ftcarm``; :func:`kernels_dir`) and Numba caches it there like any module.
``FTCARM_CODEGEN=0`` selects the generic kernels instead (tests compare the two).

Tree arms (:class:`TreeStructure`) get generated plant dynamics too, without SymPy:
:class:`_Emitter` runs :mod:`ftcarm._rnea`'s CRBA and RNEA once on scalar values
that fold the structure's exact constants, unrolled over the tree, and prints the
straight-line result (:func:`tree_dynamics_source`). Their controllers' nominal
terms stay :mod:`ftcarm._rnea`'s recursive kernels.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
import inspect
import json
import os
import re
import sys
import tempfile
import types
from pathlib import Path
from typing import Any

import numpy as np

from . import feedback

CODEGEN_VERSION = 1  # printed in the generated docstrings
# Above this many joints the symbolic expressions grow past what is worth generating
# (SymPy time grows quickly); the generic kernels serve such arms.
MAX_JOINTS = 8
# The controller's Christoffel C needs SymPy to differentiate M, which grows fast with
# an arm's irregularity: 3 s for the paper arm (plant code 236 operations), 89 s for the
# irregular test arm (1296), where it saves little (6161 operations against ~9300). Arms
# whose generated plant code is larger than this keep the generic controller terms.
CONTROLLER_MAX_OPS = 600
_SNAP = 1e-12
_INERTIA_IDX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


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
        inertia=tuple(tuple(bool(I[a, b] != 0.0) for a, b in _INERTIA_IDX) for I in inertia),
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
    number, so generated code computes what :mod:`ftcarm._rnea` computes up to rounding.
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
    i6 = np.stack([inertia_[:, :, a, b] for a, b in _INERTIA_IDX], axis=-1)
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


# ---------------------------------------------------------------- symbolic dynamics


@dataclasses.dataclass
class _Sym:
    """Symbolic dynamics of one structure (see :func:`_symbolic`)."""

    loads: list[tuple[Any, str]]  # (symbol, the code that loads it)
    consts: list[tuple[Any, float]]  # (symbol, value) of the geometry's numbers
    ct: list[Any]  # cos and sin of each joint angle (plus offset)
    st: list[Any]
    dq: list[Any]
    M: Any  # n x n, without the armature
    h: list[Any]  # C dq + G


@functools.lru_cache(maxsize=8)
def _symbolic(st: Structure) -> _Sym:
    """Symbolic M and h of :mod:`ftcarm._dynamics`' algorithms, run on SymPy symbols."""
    import sympy as sp

    n = st.n
    loads: list[tuple[Any, str]] = []
    consts: list[tuple[Any, float]] = []

    def const(name: str, x: float) -> Any:
        for v in (0.0, 1.0, -1.0):
            if abs(x - v) < _SNAP:
                return sp.Integer(int(v))
        s = sp.Symbol(name)
        consts.append((s, float(x)))
        return s

    def load(name: str, code: str) -> Any:
        s = sp.Symbol(name)
        loads.append((s, code))
        return s

    ct, stn, dq = [], [], []
    for i in range(n):
        off = st.dh[i][3]
        arg = f"q[{i}]" if off == 0.0 else f"(q[{i}] + {off!r})"
        ct.append(load(f"ct{i}", f"np.cos({arg})"))
        stn.append(load(f"st{i}", f"np.sin({arg})"))
        dq.append(load(f"dq{i}", f"dq[{i}]"))
    m, com, inertia = [], [], []
    for i in range(n):
        m.append(load(f"m{i}", f"mass[{i}]") if st.mass[i] else sp.Integer(0))
        com.append([load(f"r{i}_{k}", f"com[{i}, {k}]") if st.com[i][k] else sp.Integer(0)
                    for k in range(3)])  # fmt: skip
        Ii = sp.zeros(3, 3)
        for flag, (a, b) in zip(st.inertia[i], _INERTIA_IDX, strict=True):
            if flag:
                s = load(f"I{i}_{a}{b}", f"inertia[{i}, {a}, {b}]")
                Ii[a, b] = s
                Ii[b, a] = s
        inertia.append(Ii)
    g = [load(f"g{k}", f"gvec[{k}]") if st.gravity[k] else sp.Integer(0) for k in range(3)]

    # Forward kinematics (_dynamics.frames): T_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha),
    # in base axes turned with the first joint, Q = Rz(q_0 + offset_0). Every output is a
    # dot product of vectors that all turn with Q except gravity, so the outputs are the
    # same with R_i -> Q^T R_i, o_i -> Q^T o_i and g -> Q^T g: joint 0's rotation drops out.
    g = [ct[0] * g[0] + stn[0] * g[1], -stn[0] * g[0] + ct[0] * g[1], g[2]]
    R = [sp.eye(3)]
    o = [sp.zeros(3, 1)]
    for i in range(n):
        a, al, d, _off = st.dh[i]
        ca = const(f"ca{i}", np.cos(al))
        sa = const(f"sa{i}", np.sin(al))
        a_s = const(f"a{i}", a)
        d_s = const(f"d{i}", d)
        c, s = (ct[i], stn[i]) if i > 0 else (sp.Integer(1), sp.Integer(0))
        Lm = sp.Matrix([[c, -s * ca, s * sa], [s, c * ca, -c * sa], [0, sa, ca]])
        o.append(o[i] + R[i] * sp.Matrix([a_s * c, a_s * s, d_s]))
        R.append(R[i] * Lm)
    cw = [o[i + 1] + R[i + 1] * sp.Matrix(com[i]) for i in range(n)]
    Iw = [R[i + 1] * inertia[i] * R[i + 1].T for i in range(n)]
    z = [R[j][:, 2] for j in range(n)]

    # Mass matrix (_dynamics._assemble_mass), without the armature.
    Mm = sp.zeros(n, n)
    for i in range(n):
        for a in range(i + 1):
            Jva = z[a].cross(cw[i] - o[a])
            Iza = Iw[i] * z[a]
            for b in range(a, i + 1):
                Jvb = z[b].cross(cw[i] - o[b])
                Mm[a, b] += m[i] * Jva.dot(Jvb) + z[b].dot(Iza)

    # Bias forces (_dynamics._bias_from_state): outward recursion at zero ddq, then sums.
    w = sp.zeros(3, 1)
    al_ = sp.zeros(3, 1)
    ao = sp.zeros(3, 1)
    f, tw = [], []
    gv = sp.Matrix(g)
    for i in range(n):
        al_ = al_ + w.cross(z[i]) * dq[i]
        w = w + z[i] * dq[i]
        r = cw[i] - o[i]
        f.append(m[i] * (ao + al_.cross(r) + w.cross(w.cross(r)) - gv))
        tw.append(Iw[i] * al_ + w.cross(Iw[i] * w))
        r = o[i + 1] - o[i]
        ao = ao + al_.cross(r) + w.cross(w.cross(r))
    h = []
    for j in range(n):
        s = sp.zeros(3, 1)
        for i in range(j, n):
            s += (cw[i] - o[j]).cross(f[i]) + tw[i]
        h.append(z[j].dot(s))
    for a in range(n):
        for b in range(a):
            Mm[a, b] = Mm[b, a]
    return _Sym(loads, consts, ct, stn, dq, Mm, h)


def _printer() -> Any:
    from sympy.printing.str import StrPrinter

    class _P(StrPrinter):
        def _print_Pow(self, expr: Any, rational: bool = False) -> str:  # x**2 -> x*x
            base, e = expr.as_base_exp()
            if e.is_Integer and 1 < int(e) <= 4:
                b = self.parenthesize(base, 100)
                return "*".join([b] * int(e))
            return super()._print_Pow(expr, rational)

        def _print_Float(self, expr: Any) -> str:
            return repr(float(expr))

    return _P()


def _straight_line(sym: _Sym, outputs: list[Any]) -> tuple[list[tuple[str, str]], list[str],
                                                           list[str], int]:  # fmt: skip
    """CSE of ``outputs``: (loads used, body lines, printed outputs, operation count)."""
    import sympy as sp

    temps, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    pr = _printer()
    used = set().union(*(e.free_symbols for _, e in temps), *(e.free_symbols for e in reduced))
    body = [f"{s} = {v!r}" for s, v in sym.consts if s in used]
    load_lines = [(str(s), code) for s, code in sym.loads if s in used]
    body += [f"{t} = {pr.doprint(e)}" for t, e in temps]
    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    return load_lines, body, [pr.doprint(e) for e in reduced], ops


def _mass_assignments(n: int, outs: list[str]) -> str:
    """Lines that store M from its printed upper triangle (``outs``' first entries), with
    the armature on the diagonal; ``{L}`` stands for a lane index (``.format(L=...)``)."""
    lines = []
    k = 0
    for a in range(n):
        for b in range(a, n):
            if a == b:
                lines.append(f"M[{a}, {a}{{L}}] = {outs[k]} + armature[{a}{{L}}]")
            else:
                lines.append(f"M[{a}, {b}{{L}}] = {outs[k]}")
                lines.append(f"M[{b}, {a}{{L}}] = M[{a}, {b}{{L}}]")
            k += 1
    return "\n".join(lines)


def controller_source(st: Structure) -> str:
    """Python source of the generated ``controller_terms_ws``: M, the Christoffel C and G
    (:func:`_controller_source`, kept on disk per structure: :func:`_stored`)."""
    return _controller_source_cached(st)


@functools.lru_cache(maxsize=8)
def _controller_source_cached(st: Structure) -> str:
    return _stored("controller-terms", st, lambda: _controller_source(st))


def _controller_source(st: Structure) -> str:
    """Python source of the generated ``controller_terms_ws``: M, the Christoffel C and G.

    ``C[i, j] = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k`` (as
    ``_dynamics.coriolis_matrix``), with dM/dq_k by the chain rule through
    ``cos`` and ``sin`` of q_k; G is h at zero velocity.
    """
    import sympy as sp

    n = st.n
    sym = _symbolic(st)
    Mm = sym.M
    dM = []
    for k in range(n):
        c, s = sym.ct[k], sym.st[k]
        dM.append(Mm.applyfunc(lambda e, c=c, s=s: sp.diff(e, c) * (-s) + sp.diff(e, s) * c))
    C = [[sp.Rational(1, 2) * sum(((dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * sym.dq[k]
                                   for k in range(n)), sp.Integer(0))
          for j in range(n)] for i in range(n)]  # fmt: skip
    G = [e.subs({v: 0 for v in sym.dq}) for e in sym.h]
    upper = [Mm[a, b] for a in range(n) for b in range(a, n)]
    flat_c = [C[i][j] for i in range(n) for j in range(n)]
    load_lines, body, outs, ops = _straight_line(sym, upper + flat_c + G)
    assign = _mass_assignments(n, outs).format(L="").splitlines()
    k = n * (n + 1) // 2
    for i in range(n):
        for j in range(n):
            assign.append(f"C[{i}, {j}] = {outs[k]}")
            k += 1
    assign += [f"G[{j}] = {outs[k + j]}" for j in range(n)]
    doc = f"Generated by ftcarm._codegen (version {CODEGEN_VERSION}), {ops} operations."
    lines = [f"{s} = {code}" for s, code in load_lines] + body + assign
    return (
        "\n\n@njit(cache=True, _nrt=False)\n"
        "def controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws):\n"
        f'    """M(q), the Christoffel C(q, dq) and G(q). {doc}"""\n    '
        + "\n    ".join(lines)
        + "\n"
    )


@functools.lru_cache(maxsize=8)
def _plant_code(st: Structure) -> tuple[list[tuple[str, str]], list[str], list[str], int]:
    """:func:`_straight_line` of the plant's M (upper triangle) and h, once per structure
    (and kept on disk: :func:`_stored`)."""
    loads, body, outs, ops = _stored("plant-dynamics", st, lambda: _plant_code_of(st))
    return [(s, code) for s, code in loads], body, outs, ops


def _stored(kind: str, st: Structure, make: Any) -> Any:
    """``make()`` (SymPy's work for the structure ``st``: 3-15 s for a 4-joint arm), kept as
    JSON in the kernel folder beside the modules, so that another process (the next
    command, the compile-ahead helper, a test worker) generating another module for the
    same arm (another controller, other faults) does not run SymPy again. Named by what the
    text depends on: ``st``, this generator's source, SymPy's version."""
    path = kernels_dir() / f"ftcarm_{kind}_{_structure_key(kind, st)}.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pass
    value = make()
    _write(json.dumps(value), path)
    return value


def _structure_key(kind: str, st: Structure) -> str:
    from importlib.metadata import version

    key = (kind, version("sympy"), CODEGEN_VERSION, repr(st), _own_source_hash())
    return hashlib.sha256(repr(key).encode()).hexdigest()[:20]


@functools.lru_cache(maxsize=1)
def _own_source_hash() -> str:
    return hashlib.sha256(inspect.getsource(sys.modules[__name__]).encode()).hexdigest()


def _plant_code_of(st: Structure) -> tuple[list[tuple[str, str]], list[str], list[str], int]:
    n = st.n
    sym = _symbolic(st)
    upper = [sym.M[a, b] for a in range(n) for b in range(a, n)]
    return _straight_line(sym, upper + list(sym.h))


_ARM_NAMES = ("dh", "mass", "com", "inertia", "armature", "gvec")


def _lane(code: str) -> str:
    """One run's load code as lane code: ``q[0]`` -> ``q[0, ln]`` (lane-major state),
    ``com[1, 2]`` -> ``com[b, 1, 2]`` (run-major arm values, ``b`` the lane's run)."""
    for name in _ARM_NAMES:
        code = re.sub(rf"\b{name}\[", f"{name}[b, ", code)
    return re.sub(r"\b(d?q)\[(\d+)\]", r"\1[\2, ln]", code)


def dynamics_source(st: Structure) -> str:
    """Python source of the generated ``plant_dynamics``: M(q) and ``h = C(q, dq) dq + G(q)``
    of every lane, one straight-line body inside a loop over the lanes."""
    n = st.n
    load_lines, body, outs, ops = _plant_code(st)
    outs_h = outs[n * (n + 1) // 2 :]
    assign = _mass_assignments(n, outs).format(L=", ln").splitlines()
    assign = [re.sub(r"armature\[(\d+), ln\]", r"armature[b, \1]", a) for a in assign]
    assign += [f"h[{j}, ln] = {e}" for j, e in enumerate(outs_h)]
    doc = f"Generated by ftcarm._codegen (version {CODEGEN_VERSION}), {ops} operations."
    # One loop over lanes around the same straight-line code. (Tried and dropped, each
    # slower, 74 against 56 ns per lane and evaluation: the sines and cosines in a loop of
    # their own; inputs gathered into one packed array and outputs scattered from another.
    # Numba's loop did not vectorize either way.)
    lines = [f"{s} = {_lane(code)}" for s, code in load_lines] + body + assign
    ind = "\n        "
    return (
        "\n\n@njit(cache=True, inline='always')\n"
        "def plant_dynamics(arm, runs, q, dq, M, h, ws):\n"
        f'    """M(q) and h = C(q, dq) dq + G(q) of every lane. {doc}"""\n'
        "    dh, mass, com, inertia, armature, gvec = arm\n"
        "    for ln in range(NL):\n"
        "        b = runs[ln]" + ind + ind.join(lines) + "\n"
        "\n\n@njit(cache=True, inline='always')\n"
        "def make_dynamics_workspace():\n"
        "    return np.empty(0)\n"
    )


# ---------------------------------------------------------------- tree arms: an emitter

_Val = Any  # a float constant or the name of a node of an _Emitter


class _Emitter:
    """Straight-line scalar code, built one operation at a time (no SymPy).

    A value is a Python float (a constant: the exact 0s and ±1s of a
    :class:`TreeStructure`, and numbers such as 2.0) or the name of a node. Operations
    on constants fold, ``0 x``, ``1 x``, ``x + 0`` and double negations drop out, and
    equal operations on equal arguments are one node (common subexpressions), so
    running an algorithm on these values writes it specialised to the structure. Each
    operation is kept as written: ``(a + b) + c`` stays in that order, so the code
    rounds as the algorithm does where no constant dropped out.
    """

    def __init__(self) -> None:
        self.nodes: dict[str, tuple[str, tuple[Any, ...]]] = {}  # name -> (op, args)
        self._memo: dict[tuple[Any, ...], str] = {}

    def _node(self, op: str, *args: Any) -> str:
        key = (op, *((type(a), a) for a in args))
        name = self._memo.get(key)
        if name is None:
            name = f"x{len(self.nodes)}"
            self.nodes[name] = (op, args)
            self._memo[key] = name
        return name

    def load(self, code: str) -> str:
        return self._node("load", code)

    def call(self, fn: str, a: _Val) -> _Val:
        return self._node("call", fn, a)

    def neg(self, a: _Val) -> _Val:
        if isinstance(a, float):
            return -a + 0.0
        op, args = self.nodes[a]
        if op == "neg":
            return args[0]
        return self._node("neg", a)

    def _negated(self, a: _Val) -> _Val | None:
        if isinstance(a, str) and self.nodes[a][0] == "neg":
            return self.nodes[a][1][0]
        return None

    def add(self, a: _Val, b: _Val) -> _Val:
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if a == 0.0 and isinstance(a, float):
            return b
        if b == 0.0 and isinstance(b, float):
            return a
        nb = self._negated(b)
        if nb is not None:
            return self.sub(a, nb)
        na = self._negated(a)
        if na is not None:
            return self.sub(b, na)
        return self._node("+", a, b)

    def sub(self, a: _Val, b: _Val) -> _Val:
        if isinstance(a, float) and isinstance(b, float):
            return a - b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float) and a == 0.0:
            return self.neg(b)
        nb = self._negated(b)
        if nb is not None:
            return self.add(a, nb)
        return self._node("-", a, b)

    def mul(self, a: _Val, b: _Val) -> _Val:
        if isinstance(a, float) and isinstance(b, float):
            return a * b + 0.0
        if isinstance(b, float):
            a, b = b, a
        if isinstance(a, float):
            if a == 0.0:
                return 0.0
            if a == 1.0:
                return b
            if a == -1.0:
                return self.neg(b)
        na, nb = self._negated(a), self._negated(b)
        if na is not None or nb is not None:
            out = self.mul(a if na is None else na, b if nb is None else nb)
            return out if na is not None and nb is not None else self.neg(out)
        return self._node("*", a, b)

    def sum(self, *terms: _Val) -> _Val:
        """``((t0 + t1) + t2) + ...``, left to right."""
        out: _Val = 0.0
        for t in terms:
            out = self.add(out, t)
        return out

    def dot(self, a: Any, b: Any) -> _Val:
        return self.sum(*(self.mul(x, y) for x, y in zip(a, b, strict=True)))

    def cross(self, a: Any, b: Any) -> tuple[_Val, _Val, _Val]:
        return (self.sub(self.mul(a[1], b[2]), self.mul(a[2], b[1])),
                self.sub(self.mul(a[2], b[0]), self.mul(a[0], b[2])),
                self.sub(self.mul(a[0], b[1]), self.mul(a[1], b[0])))  # fmt: skip

    def render(self, outputs: list[tuple[str, _Val]]) -> tuple[list[str], int]:
        """Lines computing ``target = value`` for each output: a node used more than once
        (outputs included), a load or a call gets a local of its own, the rest is written
        into its one use.
        Returns the lines and the number of arithmetic operations."""
        uses: dict[str, int] = {}
        stack = [v for _, v in outputs if isinstance(v, str)]
        seen: set[str] = set()
        while stack:
            v = stack.pop()
            uses[v] = uses.get(v, 0) + 1
            if v in seen:
                continue
            seen.add(v)
            op, args = self.nodes[v]
            if op != "load":
                stack += [a for a in args[1 if op == "call" else 0 :] if isinstance(a, str)]
        local = {v for v in seen if uses[v] > 1 or self.nodes[v][0] in ("load", "call")}
        text: dict[str, str] = {}

        def expr(a: _Val) -> str:
            if isinstance(a, float):
                return f"({a!r})" if a < 0 else repr(a)
            return a if a in local else text[a]

        lines = []
        ops = 0
        for v in self.nodes:  # creation order: arguments come first
            if v not in seen:
                continue
            op, args = self.nodes[v]
            if op == "load":
                t = args[0]
            elif op == "call":
                t = f"{args[0]}({expr(args[1])})"
            elif op == "neg":
                t = f"(-{expr(args[0])})"
                ops += 1
            else:
                t = f"({expr(args[0])} {op} {expr(args[1])})"
                ops += 1
            if v in local:
                lines.append(f"{v} = {t}")
            else:
                text[v] = t
        for target, v in outputs:
            e = expr(v)
            lines.append(f"{target} = {e[1:-1] if e.startswith('(') and v not in local else e}")
        return lines, ops


def _tree_plant(st: TreeStructure) -> tuple[list[str], int]:
    """M(q) (CRBA) and ``h = C(q, dq) dq + G(q)`` (RNEA at ddq = 0) of one lane as the
    lines of straight-line code: :mod:`ftcarm._rnea`'s ``mass_and_bias_ws``, unrolled over
    the bodies of ``st``'s tree with every spatial quantity a scalar local."""
    n = st.n
    par = st.parents
    e = _Emitter()

    def none(k: int) -> tuple[None, ...]:
        return (None,) * k

    axes_p = st.axes or (none(3),) * n
    R_p = st.R or (none(9),) * n
    p_nz = st.p or ((True,) * 3,) * n
    m_nz = st.mass or (True,) * n
    c_nz = st.com or ((True,) * 3,) * n
    i_nz = st.inertia or ((True,) * 6,) * n
    g_nz = st.gravity or (True,) * 3

    def value(known: float | None, code: str) -> _Val:
        return e.load(code) if known is None else known

    def flagged(flag: bool, code: str) -> _Val:
        return e.load(code) if flag else 0.0

    axis = [[value(axes_p[i][k], f"axes[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    p = [[flagged(p_nz[i][k], f"p[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    mass = [flagged(m_nz[i], f"mass[b, {i}]") for i in range(n)]
    com = [[flagged(c_nz[i][k], f"com[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    grav = [flagged(g_nz[k], f"gravity[b, {k}]") for k in range(3)]
    inertia = []
    for i in range(n):
        I = [[0.0] * 3 for _ in range(3)]
        for flag, (a, c) in zip(i_nz[i], _INERTIA_IDX, strict=True):
            if flag:  # the upper triangle, mirrored (inertias are symmetric)
                I[a][c] = I[c][a] = e.load(f"inertia[b, {i}, {a}, {c}]")
        inertia.append(I)
    dq = [e.load(f"dq[{i}, ln]") for i in range(n)]

    # E_i = R_i Rot(axis_i, q_i) (_local_rotations: Rodrigues' formula; a unit basis
    # vector's rotation exactly, with its 1 on the axis instead of c + (1 - c))
    E = []
    for i in range(n):
        c = e.call("np.cos", e.load(f"q[{i}, ln]"))
        s = e.call("np.sin", e.load(f"q[{i}, ln]"))
        x, y, z = axis[i]
        basis = all(isinstance(v, float) for v in axis[i]) and sorted(map(abs, axis[i])) == [
            0.0, 0.0, 1.0]  # fmt: skip
        if basis:
            k = [abs(v) for v in axis[i]].index(1.0)
            sk = e.mul(axis[i][k], s)
            rot: list[list[_Val]] = [[0.0] * 3 for _ in range(3)]
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            rot[k][k] = 1.0
            rot[k1][k1] = rot[k2][k2] = c
            rot[k2][k1] = sk
            rot[k1][k2] = e.neg(sk)
        else:
            u = e.sub(1.0, c)
            ux, uy, uz = e.mul(u, x), e.mul(u, y), e.mul(u, z)
            rot = [[e.add(c, e.mul(ux, x)), e.sub(e.mul(ux, y), e.mul(s, z)),
                    e.add(e.mul(ux, z), e.mul(s, y))],
                   [e.add(e.mul(ux, y), e.mul(s, z)), e.add(c, e.mul(uy, y)),
                    e.sub(e.mul(uy, z), e.mul(s, x))],
                   [e.sub(e.mul(ux, z), e.mul(s, y)), e.add(e.mul(uy, z), e.mul(s, x)),
                    e.add(c, e.mul(uz, z))]]  # fmt: skip
        Rm = [[value(R_p[i][3 * a + k], f"R[b, {i}, {a}, {k}]") for k in range(3)]
              for a in range(3)]  # fmt: skip
        E.append([[e.dot(Rm[a], [rot[0][k], rot[1][k], rot[2][k]]) for k in range(3)]
                  for a in range(3)])  # fmt: skip

    # body inertias about the frame origins (_body_inertias)
    hb, Io = [], []
    for i in range(n):
        m = mass[i]
        hb.append([e.mul(m, com[i][k]) for k in range(3)])
        cc = e.dot(com[i], com[i])
        Ii = [[e.sub(inertia[i][a][k], e.mul(hb[i][a], com[i][k])) for k in range(3)]
              for a in range(3)]  # fmt: skip
        for a in range(3):
            Ii[a][a] = e.add(Ii[a][a], e.mul(m, cc))
        Io.append(Ii)

    def to_child(i: int, w: Any, u: Any) -> tuple[list[_Val], list[_Val]]:
        x = e.cross(w, p[i])
        u = [e.add(u[k], x[k]) for k in range(3)]
        Ei = E[i]
        return ([e.dot([Ei[0][k], Ei[1][k], Ei[2][k]], w) for k in range(3)],
                [e.dot([Ei[0][k], Ei[1][k], Ei[2][k]], u) for k in range(3)])  # fmt: skip

    def to_parent(i: int, nv: Any, f: Any) -> tuple[list[_Val], list[_Val]]:
        Ei = E[i]
        g = [e.dot(Ei[a], f) for a in range(3)]
        x = e.cross(p[i], g)
        return [e.add(e.dot(Ei[a], nv), x[a]) for a in range(3)], g

    def inertia_times(i: int, w: Any, u: Any) -> tuple[list[_Val], list[_Val]]:
        a = e.cross(hb[i], u)
        b = e.cross(hb[i], w)
        return ([e.add(e.dot(Io[i][k], w), a[k]) for k in range(3)],
                [e.sub(e.mul(mass[i], u[k]), b[k]) for k in range(3)])  # fmt: skip

    # CRBA (_crba): composite inertias leaves to base, M along each path to the base
    cI = [[row[:] for row in Io[i]] for i in range(n)]
    ch = [hb[i][:] for i in range(n)]
    cm = mass[:]
    M: dict[tuple[int, int], _Val] = {}
    for i in range(n - 1, -1, -1):
        ax = axis[i]
        nv = [e.dot(cI[i][a], ax) for a in range(3)]
        f = list(e.cross(ax, ch[i]))
        M[i, i] = e.dot(ax, nv)
        j = i
        while par[j] >= 0:
            nv, f = to_parent(j, nv, f)
            j = par[j]
            M[i, j] = e.dot(axis[j], nv)
        k = par[i]
        if k >= 0:
            Ei = E[i]
            m = cm[i]
            r = p[i]
            hh = [e.dot(Ei[a], ch[i]) for a in range(3)]
            d = e.add(e.mul(2.0, e.dot(hh, r)), e.mul(m, e.dot(r, r)))
            for a in range(3):
                t = [e.dot(Ei[a], [cI[i][0][c], cI[i][1][c], cI[i][2][c]]) for c in range(3)]
                for c in range(a, 3):
                    val = e.dot(t, Ei[c])
                    val = e.sub(val, e.add(e.add(e.mul(hh[a], r[c]), e.mul(r[a], hh[c])),
                                           e.mul(e.mul(m, r[a]), r[c])))  # fmt: skip
                    cI[k][a][c] = e.add(cI[k][a][c], val)
                    if c != a:
                        cI[k][c][a] = cI[k][a][c]
                cI[k][a][a] = e.add(cI[k][a][a], d)
            ch[k] = [e.add(ch[k][a], e.add(hh[a], e.mul(m, r[a]))) for a in range(3)]
            cm[k] = e.add(cm[k], m)

    # RNEA at ddq = 0 (_rnea_pass)
    V: list[Any] = [None] * n
    A: list[Any] = [None] * n
    F: list[Any] = [None] * n
    for i in range(n):
        k = par[i]
        if k < 0:
            w, u, bb, cc_ = [0.0] * 3, [0.0] * 3, [0.0] * 3, [e.neg(g) for g in grav]
        else:
            (w, u), (bb, cc_) = V[k], A[k]
        w, u = to_child(i, w, u)
        bb, cc_ = to_child(i, bb, cc_)
        sv = [e.mul(axis[i][a], dq[i]) for a in range(3)]
        x = e.cross(w, sv)
        y = e.cross(u, sv)
        w = [e.add(w[a], sv[a]) for a in range(3)]
        bb = [e.add(bb[a], x[a]) for a in range(3)]
        cc_ = [e.add(cc_[a], y[a]) for a in range(3)]
        V[i], A[i] = (w, u), (bb, cc_)
        n1, f1 = inertia_times(i, bb, cc_)
        m2, g2 = inertia_times(i, w, u)
        za, zb = e.cross(w, m2), e.cross(u, g2)
        zc = e.cross(w, g2)
        F[i] = ([e.add(n1[a], e.add(za[a], zb[a])) for a in range(3)],
                [e.add(f1[a], zc[a]) for a in range(3)])  # fmt: skip
    tau: list[_Val] = [0.0] * n
    for i in range(n - 1, -1, -1):
        nv, f = F[i]
        tau[i] = e.dot(axis[i], nv)
        k = par[i]
        if k >= 0:
            n2, f2 = to_parent(i, nv, f)
            F[k] = ([e.add(F[k][0][a], n2[a]) for a in range(3)],
                    [e.add(F[k][1][a], f2[a]) for a in range(3)])  # fmt: skip

    outputs = []
    for i in range(n):
        for j in range(i + 1):
            outputs.append((f"M[{i}, {j}, ln]", M.get((i, j), 0.0)))
    outputs += [(f"h[{i}, ln]", tau[i]) for i in range(n)]
    lines, ops = e.render(outputs)
    out = []
    for line in lines:  # the armature on the diagonal; the upper triangle mirrored
        out.append(line)
        target = line.split(" = ", 1)[0]
        mo = re.fullmatch(r"M\[(\d+), (\d+), ln\]", target)
        if mo and mo[1] == mo[2]:
            out[-1] = f"{line} + armature[b, {mo[1]}]"
        elif mo:
            out.append(f"M[{mo[2]}, {mo[1]}, ln] = {target}")
    return out, ops


def tree_dynamics_name(st: TreeStructure) -> str:
    """The module name of ``st``'s generated plant dynamics (:func:`tree_dynamics_module`)."""
    return "ftcarm_treedyn_" + hashlib.sha256(repr((CODEGEN_VERSION, st)).encode()).hexdigest()[:20]


def tree_dynamics_source(st: TreeStructure) -> str:
    """Python source of the module holding a tree arm's generated dynamics, ``lane_dynamics``
    (one lane ``ln`` of run ``b``: M(q) into ``M[:, :, ln]``, C(q, dq) dq + G(q) into
    ``h[:, ln]``), from :func:`_tree_plant`'s straight-line code. Topology and the exact
    constants of ``st`` are baked in; every other value is read from the arm's arrays at
    run b's row.

    A module of its own, compiled once per arm structure: every kernel module of the arm
    (one per controller law, faults and lane count) calls it, where embedding it had each
    of them compile its ~800 (UR5) to ~2200 (Panda) statements again, which took a cold
    ``ftcarm run panda-faults`` past 30 s. Not inlined into its callers for the same
    reason; ``_nrt=False``: it allocates nothing."""
    lines, ops = _tree_plant(st)
    doc = f"Generated by ftcarm._codegen (version {CODEGEN_VERSION}), {ops} operations."
    ind = "\n    "
    return (
        f'"""ftcarm generated dynamics of a {st.n}-joint tree arm (CRBA and RNEA unrolled over\n'
        f'its tree). {doc}"""\n\n'
        "import numpy as np  # noqa: F401\n"
        "from numba import njit\n\n\n"
        "@njit(cache=True, _nrt=False)\n"
        "def lane_dynamics(arm, b, q, dq, M, h, ln):\n"
        f'    """M(q) and h = C(q, dq) dq + G(q) of lane ln, run b. {doc}"""\n'
        "    R, p, axes, mass, com, inertia, armature, gravity = (arm.R, arm.p, arm.axes,\n"
        "        arm.mass, arm.com, arm.inertia, arm.armature, arm.gravity)"
        + ind
        + ind.join(lines)
        + "\n"
    )


_TREE_PLANT_DYNAMICS = """

@njit(cache=True, inline='always')
def plant_dynamics(arm, runs, q, dq, M, h, ws):
    \"\"\"M(q) and h = C(q, dq) dq + G(q) of every lane: the arm structure's generated
    dynamics (module {name}), lane by lane.\"\"\"
    for ln in range(NL):
        tree_lane_dynamics(arm, runs[ln], q, dq, M, h, ln)


@njit(cache=True, inline='always')
def make_dynamics_workspace():
    return np.empty(0)
"""


def tree_plant_ops(st: TreeStructure) -> int:
    """Arithmetic operations of a tree arm's generated plant dynamics."""
    return _tree_plant(st)[1]


_PER_LANE_DYNAMICS = """

@njit(cache=True, inline='always')
def plant_dynamics(arm, runs, q, dq, M, h, ws):
    \"\"\"M(q) and h = C(q, dq) dq + G(q) of every lane: {what}, lane by lane.\"\"\"
    qs, dqs, Ms, hs, dws = ws
    for ln in range(NL):
        b = runs[ln]
        for i in range(NJ):
            qs[i] = q[i, ln]
            dqs[i] = dq[i, ln]
        a = arm_values(arm, b)
        {kernel}({values}, qs, dqs, Ms, hs, dws)
        for i in range(NJ):
            h[i, ln] = hs[i]
            for j in range(NJ):
                M[i, j, ln] = Ms[i, j]


@njit(cache=True, inline='always')
def make_dynamics_workspace():
    return (np.empty(NJ), np.empty(NJ), np.empty((NJ, NJ)), np.empty(NJ), {workspace}(NJ))
"""
"""The plant's dynamics by one arm kernel per lane (generic DH kernels or the tree's
recursive ones: ``kernel`` takes the arm's arrays as :data:`_ARM_VALUES` gives them)."""


def _per_lane_dynamics(what: str, kernel: str, workspace: str, n_values: int) -> str:
    """:data:`_PER_LANE_DYNAMICS` for ``kernel`` taking the ``n_values`` arrays of
    :data:`_ARM_VALUES` (spelled out: Numba does not inline a call with ``*args``)."""
    values = ", ".join(f"a[{i}]" for i in range(n_values))
    return _PER_LANE_DYNAMICS.format(what=what, kernel=kernel, workspace=workspace, values=values)


_ARM_VALUES = {
    "dh": """

@njit(cache=True, inline='always')
def arm_values(arms, b):
    \"\"\"Run b's DH arm as the tuple the arm kernels take.\"\"\"
    return (arms.dh[b], arms.mass[b], arms.com[b], arms.inertia[b], arms.armature[b],
            arms.gvec[b])
""",
    "tree": """

@njit(cache=True, inline='always')
def arm_values(arms, b):
    \"\"\"Run b's tree arm as the tuple the arm kernels take.\"\"\"
    return (arms.parents[b], arms.R[b], arms.p[b], arms.axes[b], arms.mass[b], arms.com[b],
            arms.inertia[b], arms.armature[b], arms.gravity[b])
""",
}

_TREE_NOMINAL_TERMS = {
    "MCG": """

@njit(cache=True, inline='always')
def nominal_terms(nom, q, dq, M, C, G, ws):
    \"\"\"M(q) (CRBA), the Christoffel-consistent C(q, dq) (Niemeyer–Slotine) and G(q) of the
    nominal tree arm.\"\"\"
    parents, R, p, axes, mass, com, inertia, armature, gravity = nom
    tree_controller_terms_ws(parents, R, p, axes, mass, com, inertia, armature, gravity,
                             q, dq, M, C, G, ws[0])


@njit(cache=True, inline='always')
def make_nominal_workspace():
    return (tree_make_workspace(NJ), np.zeros(NJ))
""",
    "G": """

@njit(cache=True, inline='always')
def nominal_terms(nom, q, dq, M, C, G, ws):
    \"\"\"G(q) of the nominal tree arm (RNEA at zero velocity and acceleration).\"\"\"
    parents, R, p, axes, mass, com, inertia, armature, gravity = nom
    zero = ws[1]
    tree_rnea_ws(parents, R, p, axes, mass, com, inertia, gravity, q, zero, zero, G, ws[0])


@njit(cache=True, inline='always')
def make_nominal_workspace():
    return (tree_make_workspace(NJ), np.zeros(NJ))
""",
}

_NOMINAL_TERMS = {
    "MCG": """

@njit(cache=True, inline='always')
def nominal_terms(nom, q, dq, M, C, G, ws):
    \"\"\"M(q), the Christoffel C(q, dq) and G(q) of the nominal arm.\"\"\"
    dh, mass, com, inertia, armature, gvec = nom
    controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws)


@njit(cache=True, inline='always')
def make_nominal_workspace():
    return make_workspace(NJ)
""",
    "G": """

@njit(cache=True, inline='always')
def nominal_terms(nom, q, dq, M, C, G, ws):
    \"\"\"G(q) of the nominal arm (the controller needs nothing else).\"\"\"
    dh, mass, com, inertia, armature, gvec = nom
    gravity_ws(dh, mass, com, gvec, q, G, ws)


@njit(cache=True, inline='always')
def make_nominal_workspace():
    return make_workspace(NJ)
""",
}


LAW_NAMES = {"force": "FORCE", "actuator": "ACTUATOR", "command": "COMMAND", "sensor": "SENSOR",
             "plant": None}  # fmt: skip
"""The compiled law a fault component of each ``EFFECT`` defines."""


def fault_law(comp: types.ModuleType) -> Any:
    """A fault component's compiled law (its ``FORCE``, ``ACTUATOR``, ``COMMAND`` or
    ``SENSOR``); None for a ``"plant"`` fault, which switches the plant's arm instead."""
    name = LAW_NAMES[comp.EFFECT]
    return None if name is None else getattr(comp, name)


def fault_state_size(kinds: tuple[str, ...]) -> int:
    """Floats of state per fault instance and joint: the largest ``STATE`` of the kinds
    (at least 1, so that the state array is never empty)."""
    from . import components

    return max([1, *(getattr(components.fault(k), "STATE", 0) for k in kinds)])


def faults_source(kinds: tuple[str, ...]) -> str:
    """The fault hooks for the kinds present, unrolled over the kinds (docs/components.md):

    - ``fault_instances(faults)``, ``fault_activity(plant, b, t, act, ln)``;
    - ``fault_force(faults, b, act, ln, r, q, dq) -> (f, slope)``: the sum of the force kinds;
    - ``fault_actuator(faults, b, act, ln, r, tau, fst)``: the actuator kinds in order, on
      what the drive delivers (called at every hold segment: a stateful one must be
      idempotent within a sample);
    - ``fault_command(faults, b, act, ln, r, tau, fst)``: the command kinds, once per
      sample, on the controller's output before the drive;
    - ``fault_sensor(faults, b, act, ln, r, q, dq, k, fst) -> (q, dq)``: the sensor kinds,
      once per sample, on what the controller measures;
    - ``fault_loaded(faults, act, ln)``: whether a plant kind (a payload) acts, so that
      the plant integrates its loaded arm (``PlantModel.arm`` rows ``B ..``).

    A stateless kind's law runs only while an instance is active; a stateful one
    (``STATE > 0`` floats per joint in ``fst[ln, g, r]``) runs at every sample on its
    joints, with ``active`` as an argument, so that it can keep its memory.
    """
    from . import components

    comps = {k: components.fault(k) for k in kinds}
    effect = {k: comps[k].EFFECT for k in kinds}
    state = {k: getattr(comps[k], "STATE", 0) for k in kinds}
    for k in kinds:
        if effect[k] == "force" and state[k]:
            raise ValueError(f"fault kind {k!r}: a force law has no state (STATE = 0)")
    ind = "\n    "

    def over(which: str, stateless: list[str], stateful: list[str]) -> list[str]:
        out = ["g = 0"]
        for c, k in enumerate(kinds):
            out.append(f"fs = faults[{c}]")
            if effect[k] == which:
                name = f"{k}_{which}"
                body = stateful if state[k] else stateless
                out += ["for j in range(fs.onset.shape[1]):"]
                out += ["    " + b.replace("LAW", name) for b in body]
            out.append("g += fs.onset.shape[1]")
        return out

    count = " + ".join(f"faults[{c}].onset.shape[1]" for c in range(len(kinds))) or "0"
    act = ["g = 0"]
    for c in range(len(kinds)):
        act += [f"fs = plant.faults[{c}]", "for j in range(fs.onset.shape[1]):",
                "    act[ln, g] = fs.onset[b, j] <= t < fs.end[b, j]", "    g += 1"]  # fmt: skip
    force_body = over("force", [
        "if act[ln, g + j] and fs.mask[b, j, r]:",
        "    fj, sj = LAW(fs.levels[b, j, r], q, dq)",
        "    f += fj",
        "    s += sj",
    ], [])  # fmt: skip
    act_body = over("actuator", [
        "if act[ln, g + j] and fs.mask[b, j, r]:",
        "    u = LAW(fs.levels[b, j, r], u)",
    ], [
        "if fs.mask[b, j, r]:",
        "    u = LAW(fs.levels[b, j, r], u, act[ln, g + j], fst[ln, g + j, r])",
    ])  # fmt: skip
    cmd_body = over("command", [
        "if act[ln, g + j] and fs.mask[b, j, r]:",
        "    u = LAW(fs.levels[b, j, r], u)",
    ], [
        "if fs.mask[b, j, r]:",
        "    u = LAW(fs.levels[b, j, r], u, act[ln, g + j], fst[ln, g + j, r])",
    ])  # fmt: skip
    sensor_body = over("sensor", [
        "if act[ln, g + j] and fs.mask[b, j, r]:",
        "    qm, dqm = LAW(fs.levels[b, j, r], qm, dqm, k)",
    ], [
        "if fs.mask[b, j, r]:",
        "    qm, dqm = LAW(fs.levels[b, j, r], qm, dqm, k, act[ln, g + j], fst[ln, g + j, r])",
    ])  # fmt: skip

    def fn(sig: str, doc: str, init: str, body: list[str], ret: str) -> str:
        return ("\n\n@njit(cache=True, inline='always')\n"
                f"def {sig}:\n    \"\"\"{doc}\"\"\"\n    {init}" + ind + ind.join(body)
                + f"\n    return {ret}\n")  # fmt: skip

    loaded = ["g = 0"]
    for c, k in enumerate(kinds):
        loaded.append(f"fs = faults[{c}]")
        if effect[k] == "plant":
            loaded += ["for j in range(fs.onset.shape[1]):", "    if act[ln, g + j]:",
                       "        return True"]  # fmt: skip
        loaded.append("g += fs.onset.shape[1]")
    return (
        fn("fault_loaded(faults, act, ln)",
           "Whether a plant fault (a payload) acts: the plant runs its loaded arm.",
           "", loaded, "False")
        + "\n\n@njit(cache=True, inline='always')\n"
        "def fault_instances(faults):\n"
        f"    return {count}\n"
        f"\n\nFAULT_STATE = {fault_state_size(kinds)}\n"
        "\n\n@njit(cache=True, inline='always')\n"
        "def fault_activity(plant, b, t, act, ln):\n"
        '    """act[ln, g] = onset_g <= t < end_g for every fault instance g of run b."""'
        + ind + ind.join(act) + "\n"
        + fn("fault_force(faults, b, act, ln, r, q, dq)",
             "The active fault forces on joint r and their slope in dq.",
             "f = 0.0\n    s = 0.0", force_body, "f, s")
        + fn("fault_actuator(faults, b, act, ln, r, tau, fst)",
             "The torque joint r's actuator applies for the tau its drive delivers.",
             "u = tau", act_body, "u")
        + fn("fault_command(faults, b, act, ln, r, tau, fst)",
             "The command joint r's drive receives for the controller's tau.",
             "u = tau", cmd_body, "u")
        + fn("fault_sensor(faults, b, act, ln, r, q, dq, k, fst)",
             "What the controller measures of joint r at sample k for its true q, dq.",
             "qm = q\n    dqm = dq", sensor_body, "qm, dqm")
    )  # fmt: skip


# ---------------------------------------------------------------- the module


def law_module(component: types.ModuleType) -> str:
    """The module whose ``STEP``, ``WORKSPACE`` and ``TERMS`` a controller component runs:
    the component itself, or the one it takes its compiled law from (``smc_rbf`` runs
    ``smc``'s, at m > 0 neurons). Kernels are keyed by it, so controllers sharing a law
    share one generated module and one compile."""
    name = component.STEP.__module__
    law = sys.modules[name]
    if (law.STEP, law.WORKSPACE, law.TERMS) != (component.STEP, component.WORKSPACE,
                                                 component.TERMS):  # fmt: skip
        return component.__name__  # the same STEP with other terms: a module of its own
    return name


@dataclasses.dataclass(frozen=True)
class Parts:
    """Everything a generated kernel module is written from.

    The plant and the nominal arm are both DH arms (:class:`Structure`) or both tree arms
    (:class:`TreeStructure`); :attr:`kind` says which.
    """

    plant: Structure | TreeStructure
    nominal: Structure | TreeStructure
    controller: str  # the module defining the controller's compiled STEP (law_module)
    faults: tuple[str, ...]  # fault kinds present, registry order
    integrator: str
    lanes: int  # NL

    def __post_init__(self) -> None:
        if type(self.plant) is not type(self.nominal) or self.plant.n != self.nominal.n:
            raise ValueError("the plant and the nominal arm must be of one kind and size")

    @property
    def kind(self) -> str:
        """``"dh"`` (generated or generic DH kernels) or ``"tree"`` (generated plant
        dynamics or :mod:`ftcarm._rnea`'s; the nominal terms by :mod:`ftcarm._rnea`)."""
        return "tree" if isinstance(self.plant, TreeStructure) else "dh"

    @property
    def generated(self) -> bool:
        """Whether the plant's dynamics are generated (and, for a DH arm, the nominal arm
        has its generated controller terms available; a tree arm's stay generic)."""
        if self.kind == "tree":
            return enabled(self.plant)
        return enabled(self.plant) and enabled(self.nominal)


def _pieces() -> str:
    """The loop template's pieces (:data:`ftcarm._loop.PIECES`), each with its decorator."""
    from . import _loop

    deco = {"inline": "@njit(cache=True, inline='always')",
            "nogil": "@njit(cache=True, nogil=True)",
            "nonrt": "@njit(cache=True, nogil=True, _nrt=False)",
            "": "@njit(cache=True)"}  # fmt: skip
    out = []
    for name, how in _loop.PIECES:
        out.append(deco[how] + "\n" + inspect.getsource(getattr(_loop, name)))
    return "\n\n".join(out)


def _array(x: Any) -> str:
    return "np.array(" + repr(np.asarray(x, dtype=float).tolist()) + ")"


def module_source(parts: Parts) -> str:
    """The whole generated module, from its parts: constants, the components' compiled
    pieces, the arm's dynamics, the fault hooks and the loop template's pieces."""
    from . import _loop, components

    ctrl = importlib.import_module(parts.controller)
    step_mod = ctrl.STEP.__module__
    ws_mod = ctrl.WORKSPACE.__module__
    ta, tc, tm, gamma = _loop.TABLEAUS[parts.integrator]
    n = parts.plant.n
    head = [
        f'"""ftcarm kernels: a {n}-joint arm, controller {parts.controller.rsplit(".", 1)[-1]},'
        f" faults {', '.join(parts.faults) or 'none'}, {parts.integrator}, {parts.lanes} lane(s);",
        f'generated by ftcarm._codegen (version {CODEGEN_VERSION})."""',
        "",
        "import numpy as np",
        "from numba import njit",
        "",
        "from ftcarm._dynamics import (controller_terms_ws, gravity_ws, make_workspace,",
        "                              mass_and_bias_ws)",
        "from ftcarm._loop import DIVERGED, INTERRUPTED, NONFINITE, OK, PROGRESS_EVERY",
        "from ftcarm._model import LoopData",
        "from ftcarm._rnea import controller_terms_ws as tree_controller_terms_ws",
        "from ftcarm._rnea import make_workspace as tree_make_workspace",
        "from ftcarm._rnea import mass_and_bias_ws as tree_mass_and_bias_ws",
        "from ftcarm._rnea import rnea_ws as tree_rnea_ws",
        f"from {step_mod} import {ctrl.STEP.__name__} as controller_step",
        f"from {ws_mod} import {ctrl.WORKSPACE.__name__} as CONTROLLER_WORKSPACE",
    ]
    if parts.kind == "tree" and parts.generated:
        head.append(f"from {tree_dynamics_name(parts.plant)} import lane_dynamics as "
                    "tree_lane_dynamics")  # fmt: skip
    for k in parts.faults:
        comp = components.fault(k)
        fn = fault_law(comp)
        if fn is not None:
            head.append(f"from {fn.__module__} import {fn.__name__} as {k}_{comp.EFFECT}")
    head += [
        "",
        f"NJ = {n}",
        f"NL = {parts.lanes}",
        f"NS = {tm.shape[0]}",
        f"TA = {_array(ta)}",
        f"TC = {_array(tc)}",
        f"TM = {_array(tm)}",
        f"GAMMA = {float(gamma)!r}",
    ]
    src = "\n".join(head) + "\n"
    src += "\n\n# ---- the arm's values of a run" + _ARM_VALUES[parts.kind]
    if parts.kind == "tree":
        if parts.generated:
            src += "\n\n# ---- generated plant dynamics" + _TREE_PLANT_DYNAMICS.format(
                name=tree_dynamics_name(parts.plant)
            )
        else:
            src += "\n\n# ---- tree arm dynamics: ftcarm._rnea's recursive kernels"
            src += _per_lane_dynamics("CRBA and RNEA (ftcarm._rnea)", "tree_mass_and_bias_ws",
                                      "tree_make_workspace", 9)  # fmt: skip
        src += "\n\n# ---- what the controller needs of its arm" + _TREE_NOMINAL_TERMS[ctrl.TERMS]
    else:
        if parts.generated:
            src += "\n\n# ---- generated plant dynamics" + dynamics_source(parts.plant)
        else:
            src += "\n\n# ---- plant dynamics: ftcarm._dynamics' generic kernels"
            src += _per_lane_dynamics("ftcarm._dynamics' generic kernels", "mass_and_bias_ws",
                                      "make_workspace", 6)  # fmt: skip
        if (ctrl.TERMS == "MCG" and parts.generated
                and plant_ops(parts.nominal) <= CONTROLLER_MAX_OPS):  # fmt: skip
            src += "\n\n# ---- generated controller terms" + controller_source(parts.nominal)
        src += "\n\n# ---- what the controller needs of its arm" + _NOMINAL_TERMS[ctrl.TERMS]
    src += "\n\n# ---- faults" + faults_source(parts.faults)
    src += "\n\n# ---- the loop (ftcarm._loop)\n\n\n" + _pieces()
    return src


def plant_ops(st: Structure) -> int:
    """Operation count of the generated plant dynamics (SymPy's ``count_ops``)."""
    return _plant_code(st)[3]


def cache_dir() -> Path:
    env = os.environ.get("FTCARM_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ftcarm"


def kernels_dir() -> Path:
    """Where the generated modules (and Numba's caches of them) live:
    ``$FTCARM_CACHE_DIR/kernels``, or, if that cannot be written, one fixed folder per
    user in the system's temporary folder (said once on stderr), reused by later runs."""
    return _usable_kernels_dir(str(cache_dir() / "kernels"))


def fallback_kernels_dir() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"ftcarm-{uid}" / "kernels"


@functools.lru_cache(maxsize=8)
def _usable_kernels_dir(wanted: str) -> Path:
    for d in (Path(wanted), fallback_kernels_dir()):
        try:
            d.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=d, prefix=".probe-"):
                pass
        except OSError:
            continue
        if d != Path(wanted):
            feedback.note(
                f"cannot write the kernel cache {wanted}; using {d} instead "
                "(set FTCARM_CACHE_DIR to a writable folder)"
            )
        return d
    raise OSError(f"no writable folder for the generated kernels ({wanted}, {d})")


def cache_summary() -> tuple[Path, int, int]:
    """``(folder, generated modules, bytes on disk including Numba's caches)``."""
    d = kernels_dir()
    if not d.is_dir():
        return d, 0, 0
    modules = len(list(d.glob("ftcarm_kernels_*.py"))) + len(list(d.glob("ftcarm_treedyn_*.py")))
    size = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
    return d, modules, size


def clear_cache() -> int:
    """Delete every generated module and its Numba cache; returns the files removed.

    The next run generates and compiles again (a cold start). Processes that have
    a module loaded keep working.
    """
    import shutil

    d = kernels_dir()
    if not d.is_dir():
        return 0
    count = sum(1 for f in d.rglob("*") if f.is_file())
    shutil.rmtree(d, ignore_errors=True)
    return count


def enabled(st: Structure | TreeStructure) -> bool:
    """Whether straight-line code is generated for ``st``: arms of up to MAX_JOINTS joints
    (DH or tree; a tree's structure must carry its constants, not its topology alone)."""
    if isinstance(st, TreeStructure) and st.R is None:
        return False
    return os.environ.get("FTCARM_CODEGEN", "1") != "0" and 1 <= st.n <= MAX_JOINTS


_MODULES: dict[tuple[Parts, bool], types.ModuleType] = {}


def kernels(parts: Parts) -> types.ModuleType:
    """The loop-kernel module written from ``parts`` (generated and cached on first use).

    Its entry points: ``run_chunk`` (runs in lockstep, one per lane; a single run is a
    chunk of one), ``controller_sample`` and ``plant_sample`` (one step from Python).
    """
    key = (parts, parts.generated)  # FTCARM_CODEGEN=0 may change between calls
    mod = _MODULES.get(key)
    if mod is None:
        mod = _load(parts)
        _MODULES[key] = mod
    return mod


def model_structure(arm: Any) -> Structure | TreeStructure:
    """The structure of an arm object: a DH :class:`~ftcarm.arm.Arm` or a tree
    :class:`~ftcarm.tree.ArmModel`."""
    if hasattr(arm, "arrays"):
        a = arm.arrays()
        return tree_structure_of(a.parents, a.R, a.p, a.axes, a.mass, a.com, a.inertia,
                                 a.gravity)  # fmt: skip
    return structure_of(arm.dh, arm.masses, arm.coms, arm.inertias, arm.gvec)


def controller_kernels(arm: Any, component: types.ModuleType) -> types.ModuleType:
    """The module whose ``controller_sample`` runs ``component`` on ``arm`` from Python."""
    st = model_structure(arm)
    return kernels(Parts(st, st, law_module(component), (), "ros2", 1))


def is_cached(fn: Any) -> bool:
    """Whether the compiled function ``fn`` has code: compiled in this process, or in
    Numba's on-disk cache (its index file: a private attribute, hence the guard)."""
    if fn.signatures:
        return True
    try:
        return os.path.exists(fn._cache._cache_file._index_path)
    except AttributeError:  # pragma: no cover - another Numba version
        return False


def module_path(parts: Parts) -> Path:
    """Where the generated module of ``parts`` is (or will be) written."""
    return kernels_dir() / f"ftcarm_kernels_{_key(parts)}.py"


def is_compiled(parts: Parts) -> bool:
    """Whether the module of ``parts`` is generated and its loop (``run_chunk``) compiled,
    in this process or in Numba's cache (:func:`is_cached`). A module not yet generated is
    not generated here (no SymPy): it is not compiled."""
    mod = _MODULES.get((parts, parts.generated))
    if mod is None:
        if not module_path(parts).exists():
            return False
        mod = kernels(parts)  # loads the file; compiles nothing
    return is_cached(mod.run_chunk)


def _key(parts: Parts) -> str:
    """Names the generated file by everything its text and its compiled code depend on:
    the parts, the sources of the modules it is written from or calls into (the loop
    template, this generator, the dynamics, the components), SymPy's version. A warm
    process finds the file without running SymPy, and a changed source never reuses an
    old file (Numba's cache of a function does not notice a change in a callee's module).
    """
    return _key_of(parts, parts.generated)


@functools.lru_cache(maxsize=64)
def _key_of(parts: Parts, generated: bool) -> str:
    """:func:`_key`, computed once per module and process (:func:`is_compiled` asks too)."""
    from importlib.metadata import version

    from . import _dynamics, _loop, _model, _rnea, components

    mods = [sys.modules[__name__], _loop, _dynamics, _rnea, _model,
            importlib.import_module(parts.controller)]  # fmt: skip
    ctrl = mods[-1]
    mods += [sys.modules[ctrl.STEP.__module__], sys.modules[ctrl.WORKSPACE.__module__]]
    mods += [components.fault(k) for k in parts.faults]
    sources = tuple(inspect.getsource(m) for m in mods)
    key = (version("sympy"), repr(parts), generated, *sources)
    return hashlib.sha256(repr(key).encode()).hexdigest()[:20]


def _load(parts: Parts) -> types.ModuleType:
    name = f"ftcarm_kernels_{_key(parts)}"
    if name in sys.modules:
        return sys.modules[name]
    if parts.kind == "tree" and parts.generated:
        tree_dynamics_module(parts.plant)  # the module imports it by name
    path = kernels_dir() / f"{name}.py"
    if not path.exists():  # said beforehand, with its compile (announce_compile)
        path = _write(module_source(parts), path)
    return _exec_module(name, path)


def tree_dynamics_module(st: TreeStructure) -> types.ModuleType:
    """The module of ``st``'s generated dynamics (:func:`tree_dynamics_source`), written
    to the kernel folder on first use and loaded under :func:`tree_dynamics_name`."""
    name = tree_dynamics_name(st)
    if name in sys.modules:
        return sys.modules[name]
    path = kernels_dir() / f"{name}.py"
    if not path.exists():
        path = _write(tree_dynamics_source(st), path)
    return _exec_module(name, path)


def _exec_module(name: str, path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _write(src: str, path: Path) -> Path:
    """Write the generated file; to a temporary name, then renamed, so concurrent
    processes never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)  # again: `clear_cache` may have removed it
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(src)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
