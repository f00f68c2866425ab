"""Generated plant dynamics of tree arms (ftcarm.codegen's emitter) against the generic
recursive kernels (ftcarm.dynamics.rnea), Pinocchio, their lane twin and in the closed loop.

The emitter unrolls CRBA and RNEA over one tree with the exact 0s and ±1s of its
placements and axes baked in (:class:`ftcarm.codegen.TreeStructure`), so its M and h
are ``rnea.mass_and_bias_ws``'s up to rounding: checked to 1e-12 relative on the
built-in UR5 and Panda (chains of 6 and 7 joints) and on random trees of 1, 3 and 5
joints (general axes and rotations, a branch, two roots not in depth-first order), two
with unit-basis axes and identity placements so that the specialised rotations run too.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ftcarm import codegen
from ftcarm.config.scenario import load_scenario
from ftcarm.dynamics import rnea
from ftcarm.model.kernel_data import stack_arms
from ftcarm.model.loader import builtin_arm_model
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import arm_tuple
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS
from tests.test_tree import random_tree, states

pytest.importorskip("pinocchio")
from ftcarm.oracles.pinocchio_tree import pinocchio_tree

REL = 1e-12
PIN = 1e-9


def module(st: codegen.TreeStructure, lanes: int = 1, faults: tuple[str, ...] = ()):
    """The kernel module of a tree structure (pd_g, fault kinds ``faults``) with ``lanes``
    lanes."""
    parts = codegen.Parts(st, st, "ftcarm.components.controllers.pd_g", faults, "rosw2", lanes)
    return codegen.kernels(parts)


def plant_terms(mod, model: ArmModel, q, dq):
    """M and h of one state through the module's lane-major plant_dynamics (one lane)."""
    n = model.n
    M, h = np.empty((n, n, 1)), np.empty((n, 1))
    mod.plant_dynamics(stack_arms([arm_tuple(model)]), np.zeros(1, dtype=np.int64),
                       q[:, None].copy(), dq[:, None].copy(), M, h,
                       mod.make_dynamics_workspace())  # fmt: skip
    return M[:, :, 0], h[:, 0]


def generic_terms(model: ArmModel, q, dq):
    a = model.arrays()
    n = model.n
    M, h = np.empty((n, n)), np.empty(n)
    rnea.mass_and_bias_ws(a.parents, a.R, a.p, a.axes, a.mass, a.com, a.inertia, a.armature,
                           a.gravity, q, dq, M, h, rnea.make_workspace(n))  # fmt: skip
    return M, h


def basis_tree(n: int, seed: int) -> ArmModel:
    """A random tree whose every other joint turns about a signed unit basis vector from
    an identity placement: the emitter's specialised rotations."""
    model = random_tree(n, seed)
    rng = np.random.default_rng(seed + 99)
    joints = []
    for i, j in enumerate(model.joints):
        if i % 2 == 0:
            axis = [0.0, 0.0, 0.0]
            axis[int(rng.integers(3))] = float(rng.choice([-1.0, 1.0]))
            eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
            j = dataclasses.replace(j, axis=tuple(axis), rotation=eye,
                                    com=(0.0, j.com[1], 0.0))  # fmt: skip
        joints.append(j)
    return dataclasses.replace(model, joints=tuple(joints), gravity_vector=(0.0, 0.0, -9.81))


MODELS = {
    "ur5": lambda: builtin_arm_model("ur5"),
    "panda": lambda: builtin_arm_model("panda"),
    # Each structure is two generated modules and a compile of its own (5 s at 1 joint,
    # 11 s at 3, 19 s at 5, 31 s at 8 with every inertia entry non-zero), so three trees
    # stand for all of them beside the chains UR5 and Panda: 5 joints on two roots, not in
    # depth-first order (parents -1, -1, 0, 1, 2), general axes and placements; one joint
    # of a unit axis; 3 joints, a branch (parents -1, 0, 0), the first and last of a unit
    # axis from an identity placement. The emitter writes one joint at a time whatever the
    # count, so more joints add no case (it was also run at 2, 3 in a chain, 6 and 8).
    # ftcarm.dynamics.rnea itself is held to Pinocchio for every n = 1..8 in tests/test_tree.py.
    "random5": lambda: random_tree(5, seed=105),
    **{f"basis{n}": (lambda n=n: basis_tree(n, seed=200 + n)) for n in (1, 3)},
}  # fmt: skip


@pytest.fixture(scope="module", params=list(MODELS))
def model(request: pytest.FixtureRequest) -> ArmModel:
    return MODELS[request.param]()


def test_generated_tree_dynamics_match_rnea_and_pinocchio(model: ArmModel) -> None:
    st = codegen.model_structure(model)
    assert codegen.Parts(st, st, "ftcarm.components.controllers.pd_g", (), "rosw2", 1).generated
    mod = module(st)
    assert "generated plant dynamics" in Path(mod.__file__).read_text()
    pin = pinocchio_tree(model)
    err_rnea = err_pin = 0.0
    for q, dq, _v, _a in states(model.n, seed=5, count=20):
        M, h = plant_terms(mod, model, q, dq)
        M0, h0 = generic_terms(model, q, dq)
        scale = max(1.0, np.abs(M0).max(), np.abs(h0).max())
        err_rnea = max(err_rnea, np.abs(M - M0).max() / scale, np.abs(h - h0).max() / scale)
        Mp = pin.mass_matrix(q)  # the armature included
        err_pin = max(err_pin, np.abs(M - Mp).max() / scale,
                      np.abs(h - pin.bias_forces(q, dq)).max() / scale)  # fmt: skip
    assert err_rnea < REL
    assert err_pin < PIN


