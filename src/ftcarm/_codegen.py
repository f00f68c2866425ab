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
"""

from __future__ import annotations

import dataclasses
import functools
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
        "\n\n@njit(cache=True)\n"
        "def controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws):\n"
        f'    """M(q), the Christoffel C(q, dq) and G(q). {doc}"""\n    '
        + "\n    ".join(lines)
        + "\n"
    )


@functools.lru_cache(maxsize=8)
def _plant_code(st: Structure) -> tuple[list[tuple[str, str]], list[str], list[str], int]:
    """:func:`_straight_line` of the plant's M (upper triangle) and h, once per structure."""
    n = st.n
    sym = _symbolic(st)
    upper = [sym.M[a, b] for a in range(n) for b in range(a, n)]
    return _straight_line(sym, upper + list(sym.h))


def dynamics_source(st: Structure) -> str:
    """Python source of the generated ``mass_and_bias_ws`` and ``lane_mass_and_bias``."""
    n = st.n
    load_lines, body, outs, ops = _plant_code(st)
    outs_h = outs[n * (n + 1) // 2 :]
    assign = _mass_assignments(n, outs).splitlines()
    assign += [f"h[{j}{{L}}] = {e}" for j, e in enumerate(outs_h)]

    def lane(code: str) -> str:  # q[0] -> q[0, ln], com[1, 2] -> com[1, 2, ln]
        return code.replace("]", ", ln]")

    doc = f"Generated by ftcarm._codegen (version {CODEGEN_VERSION}), {ops} operations."
    one = [f"{s} = {code}" for s, code in load_lines] + body
    one += [a.format(L="") for a in assign]
    # Lanes: one loop over lanes around the same straight-line code. (Tried and
    # dropped, each slower, 74 against 56 ns per lane and evaluation: the sines and
    # cosines in a loop of their own; inputs gathered into one packed array and outputs
    # scattered from another. Numba's loop did not vectorize either way.)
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
        "    for ln in range(q.shape[1]):" + ind2 + ind2.join(many) + "\n"
    )  # fmt: skip


# ---------------------------------------------------------------- the module


def _template() -> str:
    from . import _lanes, _loop

    def lines(mod: types.ModuleType) -> str:
        out, skipping = [], False
        for line in inspect.getsource(mod).splitlines():
            # _lanes' import of _loop's names (one line or parenthesized) is dropped: the
            # generated module defines them itself.
            if line.startswith(("from ._loop import", "from __future__")):
                skipping = line.rstrip().endswith("(")
                continue
            if skipping:
                skipping = not line.startswith(")")
                continue
            out.append(line.replace("from ._dynamics import", "from ftcarm._dynamics import"))
        return "\n".join(out)

    return lines(_loop) + "\n\n# ---- ftcarm._lanes\n" + lines(_lanes)


def plant_ops(st: Structure) -> int:
    """Operation count of the generated plant dynamics (SymPy's ``count_ops``)."""
    return _plant_code(st)[3]


def module_source(plant: Structure, nominal: Structure) -> str:
    """The whole generated module: the loop kernels with the generated dynamics of the
    plant and, unless the arm is too irregular (:data:`CONTROLLER_MAX_OPS`), the
    generated controller terms of the nominal arm."""
    head = f'"""ftcarm kernels for a {plant.n}-joint arm, generated by ftcarm._codegen."""\n'
    src = head + _template() + "\n\n# ---- generated plant dynamics\n" + dynamics_source(plant)
    if plant_ops(nominal) <= CONTROLLER_MAX_OPS:
        src += "\n\n# ---- generated controller terms\n" + controller_source(nominal)
    else:
        src += "\n\n# ---- controller terms: the generic ftcarm._dynamics.controller_terms_ws\n"
    return src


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
    modules = len(list(d.glob("ftcarm_kernels_*.py")))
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


def enabled(st: Structure) -> bool:
    return os.environ.get("FTCARM_CODEGEN", "1") != "0" and 1 <= st.n <= MAX_JOINTS


_MODULES: dict[tuple[Structure, Structure], types.ModuleType] = {}


def kernels(plant: Structure, nominal: Structure | None = None) -> types.ModuleType:
    """The loop-kernel module for a plant of structure ``plant`` controlled with a nominal
    arm of structure ``nominal`` (default: the same); the generic kernels if disabled.

    The module has the names of :mod:`ftcarm._loop` and :mod:`ftcarm._lanes`
    (``run_loop``, ``run_batch``, ``run_batch_lanes``, ...).
    """
    nominal = plant if nominal is None else nominal
    if not (enabled(plant) and enabled(nominal) and plant.n == nominal.n):
        return _generic()
    key = (plant, nominal)
    mod = _MODULES.get(key)
    if mod is None:
        mod = _load(plant, nominal)
        _MODULES[key] = mod
    return mod


_ANNOUNCED: set[int] = set()


def announce_compile(mod: types.ModuleType, name: str) -> None:
    """Say on stderr that ``mod.name`` is about to be compiled, when Numba has no cache of
    it: the first run for an arm is otherwise silent for ~15 s."""
    fn = getattr(mod, name)
    if id(fn) in _ANNOUNCED or fn.signatures:
        return
    _ANNOUNCED.add(id(fn))
    try:  # Numba's on-disk cache index of the function (a private attribute, hence the guard)
        if os.path.exists(fn._cache._cache_file._index_path):
            return
    except AttributeError:  # pragma: no cover - another Numba version
        pass
    feedback.note(f"compiling {name} for this arm (first run; ~15 s, cached afterwards)")


@functools.cache
def _generic() -> types.ModuleType:
    from . import _lanes, _loop

    mod = types.ModuleType("ftcarm._generic_kernels")
    for src in (_lanes, _loop):
        mod.__dict__.update((k, v) for k, v in vars(src).items() if not k.startswith("__"))
    return mod


def _key(plant: Structure, nominal: Structure) -> str:
    """Names the generated file by everything its text depends on (the structures, the
    loop templates, this generator's own source, SymPy's version), so a warm process
    finds it without running SymPy and a changed generator never reuses an old file.

    ``ftcarm._dynamics``' source is in the key too: the generated module calls into it,
    and Numba's cache of a function does not notice a change in a callee's module.
    """
    from importlib.metadata import version

    from . import _dynamics

    sources = (_template(), inspect.getsource(sys.modules[__name__]), inspect.getsource(_dynamics))
    parts = (version("sympy"), repr(plant), repr(nominal), *sources)
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:20]


def _load(plant: Structure, nominal: Structure) -> types.ModuleType:
    name = f"ftcarm_kernels_{_key(plant, nominal)}"
    if name in sys.modules:
        return sys.modules[name]
    path = kernels_dir() / f"{name}.py"
    if not path.exists():
        feedback.note(
            f"first run for this {plant.n}-joint arm structure: generating its kernels "
            f"(~5 s; kept in {path.parent})"
        )
        path = _write(module_source(plant, nominal), path)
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
