"""A DH arm's generated dynamics through SymPy: :mod:`ftcarm.dynamics.dh`' world-frame
algorithms (``_link_state``, ``_assemble_mass``, ``_bias_from_state``) run once on SymPy
symbols, with the geometry as numbers and every non-zero inertial parameter as a symbol,
printed after common subexpression elimination as one Numba function without loops or
arrays in between: the plant's M(q) and ``h = C(q, dq) dq + G(q)`` of every lane
(:func:`dynamics_source`) and the controller's M, Christoffel C and G
(:func:`controller_source`).

On the paper arm that is about 0.6 k operations instead of 2 k, and, because it is one flat
expression graph, the compiler can schedule it freely: inside the integrator every
evaluation waits on the previous one, so that latency, not the operation count alone, sets
the speed (docs/performance.md). The sines and cosines of the twists are used as the exact
0 or ±1 when they are within 1e-12 of it (``cos(pi/2)`` is 6e-17 in floating point); this
moves results by ~1e-16 relative against the generic kernels.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import sys
from importlib.metadata import version
from typing import Any

import numpy as np

from ftcarm.codegen import structure
from ftcarm.codegen.cache import kernels_dir, write_module
from ftcarm.codegen.structure import CODEGEN_VERSION, INERTIA_IDX, Structure

# The controller's Christoffel C needs SymPy to differentiate M, which grows fast with
# an arm's irregularity: 3 s for the paper arm (plant code 236 operations), 89 s for the
# irregular test arm (1296), where it saves little (6161 operations against ~9300). Arms
# whose generated plant code is larger than this keep the generic controller terms.
CONTROLLER_MAX_OPS = 600
_SNAP = 1e-12


@dataclasses.dataclass(frozen=True)
class Load:
    """What one symbol reads: ``array[index]`` (of a joint angle: ``fn(q[i] + offset)``)."""

    array: str  # q, dq (the state) or mass, com, inertia, gvec (the arm's values)
    index: tuple[int, ...]
    fn: str = ""  # np.cos or np.sin of a joint angle
    offset: float = 0.0  # the joint's DH offset

    def code(self, lanes: bool) -> str:
        """The code of one run, or of lane ``ln`` (lane-major state ``q[i, ln]``, run-major
        arm values ``com[b, i, k]``, ``b`` the lane's run)."""
        idx = [str(i) for i in self.index]
        if lanes:
            idx = [*idx, "ln"] if self.array in ("q", "dq") else ["b", *idx]
        x = f"{self.array}[{', '.join(idx)}]"
        if self.offset != 0.0:
            x = f"({x} + {self.offset!r})"
        return f"{self.fn}({x})" if self.fn else x


@dataclasses.dataclass
class _Sym:
    """Symbolic dynamics of one structure (see :func:`_symbolic`)."""

    loads: list[tuple[Any, Load]]  # (symbol, what it reads)
    consts: list[tuple[Any, float]]  # (symbol, value) of the geometry's numbers
    ct: list[Any]  # cos and sin of each joint angle (plus offset)
    st: list[Any]
    dq: list[Any]
    M: Any  # n x n, without the armature
    h: list[Any]  # C dq + G


@functools.lru_cache(maxsize=8)
def _symbolic(st: Structure) -> _Sym:
    """Symbolic M and h of :mod:`ftcarm.dynamics.dh`' algorithms, run on SymPy symbols."""
    import sympy as sp

    n = st.n
    loads: list[tuple[Any, Load]] = []
    consts: list[tuple[Any, float]] = []

    def const(name: str, x: float) -> Any:
        for v in (0.0, 1.0, -1.0):
            if abs(x - v) < _SNAP:
                return sp.Integer(int(v))
        s = sp.Symbol(name)
        consts.append((s, float(x)))
        return s

    def load(name: str, what: Load) -> Any:
        s = sp.Symbol(name)
        loads.append((s, what))
        return s

    ct, stn, dq = [], [], []
    for i in range(n):
        off = st.dh[i][3]
        ct.append(load(f"ct{i}", Load("q", (i,), "np.cos", off)))
        stn.append(load(f"st{i}", Load("q", (i,), "np.sin", off)))
        dq.append(load(f"dq{i}", Load("dq", (i,))))
    m, com, inertia = [], [], []
    for i in range(n):
        m.append(load(f"m{i}", Load("mass", (i,))) if st.mass[i] else sp.Integer(0))
        com.append([load(f"r{i}_{k}", Load("com", (i, k))) if st.com[i][k] else sp.Integer(0)
                    for k in range(3)])  # fmt: skip
        Ii = sp.zeros(3, 3)
        for flag, (a, b) in zip(st.inertia[i], INERTIA_IDX, strict=True):
            if flag:
                s = load(f"I{i}_{a}{b}", Load("inertia", (i, a, b)))
                Ii[a, b] = s
                Ii[b, a] = s
        inertia.append(Ii)
    g = [load(f"g{k}", Load("gvec", (k,))) if st.gravity[k] else sp.Integer(0) for k in range(3)]

    # Forward kinematics (dh.frames): T_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha),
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

    # Mass matrix (dh._assemble_mass), without the armature.
    Mm = sp.zeros(n, n)
    for i in range(n):
        for a in range(i + 1):
            Jva = z[a].cross(cw[i] - o[a])
            Iza = Iw[i] * z[a]
            for b in range(a, i + 1):
                Jvb = z[b].cross(cw[i] - o[b])
                Mm[a, b] += m[i] * Jva.dot(Jvb) + z[b].dot(Iza)

    # Bias forces (dh._bias_from_state): outward recursion at zero ddq, then sums.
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


def _straight_line(sym: _Sym, outputs: list[Any]) -> tuple[list[tuple[str, Load]], list[str],
                                                           list[str], int]:  # fmt: skip
    """CSE of ``outputs``: (loads used, body lines, printed outputs, operation count)."""
    import sympy as sp

    temps, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    pr = _printer()
    used = set().union(*(e.free_symbols for _, e in temps), *(e.free_symbols for e in reduced))
    body = [f"{s} = {v!r}" for s, v in sym.consts if s in used]
    load_lines = [(str(s), what) for s, what in sym.loads if s in used]
    body += [f"{t} = {pr.doprint(e)}" for t, e in temps]
    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    return load_lines, body, [pr.doprint(e) for e in reduced], ops


def _mass_assignments(n: int, outs: list[str], lanes: bool) -> list[str]:
    """Lines that store M from its printed upper triangle (``outs``' first entries), with
    the armature on the diagonal: ``M[a, b]`` of one run, or ``M[a, b, ln]`` of lane ``ln``
    (run ``b``'s armature)."""
    ln = ", ln" if lanes else ""
    lines = []
    k = 0
    for a in range(n):
        for c in range(a, n):
            if a == c:
                arm = f"armature[b, {a}]" if lanes else f"armature[{a}]"
                lines.append(f"M[{a}, {a}{ln}] = {outs[k]} + {arm}")
            else:
                lines.append(f"M[{a}, {c}{ln}] = {outs[k]}")
                lines.append(f"M[{c}, {a}{ln}] = M[{a}, {c}{ln}]")
            k += 1
    return lines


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
    ``dh.coriolis_matrix``), with dM/dq_k by the chain rule through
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
    assign = _mass_assignments(n, outs, lanes=False)
    k = n * (n + 1) // 2
    for i in range(n):
        for j in range(n):
            assign.append(f"C[{i}, {j}] = {outs[k]}")
            k += 1
    assign += [f"G[{j}] = {outs[k + j]}" for j in range(n)]
    doc = f"Generated by ftcarm.codegen (version {CODEGEN_VERSION}), {ops} operations."
    lines = [f"{s} = {what.code(lanes=False)}" for s, what in load_lines] + body + assign
    return (
        "\n\n@njit(cache=True, _nrt=False)\n"
        "def controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws):\n"
        f'    """M(q), the Christoffel C(q, dq) and G(q). {doc}"""\n    '
        + "\n    ".join(lines)
        + "\n"
    )


