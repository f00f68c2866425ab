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
named by a hash of its own text, lives in the user's cache directory
(``FTCARM_CACHE_DIR``, else ``$XDG_CACHE_HOME/ftcarm`` or ``~/.cache/ftcarm``) and
Numba caches it there like any module. ``FTCARM_CODEGEN=0`` selects the generic
kernels instead (tests compare the two).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import types
from pathlib import Path
from typing import Any

import numpy as np

CODEGEN_VERSION = 1
# Above this many joints the symbolic expressions grow past what is worth generating
# (SymPy time grows quickly); the generic kernels serve such arms.
MAX_JOINTS = 8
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


# ---------------------------------------------------------------- symbolic dynamics


def _symbolic(st: Structure) -> tuple[list[tuple[str, str]], list[Any], list[Any], list[Any]]:
    """Symbolic M (upper triangle) and h of :mod:`ftcarm._dynamics`' algorithms.

    Returns ``(inputs, constants, outputs_M, outputs_h)``: ``inputs`` pairs each
    symbol's name with the expression that loads it in the generated code.
    """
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
    upper = [Mm[a, b] for a in range(n) for b in range(a, n)]
    return loads, consts, upper, h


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


def dynamics_source(st: Structure) -> str:
    """Python source of the generated ``mass_and_bias_ws`` and ``lane_mass_and_bias``."""
    import sympy as sp

    n = st.n
    loads, consts, upper, h = _symbolic(st)
    temps, reduced = sp.cse(upper + h, symbols=sp.numbered_symbols("x"), optimizations="basic")
    pr = _printer()
    used = set().union(*(e.free_symbols for _, e in temps), *(e.free_symbols for e in reduced))
    body = [f"{s} = {v!r}" for s, v in consts if s in used]
    load_lines = [(str(s), code) for s, code in loads if s in used]
    body += [f"{t} = {pr.doprint(e)}" for t, e in temps]
    outs_M, outs_h = reduced[: len(upper)], reduced[len(upper) :]
    assign = []
    k = 0
    for a in range(n):
        for b in range(a, n):
            e = pr.doprint(outs_M[k])
            if a == b:
                assign.append(f"M[{a}, {a}{{L}}] = {e} + armature[{a}{{L}}]")
            else:
                assign.append(f"M[{a}, {b}{{L}}] = {e}")
                assign.append(f"M[{b}, {a}{{L}}] = M[{a}, {b}{{L}}]")
            k += 1
    assign += [f"h[{j}{{L}}] = {pr.doprint(e)}" for j, e in enumerate(outs_h)]

    def lane(code: str) -> str:  # q[0] -> q[0, ln], com[1, 2] -> com[1, 2, ln]
        return code.replace("]", ", ln]")

    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    doc = f"Generated by ftcarm._codegen (version {CODEGEN_VERSION}), {ops} operations."
    one = [f"{s} = {code}" for s, code in load_lines] + body
    one += [a.format(L="") for a in assign]
    many = [f"{s} = {lane(code)}" for s, code in load_lines] + body
    many += [a.format(L=", ln") for a in assign]
    ind1, ind2 = "\n    ", "\n        "
    return (
        "\n\n@njit(cache=True, inline='always')\n"
        "def mass_and_bias_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, h, ws):\n"
        f'    """M(q) and h = C(q, dq) dq + G(q). {doc}"""'
        + ind1 + ind1.join(one) + "\n"
        "\n\n@njit(cache=True)\n"
        "def lane_mass_and_bias(plant, q, dq, M, h, ws):\n"
        f'    """The lane-major twin of mass_and_bias_ws. {doc}"""\n'
        "    dh, mass, com, inertia, armature, gvec = plant\n"
        "    for ln in range(q.shape[1]):"
        + ind2 + ind2.join(many) + "\n"
    )  # fmt: skip


# ---------------------------------------------------------------- the module


def _template() -> str:
    from . import _lanes, _loop

    def lines(mod: types.ModuleType) -> str:
        return "\n".join(
            line.replace("from ._dynamics import", "from ftcarm._dynamics import")
            for line in inspect.getsource(mod).splitlines()
            if not line.startswith(("from ._loop import", "from __future__"))
        )

    return lines(_loop) + "\n\n# ---- ftcarm._lanes\n" + lines(_lanes)


def module_source(st: Structure) -> str:
    """The whole generated module: the loop kernels with the generated dynamics."""
    head = f'"""ftcarm kernels for a {st.n}-joint arm, generated by ftcarm._codegen."""\n'
    return head + _template() + "\n\n# ---- generated dynamics\n" + dynamics_source(st)


def cache_dir() -> Path:
    env = os.environ.get("FTCARM_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ftcarm"


def enabled(st: Structure) -> bool:
    return os.environ.get("FTCARM_CODEGEN", "1") != "0" and 1 <= st.n <= MAX_JOINTS


_MODULES: dict[Structure, types.ModuleType] = {}


def kernels(st: Structure) -> types.ModuleType:
    """The loop-kernel module for arms of structure ``st`` (generic kernels if disabled).

    The module has the names of :mod:`ftcarm._loop` and :mod:`ftcarm._lanes`
    (``run_loop``, ``run_batch``, ``run_batch_lanes``, ...).
    """
    if not enabled(st):
        return _generic()
    mod = _MODULES.get(st)
    if mod is None:
        mod = _load(st)
        _MODULES[st] = mod
    return mod


def _generic() -> types.ModuleType:
    from . import _lanes, _loop

    mod = types.ModuleType("ftcarm._generic_kernels")
    mod.__dict__.update(vars(_lanes))
    mod.__dict__.update(vars(_loop))
    return mod


def _load(st: Structure) -> types.ModuleType:
    src = module_source(st)
    key = hashlib.sha256(src.encode()).hexdigest()[:16]
    name = f"ftcarm_kernels_{key}"
    if name in sys.modules:
        return sys.modules[name]
    path = _write(src, f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _write(src: str, fname: str) -> Path:
    """The generated file in the cache directory (a fresh temporary one if that is not writable).

    Written to a temporary name and renamed, so concurrent processes never see half a file.
    """
    for d in (cache_dir() / "kernels", Path(tempfile.mkdtemp(prefix="ftcarm-kernels-"))):
        path = d / fname
        try:
            if path.exists() and path.read_text() == src:
                return path
            d.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
            with os.fdopen(fd, "w") as fh:
                fh.write(src)
            os.replace(tmp, path)
            return path
        except OSError:
            continue
    raise OSError(f"cannot write generated kernels {fname}")