def test_tree_lane_twin_is_bit_identical() -> None:
    """The 3-lane module's tree dynamics compute each lane exactly as the one-lane
    module's, each lane reading its own run's row (the lanes in reverse). The modules of
    tests/test_tree_loop.py's panda runs (friction and efficiency; its lanes test runs 3
    lanes): no module of their own to generate and compile."""
    model = builtin_arm_model("panda")
    L, n = 3, model.n
    st = codegen.model_structure(model)
    mod = module(st, L, FAULT_KINDS)
    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-2, 2, (n, L)), rng.normal(size=(n, L))
    scaled = [dataclasses.replace(model, joints=tuple(
        dataclasses.replace(j, mass=j.mass * (1 + 0.1 * k)) for j in model.joints))
        for k in range(L)]  # fmt: skip
    assert all(codegen.model_structure(m) == st for m in scaled)
    runs = np.arange(L)[::-1].copy()
    ML, hL = np.empty((n, n, L)), np.empty((n, L))
    mod.plant_dynamics(stack_arms([arm_tuple(m) for m in scaled]), runs, q, dq, ML, hL,
                       mod.make_dynamics_workspace())  # fmt: skip
    one = module(st, 1, FAULT_KINDS)
    for ln in range(L):
        M, h = plant_terms(one, scaled[runs[ln]], q[:, ln].copy(), dq[:, ln].copy())
        np.testing.assert_array_equal(ML[:, :, ln], M)
        np.testing.assert_array_equal(hL[:, ln], h)


def test_constants_are_baked_in_values_are_not() -> None:
    """UR5's unit axes, its placements' exact 0s and 1s and its zero centre-of-mass
    components are not even loaded; the rest is read at run time, so mass_scale keeps
    the structure. A payload's second row (non-zero where the first is zero) widens it."""
    model = builtin_arm_model("ur5")
    st = codegen.model_structure(model)
    src = codegen.tree_dynamics_source(st)
    assert "axes[b" not in src and "R[b, 0," not in src and "com[b, 0, 0]" not in src
    assert "R[b, 1, 0, 0]" in src  # 4.9e-12, not snapped to 0
    assert "mass[b, 1]" in src and "inertia[b, 1, 0, 0]" in src and "p[b, 1, 1]" in src
    assert "p[b, 0, 2]" not in src  # the base joint's offset moves nothing
    a = arm_tuple(model)
    scaled = stack_arms([(*a[:4], 2 * a[4], a[5], 2 * a[6], *a[7:])])
    assert codegen.arm_structure(scaled) == st
    loaded = list(a)
    loaded[5] = a[5].copy()
    loaded[5][5] = (0.01, 0.02, 0.1)
    both = codegen.arm_structure(stack_arms([a, tuple(loaded)]))
    assert both.com[5] == (True, True, True) and st.com[5] == (False, False, False)
    assert both.parents == st.parents and both.R == st.R


def test_generic_path_remains() -> None:
    """A structure of the topology alone, or FTCARM_CODEGEN=0, runs ftcarm.dynamics.rnea."""
    st = codegen.model_structure(builtin_arm_model("ur5"))
    topo = codegen.TreeStructure(st.parents)
    assert not codegen.Parts(
        topo, topo, "ftcarm.components.controllers.pd_g", (), "rosw2", 1
    ).generated
    src = codegen.module_source(codegen.Parts(topo, topo, "ftcarm.components.controllers.pd_g", (),
                                                "rosw2", 1))  # fmt: skip
    assert "tree_mass_and_bias_ws(" in src and "generated plant dynamics" not in src


def _short(name: str, duration: float):
    """The scenario over ``duration``, its fault onsets (10 s, 20 s) at a tenth."""
    sc = load_scenario(name)
    faults = tuple(dataclasses.replace(f, onset=f.onset / 10) for f in sc.faults)
    # a fault after the shortened end never acts (no file's: not Scenario.replace)
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration=duration),
                               faults=faults)  # fmt: skip


def test_ur5_closed_loop_agrees_with_the_generic_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    """ur5-faults over 2.5 s (faults from 1 s and 2 s): the generated and the generic tree
    dynamics agree to rounding. One controller: the plant dynamics do not depend on it, and
    each is two more kernel modules to compile (~17 s each)."""
    sc = _short("ur5-faults", 2.5)
    runs = {c: simulate(sc, c) for c in ("pd_g",)}
    monkeypatch.setenv("FTCARM_CODEGEN", "0")
    for c, run in runs.items():
        generic = simulate(sc, c)
        assert run.success and generic.success
        assert np.abs(generic.q - run.q).max() < 1e-9, c
        assert np.abs(generic.tau - run.tau).max() < 1e-6, c
