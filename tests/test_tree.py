"""The tree kernels (ftcarm.dynamics.rnea via ftcarm.model.tree.ArmModel) against Pinocchio and
properties.

Oracles: Pinocchio (crba, computeCoriolisMatrix, computeGeneralizedGravity,
nonLinearEffects, rnea, frame kinematics) on the paper arm, UR5, Panda and
hypothesis-generated random trees of 1 to 8 joints in any topological order;
the DH table's own kernels (ftcarm.model.dh.DHArm) for the paper arm; finite
differences for dM/dt and dJ/dt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftcarm import load_arm
from ftcarm.errors import ConfigError
from ftcarm.model.dh import from_dh
from ftcarm.model.loader import builtin_arm_model
from ftcarm.model.tree import ArmModel, TreeJoint

pytest.importorskip("pinocchio")
from ftcarm.oracles.pinocchio_tree import PinocchioTree, depth_first_order, pinocchio_tree

TOL = 1e-9
EXAMPLES = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


def close(ours: np.ndarray, ref: np.ndarray, tol: float = TOL) -> None:
    """``|ours - ref| <= tol * max(1, |ref|_max)`` elementwise."""
    scale = max(1.0, float(np.abs(ref).max(initial=0.0)))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=tol * scale)


def _rotation(rng: np.random.Generator) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_tree(n: int, seed: int, chain: bool = False) -> ArmModel:
    """A random tree: parents drawn from the joints before (any topological order,
    depth-first or not), random placements and axes, inertias of random boxes."""
    rng = np.random.default_rng(seed)
    joints = []
    for i in range(n):
        parent = i - 1 if chain else int(rng.integers(-1, i))
        axis = rng.normal(size=3)
        m = float(rng.uniform(0.2, 5.0))
        a, b, c = rng.uniform(0.02, 0.4, 3)
        Q = _rotation(rng)
        inertia = (
            Q @ np.diag(m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])) @ Q.T
        )
        joints.append(
            TreeJoint(
                name=f"j{i}",
                parent=parent,
                rotation=tuple(map(tuple, _rotation(rng))),
                translation=tuple(rng.uniform(-0.4, 0.4, 3)),
                axis=tuple(axis / np.linalg.norm(axis)),
                mass=m,
                com=tuple(rng.uniform(-0.2, 0.2, 3)),
                inertia=(*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2]),
                armature=float(rng.uniform(0.0, 0.1)),
            )
        )
    return ArmModel(
        name="random",
        joints=tuple(joints),
        gravity_vector=tuple(rng.normal(size=3) * 5.0),
        tool_frame=int(rng.integers(0, n)),
        tool_point=tuple(rng.uniform(-0.2, 0.2, 3)),
    )


def states(n: int, seed: int, count: int = 3) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed + 1)
    return [tuple(rng.uniform(-math.pi, math.pi, n) if k == 0 else rng.normal(size=n) * 2
                  for k in range(4)) for _ in range(count)]  # fmt: skip


def check_against_pinocchio(model: ArmModel, pin: PinocchioTree, seed: int) -> None:
    for q, dq, v, a in states(model.n, seed):
        M = model.mass_matrix(q)
        C = model.coriolis_matrix(q, dq)
        G = model.gravity(q)
        close(M, pin.mass_matrix(q))
        close(C, pin.coriolis_matrix(q, dq))
        close(C @ dq, pin.bias_forces(q, dq) - pin.gravity(q))
        close(G, pin.gravity(q))
        close(model.bias_forces(q, dq), pin.bias_forces(q, dq))
        ref = pin.mass_matrix(q) @ a + pin.coriolis_matrix(q, dq) @ v + pin.gravity(q)
        close(model.ns_torque(q, dq, v, a), ref)
        close(model.ns_torque(q, dq, dq, a), pin.rnea(q, dq, a))
        pos, J, dJ = model.jacobian_and_derivative(q, dq)
        pos_ref, J_ref = pin.tool(q)
        close(pos, pos_ref)
        close(J, J_ref)
        close(dJ @ dq, pin.tool_acceleration(q, dq))
        oR, op = model.frames(q)
        oR_ref, op_ref = pin.joint_frames(q)
        close(oR, oR_ref)
        close(op, op_ref)


# ---------------------------------------------------------------- against Pinocchio


@pytest.mark.parametrize("name", ["paper", "ur5", "panda"])
def test_builtin_against_pinocchio(name: str) -> None:
    model = builtin_arm_model(name)
    check_against_pinocchio(model, pinocchio_tree(model), seed=7)


@EXAMPLES
@given(n=st.integers(1, 8), seed=st.integers(0, 2**32 - 1), chain=st.booleans())
def test_random_trees_against_pinocchio(n: int, seed: int, chain: bool) -> None:
    model = random_tree(n, seed, chain)
    check_against_pinocchio(model, pinocchio_tree(model), seed)


def test_random_trees_include_non_depth_first_orders() -> None:
    """The generator reaches orders Pinocchio cannot take as they are (the oracle reorders)."""
    orders = [depth_first_order(random_tree(6, s).arrays().parents) for s in range(20)]
    assert any((o != np.arange(6)).any() for o in orders)


# ---------------------------------------------------------------- the DH arm, exactly


def test_paper_arm_equals_dh_kernels() -> None:
    arm = load_arm("paper")
    model = from_dh(arm)  # the plain tree: the tree's kernels, against the DH table's
    assert model.is_chain() and model.n == arm.n
    assert model.dh is None and arm.dh is not None
    rng = np.random.default_rng(3)
    q = rng.uniform(-math.pi, math.pi, (50, 4))
    dq = rng.normal(size=(50, 4)) * 2

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a - b).max() / np.abs(b).max())

    assert rel(model.mass_matrix(q), arm.mass_matrix(q)) < 1e-12
    assert rel(model.coriolis_matrix(q, dq), arm.coriolis_matrix(q, dq)) < 1e-12
    assert rel(model.gravity(q), arm.gravity(q)) < 1e-12
    assert rel(model.bias_forces(q, dq), arm.bias_forces(q, dq)) < 1e-12
    p, J, dJ = model.jacobian_and_derivative(q, dq)
    p_ref, J_ref, dJ_ref = arm.jacobian_and_derivative(q, dq)
    assert rel(p, p_ref) < 1e-12
    assert rel(J, J_ref) < 1e-12
    assert rel(dJ, dJ_ref) < 1e-12


def test_dh_offsets_and_tool_convert_exactly() -> None:
    """A DH arm with offsets, twists, d's and a tool point off every axis."""
    from ftcarm.model.dh import Joint, dh_arm

    rng = np.random.default_rng(5)
    joints = []
    for i in range(5):
        Q = _rotation(rng)
        inertia = Q @ np.diag(rng.uniform(0.01, 0.02, 3)) @ Q.T
        six = (*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2])
        com = tuple(rng.uniform(-0.1, 0.1, 3))
        joints.append(Joint(f"j{i}", *rng.uniform(-1, 1, 4), 0.05, 1.0 + i, com, six))
    arm = dh_arm("dh", joints, gravity=(0.1, 0.2, -9.8), tool=(0.05, -0.03, 0.02))
    model = from_dh(arm)  # the plain tree: the tree's kernels, against the DH table's
    q, dq = rng.normal(size=(20, 5)), rng.normal(size=(20, 5))
    np.testing.assert_allclose(model.mass_matrix(q), arm.mass_matrix(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.coriolis_matrix(q, dq), arm.coriolis_matrix(q, dq),
                               rtol=0, atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(model.gravity(q), arm.gravity(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.tool_position(q), arm.tool_position(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(model.jacobian(q), arm.jacobian(q), rtol=0, atol=1e-14)


# ---------------------------------------------------------------- properties


@EXAMPLES
@given(n=st.integers(1, 8), seed=st.integers(0, 2**32 - 1))
def test_properties_on_random_trees(n: int, seed: int) -> None:
    model = random_tree(n, seed)
    for q, dq, _v, a in states(n, seed, count=2):
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M)[0] > 0
        # dM/dt - 2C skew, dM/dt by central differences along dq
        h = 1e-6
        dM = (model.mass_matrix(q + h * dq) - model.mass_matrix(q - h * dq)) / (2 * h)
        S = dM - 2 * model.coriolis_matrix(q, dq)
        close(S + S.T, np.zeros_like(S), 1e-6 * max(1.0, np.abs(dM).max()))
        # NS at v = dq is RNEA; C dq is the velocity part of the bias
        close(model.ns_torque(q, dq, dq, a), M @ a + model.bias_forces(q, dq))
        velocity_part = model.bias_forces(q, dq) - model.gravity(q)
        close(model.coriolis_matrix(q, dq) @ dq, velocity_part)
        # dJ/dt by central differences along dq
        _p, _J, dJ = model.jacobian_and_derivative(q, dq)
        dJ_fd = (model.jacobian(q + h * dq) - model.jacobian(q - h * dq)) / (2 * h)
        close(dJ, dJ_fd, 1e-6)


def test_batches_equal_single_states() -> None:
    model = random_tree(5, 11)
    rng = np.random.default_rng(2)
    q, dq, v, a = (rng.normal(size=(6, 5)) for _ in range(4))
    for k in range(6):
        np.testing.assert_array_equal(model.mass_matrix(q)[k], model.mass_matrix(q[k]))
        np.testing.assert_array_equal(model.bias_forces(q, dq)[k], model.bias_forces(q[k], dq[k]))
        np.testing.assert_array_equal(model.gravity(q)[k], model.gravity(q[k]))
        np.testing.assert_array_equal(
            model.coriolis_matrix(q, dq)[k], model.coriolis_matrix(q[k], dq[k])
        )
        np.testing.assert_array_equal(
            model.ns_torque(q, dq, v, a)[k], model.ns_torque(q[k], dq[k], v[k], a[k])
        )
        for x, y in zip(
            model.jacobian_and_derivative(q, dq),
            model.jacobian_and_derivative(q[k], dq[k]),
            strict=True,
        ):
            np.testing.assert_array_equal(x[k], y)


def test_ws_kernels_equal_the_allocating_ones() -> None:
    """The allocation-free forms the loop will call give the same numbers, bit for bit."""
    from ftcarm.dynamics import rnea as K

    model = builtin_arm_model("panda")
    A = model.arrays()
    body = (A.parents, A.R, A.p, A.axes, A.mass, A.com, A.inertia)
    rng = np.random.default_rng(4)
    q, dq = rng.normal(size=7), rng.normal(size=7)
    ws = K.make_workspace(7)
    M, b = np.empty((7, 7)), np.empty(7)
    K.mass_and_bias_ws(*body, A.armature, A.gravity, q, dq, M, b, ws)
    np.testing.assert_array_equal(M, model.mass_matrix(q))
    np.testing.assert_array_equal(b, model.bias_forces(q, dq))
    M2, C, G = np.empty((7, 7)), np.empty((7, 7)), np.empty(7)
    K.controller_terms_ws(*body, A.armature, A.gravity, q, dq, M2, C, G, ws)
    np.testing.assert_array_equal(M2, M)
    np.testing.assert_allclose(C, model.coriolis_matrix(q, dq), rtol=0, atol=1e-15)
    np.testing.assert_allclose(G, model.gravity(q), rtol=0, atol=1e-13)


def test_coriolis_columns_equal_full_ns_passes() -> None:
    """C's column j skips the bodies outside j's subtree and shares I V between columns:
    the same arithmetic on every non-zero value as an NS pass at v = e_j, a = 0, g = 0
    (and the controller's G as an NS pass at rest), bit for bit, on branching trees."""
    from ftcarm.dynamics import rnea as K

    for n, seed in ((6, 3), (8, 17), (7, 5)):
        model = random_tree(n, seed)
        assert any(model.arrays().parents[i] != i - 1 for i in range(n))  # branching
        A = model.arrays()
        body = (A.parents, A.R, A.p, A.axes, A.mass, A.com, A.inertia)
        rng = np.random.default_rng(seed)
        ws = K.make_workspace(n)
        for _ in range(5):
            q, dq = rng.normal(size=n), rng.normal(size=n)
            M, C, G = np.empty((n, n)), np.empty((n, n)), np.empty(n)
            K.controller_terms_ws(*body, A.armature, A.gravity, q, dq, M, C, G, ws)
            z = np.zeros(n)
            ns = np.empty((n, n))
            for j in range(n):
                K.ns_torque(*body, A.armature, np.zeros(3), q, dq, np.eye(n)[j], z, ns[:, j])
            g_ns = np.empty(n)
            K.ns_torque(*body, A.armature, A.gravity, q, z, z, z, g_ns)
            np.testing.assert_array_equal(C, ns)
            np.testing.assert_array_equal(model.coriolis_matrix(q, dq), ns)
            np.testing.assert_array_equal(G, g_ns)


# ---------------------------------------------------------------- the model


def test_arrays_are_packed_and_read_only() -> None:
    model = builtin_arm_model("ur5")
    A = model.arrays()
    assert A.parents.dtype == np.int64 and A.parents.tolist() == [-1, 0, 1, 2, 3, 4]
    assert A.R.shape == (6, 3, 3) and A.p.shape == (6, 3) and A.inertia.shape == (6, 3, 3)
    assert not A.mass.flags.writeable
    with pytest.raises(AttributeError):
        model.name = "x"  # type: ignore[misc]


def _joint(**kw: object) -> TreeJoint:
    base = dict(name="a", parent=-1, rotation=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
                translation=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), mass=1.0,
                com=(0.0, 0.0, 0.0), inertia=(0.1, 0.1, 0.1, 0.0, 0.0, 0.0))  # fmt: skip
    base.update(kw)
    return TreeJoint(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"mass": 0.0}, "joints[1].mass: joint 'a': must be > 0"),
        ({"inertia": (0.1, 0.1, -0.1, 0.0, 0.0, 0.0)}, "not positive definite"),
        ({"inertia": (0.1, 0.1, 0.3, 0.0, 0.0, 0.0)}, "triangle inequality"),
        ({"axis": (0.0, 0.0, 2.0)}, "joints[1].axis: joint 'a': must be a unit vector"),
        ({"parent": 0}, "joints[1].parent: joint 'a': parent index 0 is not a joint before it"),
        ({"rotation": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0))}, "not a rotation"),
        ({"com": (0.0, math.nan, 0.0)}, "joints[1].com: joint 'a': must be finite"),
        ({"armature": -1.0}, "joints[1].armature"),
        ({"lower": 1.0, "upper": -1.0}, "lower limit 1.0 above upper -1.0"),
    ],
)
def test_bad_models_are_refused_in_one_line(change: dict, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        ArmModel("bad", (_joint(**change),), source="bad.toml")
    assert str(err.value).startswith("bad.toml: ")
    assert words in str(err.value)
    assert "\n" not in str(err.value)


def test_duplicate_names_and_bad_tool_frame() -> None:
    with pytest.raises(ConfigError, match="appears twice"):
        ArmModel("bad", (_joint(), _joint(parent=0)))
    with pytest.raises(ConfigError, match="tool_frame"):
        ArmModel("bad", (_joint(),), tool_frame=3)


def test_toml_round_trip_is_exact(tmp_path) -> None:
    for model in (random_tree(6, 3), builtin_arm_model("panda")):
        path = tmp_path / "m.toml"
        path.write_text(model.to_toml())
        back = load_arm(path)
        assert back.to_toml() == model.to_toml()
        for x, y in zip(back.arrays(), model.arrays(), strict=True):
            np.testing.assert_array_equal(x, y)


def test_tree_toml_errors_name_file_and_key(tmp_path) -> None:
    text = builtin_arm_model("ur5").to_toml()
    cases = {
        'parent = "shoulder_pan_joint"': ('parent = "nope"', "joints[2].parent: no joint 'nope'"),
        "mass = 3.7": ("mass = -3.7", "joints[1].mass: must be > 0"),
        'format = "tree"': ('format = "tree"\nextra = 1', "extra: unknown key"),
    }
    for old, (new, words) in cases.items():
        assert old in text
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigError) as err:
            load_arm(path)
        assert str(err.value).startswith(f"{path}: ") and words in str(err.value)


def test_dh_file_loads_as_tree() -> None:
    from importlib import resources

    path = resources.files("ftcarm") / "arms" / "paper.toml"
    assert load_arm(str(path)).to_toml() == builtin_arm_model("paper").to_toml()
