"""URDF import (ftcarm.urdf) and the built-in tree arms.

Oracles: Pinocchio's own URDF parser on the shipped URDFs and on small trees,
and example-robot-data's upstream UR5 and Panda (through its Pinocchio loader)
when installed. Bad files: one line naming the file and the element.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftcarm.errors import ConfigError
from ftcarm.tree import (
    ArmModel,
    builtin_arm_model,
    builtin_description,
    builtin_names,
    builtin_urdf_spec,
)

pytest.importorskip("yourdfpy")
pytest.importorskip("pinocchio")
import pinocchio as pin

from ftcarm.urdf import builtin_from_urdf, from_urdf

TOL = 1e-9


def by_name(model: ArmModel, pm) -> np.ndarray:
    """Pinocchio's velocity index of each of our joints, matched by name."""
    return np.array([pm.joints[pm.getJointId(name)].idx_v for name in model.names])


def set_angle(pm, q: np.ndarray, name: str, angle: float) -> None:
    """Joint ``name``'s angle into Pinocchio's configuration (continuous: cos, sin)."""
    joint = pm.joints[pm.getJointId(name)]
    if joint.nq == 2:
        q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
    else:
        q[joint.idx_q] = angle


def pin_q(model: ArmModel, pm, q: np.ndarray) -> np.ndarray:
    qp = pin.neutral(pm)
    for name, angle in zip(model.names, q, strict=True):
        set_angle(pm, qp, name, angle)
    return qp


def compare(model: ArmModel, pm, tip: str | None, seed: int = 0, count: int = 5) -> None:
    """M, C, G, nle and the tool point against a Pinocchio model of the same robot."""
    pd = pm.createData()
    idx = by_name(model, pm)
    assert sorted(idx) == list(range(pm.nv))
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q, dq = rng.uniform(-np.pi, np.pi, model.n), rng.normal(size=model.n) * 2
        qp, dqp = pin_q(model, pm, q), np.empty(pm.nv)
        dqp[idx] = dq
        M = pin.crba(pm, pd, qp)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(idx, idx)]
        scale = max(1.0, np.abs(M).max())
        np.testing.assert_allclose(model.mass_matrix(q), M, rtol=0, atol=TOL * scale)
        C = pin.computeCoriolisMatrix(pm, pd, qp, dqp)[np.ix_(idx, idx)]
        np.testing.assert_allclose(model.coriolis_matrix(q, dq), C, rtol=0, atol=TOL * scale)
        G = pin.computeGeneralizedGravity(pm, pd, qp)[idx]
        g_scale = max(1.0, np.abs(G).max())
        np.testing.assert_allclose(model.gravity_torques(q), G, rtol=0, atol=TOL * g_scale)
        nle = pin.nonLinearEffects(pm, pd, qp, dqp)[idx]
        np.testing.assert_allclose(model.bias_forces(q, dq), nle, rtol=0, atol=TOL * g_scale)
        if tip is not None:
            pin.framesForwardKinematics(pm, pd, qp)
            ref = pd.oMf[pm.getFrameId(tip)].translation
            np.testing.assert_allclose(model.tool_position(q), ref, rtol=0, atol=1e-12)


def pinocchio_model(path: Path, lock: dict[str, float] | None):
    """Pinocchio's model of the URDF, locked joints removed at their positions."""
    pm = pin.buildModelFromUrdf(str(path))
    if lock:
        q0 = pin.neutral(pm)
        for name, value in lock.items():
            set_angle(pm, q0, name, value)
        pm = pin.buildReducedModel(pm, [pm.getJointId(k) for k in lock], q0)
    return pm


# ---------------------------------------------------------------- built-ins


def test_builtin_names_and_descriptions() -> None:
    assert builtin_names() == ["paper", "ur5", "panda"]
    for name in builtin_names():
        model = builtin_arm_model(name)
        assert model.name == name
        assert builtin_description(name) and "\n" not in builtin_description(name)
    assert builtin_arm_model("ur5").n == 6
    assert builtin_arm_model("panda").n == 7
    with pytest.raises(ConfigError, match="no built-in arm"):
        builtin_arm_model("kuka")


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_shipped_tree_toml_is_the_urdf(name: str) -> None:
    """arms/tree/NAME.toml is exactly what from_urdf makes of arms/NAME.urdf."""
    assert builtin_arm_model(name).to_toml() == builtin_from_urdf(name).to_toml()


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_builtin_against_pinocchio_urdf_parser(name: str) -> None:
    path, tip, lock = builtin_urdf_spec(name)
    compare(builtin_arm_model(name), pinocchio_model(path, lock), tip)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_builtin_against_upstream_example_robot_data(name: str) -> None:
    """The shipped URDF (meshes stripped) has the upstream robot's dynamics."""
    erd = pytest.importorskip("example_robot_data")
    _path, tip, lock = builtin_urdf_spec(name)
    pm = erd.load(name).model
    if lock:
        q0 = pin.neutral(pm)
        pm = pin.buildReducedModel(pm, [pm.getJointId(k) for k in lock], q0)
    compare(builtin_arm_model(name), pm, tip, seed=1)


