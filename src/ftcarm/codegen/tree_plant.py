"""A tree arm's generated plant dynamics, without SymPy: :mod:`ftcarm.dynamics.rnea`'s CRBA and RNEA
run once on the values of an expression :class:`~ftcarm.codegen.graph.Graph` that fold the
structure's exact constants, unrolled over the tree, and printed as straight-line code
(:func:`tree_dynamics_source`). The controllers' nominal terms of a tree arm stay
:mod:`ftcarm.dynamics.rnea`'s recursive kernels.
"""

from __future__ import annotations

import hashlib
from typing import Any

from ftcarm.codegen.emit import python_code
from ftcarm.codegen.graph import Graph, Val
from ftcarm.codegen.structure import CODEGEN_VERSION, INERTIA_IDX, TreeStructure
from ftcarm.model.kernel_data import TreeArmArrays


def tree_plant_code(st: TreeStructure) -> tuple[list[str], int]:
    """M(q) (CRBA) and ``h = C(q, dq) dq + G(q)`` (RNEA at ddq = 0) of one lane as the
    lines of straight-line code: :mod:`ftcarm.dynamics.rnea`'s ``mass_and_bias_ws``, unrolled over
    the bodies of ``st``'s tree with every spatial quantity a scalar local."""
    n = st.n
    par = st.parents
    e = Graph()

    def none(k: int) -> tuple[None, ...]:
        return (None,) * k

    axes_p = st.axes or (none(3),) * n
    R_p = st.R or (none(9),) * n
    p_nz = st.p or ((True,) * 3,) * n
    m_nz = st.mass or (True,) * n
    c_nz = st.com or ((True,) * 3,) * n
    i_nz = st.inertia or ((True,) * 6,) * n
    g_nz = st.gravity or (True,) * 3

    def value(known: float | None, code: str) -> Val:
        return e.load(code) if known is None else known

    def flagged(flag: bool, code: str) -> Val:
        return e.load(code) if flag else 0.0

    axis = [[value(axes_p[i][k], f"axes[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    p = [[flagged(p_nz[i][k], f"p[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    mass = [flagged(m_nz[i], f"mass[b, {i}]") for i in range(n)]
    com = [[flagged(c_nz[i][k], f"com[b, {i}, {k}]") for k in range(3)] for i in range(n)]
    grav = [flagged(g_nz[k], f"gravity[b, {k}]") for k in range(3)]
    inertia = []
    for i in range(n):
        I = [[0.0] * 3 for _ in range(3)]
        for flag, (a, c) in zip(i_nz[i], INERTIA_IDX, strict=True):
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
            rot: list[list[Val]] = [[0.0] * 3 for _ in range(3)]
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

    def to_child(i: int, w: Any, u: Any) -> tuple[list[Val], list[Val]]:
        x = e.cross(w, p[i])
        u = [e.add(u[k], x[k]) for k in range(3)]
        Ei = E[i]
        return ([e.dot([Ei[0][k], Ei[1][k], Ei[2][k]], w) for k in range(3)],
                [e.dot([Ei[0][k], Ei[1][k], Ei[2][k]], u) for k in range(3)])  # fmt: skip

    def to_parent(i: int, nv: Any, f: Any) -> tuple[list[Val], list[Val]]:
        Ei = E[i]
        g = [e.dot(Ei[a], f) for a in range(3)]
        x = e.cross(p[i], g)
        return [e.add(e.dot(Ei[a], nv), x[a]) for a in range(3)], g

    def inertia_times(i: int, w: Any, u: Any) -> tuple[list[Val], list[Val]]:
        a = e.cross(hb[i], u)
        b = e.cross(hb[i], w)
        return ([e.add(e.dot(Io[i][k], w), a[k]) for k in range(3)],
                [e.sub(e.mul(mass[i], u[k]), b[k]) for k in range(3)])  # fmt: skip

    # CRBA (_crba): composite inertias leaves to base, M along each path to the base
    cI = [[row[:] for row in Io[i]] for i in range(n)]
    ch = [hb[i][:] for i in range(n)]
    cm = mass[:]
    M: dict[tuple[int, int], Val] = {}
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
    tau: list[Val] = [0.0] * n
    for i in range(n - 1, -1, -1):
        nv, f = F[i]
        tau[i] = e.dot(axis[i], nv)
        k = par[i]
        if k >= 0:
            n2, f2 = to_parent(i, nv, f)
            F[k] = ([e.add(F[k][0][a], n2[a]) for a in range(3)],
                    [e.add(F[k][1][a], f2[a]) for a in range(3)])  # fmt: skip

    lower = [(i, j) for i in range(n) for j in range(i + 1)]
    lines, exprs, ops = python_code(e, [M.get(ij, 0.0) for ij in lower] + tau)
    for (i, j), x in zip(lower, exprs, strict=False):
        if i == j:  # the armature on the diagonal
            lines.append(f"M[{i}, {i}, ln] = {x} + armature[b, {i}]")
        else:  # the lower triangle mirrored
            lines += [f"M[{i}, {j}, ln] = {x}", f"M[{j}, {i}, ln] = M[{i}, {j}, ln]"]
    lines += [f"h[{i}, ln] = {x}" for i, x in enumerate(exprs[len(lower) :])]
    return lines, ops


def tree_dynamics_name(st: TreeStructure) -> str:
    """The module name of ``st``'s generated plant dynamics (:func:`tree_dynamics_module`).

    Numba's on-disk cache of ``lane_dynamics`` records its argument types by their
    modules' names (the arm's :class:`~ftcarm.model.kernel_data.TreeArmArrays`): the name holds that
    type's full name, so that an ftcarm whose modules moved does not read a cache that
    names a module it no longer has (a ModuleNotFoundError while unpickling)."""
    arm_type = f"{TreeArmArrays.__module__}.{TreeArmArrays.__qualname__}"
    key = repr((CODEGEN_VERSION, arm_type, st))
    return "ftcarm_treedyn_" + hashlib.sha256(key.encode()).hexdigest()[:20]


def tree_dynamics_source(st: TreeStructure) -> str:
    """Python source of the module holding a tree arm's generated dynamics, ``lane_dynamics``
    (one lane ``ln`` of run ``b``: M(q) into ``M[:, :, ln]``, C(q, dq) dq + G(q) into
    ``h[:, ln]``), from :func:`tree_plant_code`'s straight-line code. Topology and the exact
    constants of ``st`` are baked in; every other value is read from the arm's arrays at
    run b's row.

    A module of its own, compiled once per arm structure: every kernel module of the arm
    (one per controller law, faults and lane count) calls it, where embedding it had each
    of them compile its ~800 (UR5) to ~2200 (Panda) statements again, which took a cold
    ``ftcarm run panda-faults`` past 30 s. Not inlined into its callers for the same
    reason; ``_nrt=False``: it allocates nothing."""
    lines, ops = tree_plant_code(st)
    doc = f"Generated by ftcarm.codegen (version {CODEGEN_VERSION}), {ops} operations."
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


def tree_plant_ops(st: TreeStructure) -> int:
    """Arithmetic operations of a tree arm's generated plant dynamics."""
    return tree_plant_code(st)[1]
