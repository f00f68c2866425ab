"""The fixed pieces of a kernel module's text that connect the loop template to an arm: its
plant dynamics when they are not generated straight-line code (the generic or recursive
kernels, lane by lane), the arm's values of a run, and what the controller needs of its arm
(:data:`NOMINAL_TERMS` of a DH arm, :data:`TREE_NOMINAL_TERMS` of a tree arm, by the
controller's ``TERMS``). :mod:`ftcarm.codegen.assemble` picks them by the run's parts.
"""

from __future__ import annotations

TREE_PLANT_DYNAMICS = """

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


PER_LANE_DYNAMICS = """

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
recursive ones: ``kernel`` takes the arm's arrays as :data:`ARM_VALUES` gives them)."""


def per_lane_dynamics(what: str, kernel: str, workspace: str, n_values: int) -> str:
    """:data:`PER_LANE_DYNAMICS` for ``kernel`` taking the ``n_values`` arrays of
    :data:`ARM_VALUES` (spelled out: Numba does not inline a call with ``*args``)."""
    values = ", ".join(f"a[{i}]" for i in range(n_values))
    return PER_LANE_DYNAMICS.format(what=what, kernel=kernel, workspace=workspace, values=values)


ARM_VALUES = {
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

TREE_NOMINAL_TERMS = {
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

NOMINAL_TERMS = {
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