def test_builtin_urdfs_have_no_meshes_and_say_their_source() -> None:
    for name in ("ur5", "panda"):
        path, _tip, _lock = builtin_urdf_spec(name)
        text = path.read_text()
        from lxml import etree

        root = etree.parse(str(path)).getroot()
        assert not any(root.iter("mesh", "visual", "collision"))
        assert "example-robot-data 5.0.0" in text and "Licence:" in text
    assert (path.parent / "panda.LICENSE").read_text().lstrip().startswith("Apache License")


def test_limits_and_dynamics_are_read() -> None:
    panda = builtin_arm_model("panda").limits()
    np.testing.assert_array_equal(panda["damping"], 0.003)
    assert panda["effort"].tolist() == [87.0] * 4 + [12.0] * 3
    assert panda["lower"][3] == -3.0718 and panda["upper"][3] == -0.0698
    ur5 = builtin_arm_model("ur5").limits()
    assert ur5["velocity"].tolist() == [3.15] * 3 + [3.2] * 3


def test_panda_locked_joint_and_hand_merge_against_pinocchio() -> None:
    """Lock joint 7 at 0.3 rad too: the hand, fingers and link 7 merge into link 6's body."""
    path, _tip, lock = builtin_urdf_spec("panda")
    lock = {**lock, "panda_joint7": 0.3, "panda_finger_joint1": 0.02, "panda_finger_joint2": 0.01}
    model = from_urdf(path, tip="panda_hand", lock=lock)
    assert model.n == 6
    compare(model, pinocchio_model(path, lock), "panda_hand", seed=2)


# ---------------------------------------------------------------- small files

LINK = '<link name="{0}"><inertial><mass value="{1}"/><origin xyz="0.01 0.02 0.1" rpy="0.1 0.2 0.3"/><inertia ixx="{2}" iyy="0.02" izz="0.015" ixy="0.001" ixz="0" iyz="0"/></inertial></link>'  # noqa: E501
JOINT = '<joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/><origin xyz="0.1 0 0.2" rpy="0.3 -0.2 0.1"/><axis xyz="{4}"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>'  # noqa: E501