@functools.lru_cache(maxsize=8)
def _plant_code(st: Structure) -> tuple[list[tuple[str, Load]], list[str], list[str], int]:
    """:func:`_straight_line` of the plant's M (upper triangle) and h, once per structure
    (and kept on disk: :func:`_stored`)."""
    loads, body, outs, ops = _stored("plant-dynamics", st, lambda: _plant_code_json(st))
    return [(s, Load(a, tuple(i), f, o)) for s, (a, i, f, o) in loads], body, outs, ops


def _plant_code_json(st: Structure) -> list[Any]:
    """:func:`_plant_code`'s value as JSON data (each :class:`Load` a list of its fields)."""
    n = st.n
    sym = _symbolic(st)
    upper = [sym.M[a, b] for a in range(n) for b in range(a, n)]
    loads, body, outs, ops = _straight_line(sym, upper + list(sym.h))
    return [[[s, [w.array, list(w.index), w.fn, w.offset]] for s, w in loads], body, outs, ops]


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
    write_module(json.dumps(value), path)
    return value


def _structure_key(kind: str, st: Structure) -> str:
    key = (kind, version("sympy"), CODEGEN_VERSION, repr(st), _own_source_hash())
    return hashlib.sha256(repr(key).encode()).hexdigest()[:20]


@functools.lru_cache(maxsize=1)
def _own_source_hash() -> str:
    """This generator's source and that of the structures it reads."""
    text = inspect.getsource(sys.modules[__name__]) + inspect.getsource(structure)
    return hashlib.sha256(text.encode()).hexdigest()


def dynamics_source(st: Structure) -> str:
    """Python source of the generated ``plant_dynamics``: M(q) and ``h = C(q, dq) dq + G(q)``
    of every lane, one straight-line body inside a loop over the lanes."""
    n = st.n
    load_lines, body, outs, ops = _plant_code(st)
    outs_h = outs[n * (n + 1) // 2 :]
    assign = _mass_assignments(n, outs, lanes=True)
    assign += [f"h[{j}, ln] = {e}" for j, e in enumerate(outs_h)]
    doc = f"Generated by ftcarm.codegen (version {CODEGEN_VERSION}), {ops} operations."
    # One loop over lanes around the same straight-line code. (Tried and dropped, each
    # slower, 74 against 56 ns per lane and evaluation: the sines and cosines in a loop of
    # their own; inputs gathered into one packed array and outputs scattered from another.
    # Numba's loop did not vectorize either way.)
    lines = [f"{s} = {what.code(lanes=True)}" for s, what in load_lines] + body + assign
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


def plant_ops(st: Structure) -> int:
    """Operation count of the generated plant dynamics (SymPy's ``count_ops``)."""
    return _plant_code(st)[3]