def urdf(tmp_path: Path, body: str, name: str = "r.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n</robot>\n')
    return path


def branching(mass: str = "1.0", ixx: str = "0.01", jtype: str = "revolute") -> str:
    """base -> a -> b, base -> c (continuous) -> d (fixed): a tree of three joints."""
    return "\n".join(
        [
            LINK.format("base", 2.0, 0.01),
            LINK.format("a", mass, ixx),
            LINK.format("b", 0.5, 0.01),
            LINK.format("c", 0.7, 0.01),
            LINK.format("d", 0.3, 0.01),
            JOINT.format("ja", jtype, "base", "a", "0 0 1"),
            JOINT.format("jb", "revolute", "a", "b", "0 0.6 0.8"),
            JOINT.format("jc", "continuous", "base", "c", "1 0 0"),
            JOINT.format("jd", "fixed", "c", "d", "0 0 1"),
        ]
    )


def test_tree_without_tip_against_pinocchio(tmp_path: Path) -> None:
    path = urdf(tmp_path, branching())
    model = from_urdf(path)
    assert model.names == ("ja", "jb", "jc") and model.arrays().parents.tolist() == [-1, 0, -1]
    limits = model.limits()
    assert limits["lower"][2] == -np.inf and limits["upper"][0] == 1.0
    compare(model, pin.buildModelFromUrdf(str(path)), None, seed=3)


def test_unnormalised_axis_is_normalised(tmp_path: Path) -> None:
    body = branching().replace('axis xyz="0 0.6 0.8"', 'axis xyz="0 3 4"')
    model = from_urdf(urdf(tmp_path, body), tip="b", lock={"jc": 0.0})
    np.testing.assert_allclose(model.joints[1].axis, (0.0, 0.6, 0.8), rtol=0, atol=1e-15)


def test_tip_chain_and_off_path_joints(tmp_path: Path) -> None:
    path = urdf(tmp_path, branching())
    with pytest.raises(ConfigError) as err:
        from_urdf(path, tip="b")
    assert "joint 'jc'" in str(err.value) and "not on the path" in str(err.value)
    model = from_urdf(path, tip="b", lock={"jc": 0.4})
    assert model.names == ("ja", "jb") and model.tool_frame == 1
    assert model.tool_point == (0.0, 0.0, 0.0)
    reduced = pinocchio_model(path, {"jc": 0.4})
    compare(model, reduced, None, seed=4)


BAD = {
    "missing inertial": (
        lambda: branching().replace(LINK.format("b", 0.5, 0.01), '<link name="b"/>'),
        None,
        "joint 'jb': moves no mass (links b: link 'b' has no <inertial>)",
    ),
    "zero mass": (
        lambda: branching().replace(
            LINK.format("a", 1.0, 0.01),
            '<link name="a"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" '
            'ixy="0" ixz="0" iyz="0"/></inertial></link>',
        ),
        None,
        "joint 'ja': moves no mass (links a: all zero mass)",
    ),
    "inertia without mass": (
        lambda: branching(mass="0"),
        None,
        "link 'a' <inertia>: nonzero inertia with zero mass",
    ),
    "negative mass": (lambda: branching(mass="-1"), None, "link 'a' <mass>: must be >= 0"),
    "non-SPD inertia": (
        lambda: branching(ixx="-0.01"),
        None,
        "link 'a' <inertia>: link 'a': inertia not positive definite",
    ),
    "triangle inequality": (
        lambda: branching(ixx="0.2"),
        None,
        "link 'a' <inertia>: link 'a': principal moments",
    ),
    "unknown tip": (branching, "nope", "tip 'nope': no link of this name"),
    "two parents": (
        lambda: branching() + JOINT.format("jx", "fixed", "base", "b", "0 0 1"),
        None,
        "link 'b': has two parent joints ('jb' and 'jx')",
    ),
    "cycle": (
        lambda: (
            branching()
            + LINK.format("x", 1, 0.01)
            + LINK.format("y", 1, 0.01)
            + JOINT.format("jxy", "fixed", "x", "y", "0 0 1")
            + JOINT.format("jyx", "fixed", "y", "x", "0 0 1")
        ),
        None,
        "is in a cycle of joints",
    ),
    "unknown type": (lambda: branching(jtype="screw"), None, "joint 'ja': unknown joint type"),
    "prismatic": (
        lambda: branching(jtype="prismatic"),
        None,
        "joint 'ja': prismatic joints are not supported",
    ),
    "floating": (lambda: branching(jtype="floating"), None, "joint 'ja': floating joints"),
    "unknown link": (
        lambda: branching() + JOINT.format("jz", "fixed", "base", "zz", "0 0 1"),
        None,
        "joint 'jz': names an unknown link 'zz'",
    ),
    "bad number": (
        lambda: branching().replace('effort="10"', 'effort="lots"', 1),
        None,
        "cannot read URDF",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_urdf_one_line_naming_file_and_element(tmp_path: Path, case: str) -> None:
    make, tip, words = BAD[case]
    path = urdf(tmp_path, make())
    with pytest.raises(ConfigError) as err:
        from_urdf(path, tip=tip)
    text = str(err.value)
    assert text.startswith(f"{path}: "), text
    assert words in text, text
    assert "\n" not in text


def test_not_xml_and_not_a_robot(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='r'><link name='a'></robot>")
    with pytest.raises(ConfigError, match="not well-formed XML"):
        from_urdf(bad)
    other = tmp_path / "other.urdf"
    other.write_text("<sdf/>")
    with pytest.raises(ConfigError, match="root element is <sdf>"):
        from_urdf(other)
    with pytest.raises(ConfigError, match="no such file"):
        from_urdf(tmp_path / "missing.urdf")


def test_lock_errors(tmp_path: Path) -> None:
    path = urdf(tmp_path, branching())
    with pytest.raises(ConfigError, match="lock 'nope': no joint of this name"):
        from_urdf(path, lock={"nope": 0.0})
    with pytest.raises(ConfigError, match="joint 'jd': a fixed joint can't be locked"):
        from_urdf(path, lock={"jd": 0.0})


def test_load_arm_model_reads_urdf(tmp_path: Path) -> None:
    from ftcarm.tree import load_arm_model

    path = urdf(tmp_path, branching())
    assert load_arm_model(path).to_toml() == from_urdf(path).to_toml()
