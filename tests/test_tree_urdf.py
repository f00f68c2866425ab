"""URDF import (ftcarm.model.urdf) and the built-in tree arms.

Oracles: Pinocchio's own URDF parser on the shipped URDFs and on small trees,
and example-robot-data's upstream UR5 and Panda (through its Pinocchio loader)
when installed. Bad files: one line naming the file and the element.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftcarm.errors import ConfigError
from ftcarm.model.catalog import builtin_description, builtin_names, builtin_urdf_spec
from ftcarm.model.loader import builtin_arm_model
from ftcarm.model.tree import ArmModel

pytest.importorskip("yourdfpy")
pytest.importorskip("pinocchio")
import pinocchio as pin

from ftcarm.model.urdf import builtin_from_urdf, from_urdf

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
        np.testing.assert_allclose(model.gravity(q), G, rtol=0, atol=TOL * g_scale)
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
        "link 'a' <inertial> <inertia>: nonzero inertia with zero mass",
    ),
    "negative mass": (
        lambda: branching(mass="-1"),
        None,
        "link 'a' <inertial> <mass>: must be >= 0",
    ),
    "non-SPD inertia": (
        lambda: branching(ixx="-0.01"),
        None,
        "link 'a' <inertial> <inertia>: inertia not positive definite",
    ),
    "triangle inequality": (
        lambda: branching(ixx="0.2"),
        None,
        "link 'a' <inertial> <inertia>: principal moments",
    ),
    "unknown tip": (branching, "nope", "tip: no link 'nope'"),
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
        "joint 'ja' <limit effort>: expected a number, got 'lots'",
    ),
    "two numbers for three": (
        lambda: branching().replace('xyz="0.01 0.02 0.1"', 'xyz="0.01 0.02"', 1),
        None,
        "link 'base' <inertial> <origin xyz>: expected 3 numbers, got '0.01 0.02'",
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
    with pytest.raises(ConfigError, match="lock 'jd': a fixed joint can't be locked"):
        from_urdf(path, lock={"jd": 0.0})


def test_load_arm_reads_urdf(tmp_path: Path) -> None:
    from ftcarm.model.loader import load_arm

    path = urdf(tmp_path, branching())
    assert load_arm(path).to_toml() == from_urdf(path).to_toml()


# ---------------------------------------------------------------- errors name the file's words


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('velocity="2"', 'velocity="-1"', "joint 'ja' <limit velocity>"),
        ('effort="10"', 'effort="-10"', "joint 'ja' <limit effort>"),
        ('lower="-1" upper="1"', 'lower="1" upper="-1"', "joint 'ja' <limit lower>"),
        ("</joint>", '<dynamics damping="-0.5"/></joint>', "joint 'ja' <dynamics damping>"),
    ],
)
def test_joint_value_errors_name_the_urdf_element(
    tmp_path: Path, old: str, new: str, key: str
) -> None:
    """Was: ``joints[0].velocity`` (the model's index), not what the file says."""
    path = urdf(tmp_path, branching().replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        from_urdf(path)
    assert err.value.source == str(path) and err.value.key == key, str(err.value)
    assert "joints[" not in str(err.value) and "\n" not in str(err.value)


# ---------------------------------------------------------------- what does not move


BAD_BASE = (
    '<link name="base"><inertial><mass value="2.0"/>'
    '<inertia ixx="0" iyy="0" izz="3e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>'
)
WELDED = (  # a camera welded to the base: a triangle-inequality breach, and a negative mass
    '<link name="cam"><inertial><mass value="0.1"/>'
    '<inertia ixx="1e-5" iyy="1e-5" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    '<link name="hatch"><inertial><mass value="-1"/></inertial></link>'
    + JOINT.format("jcam", "fixed", "base", "cam", "0 0 1")
    + JOINT.format("jhatch", "fixed", "cam", "hatch", "0 0 1")
)


def test_fixed_base_inertials_are_not_checked(tmp_path: Path) -> None:
    """The base link and links welded to it do not move: an invalid inertial there (anymal's
    placeholder base) is named in the description, not a refusal of the whole file. Was:
    ``link 'base' <inertia>: inertia not positive definite``."""
    good = branching()
    path = urdf(tmp_path, good.replace(LINK.format("base", 2.0, 0.01), BAD_BASE) + WELDED)
    model = from_urdf(path)
    assert model.names == ("ja", "jb", "jc")
    assert "invalid inertials of the fixed base ignored: 'base', 'cam', 'hatch'" in (
        model.description
    )
    assert "not positive definite" in model.description
    reference = from_urdf(urdf(tmp_path, good, "good.urdf"))
    for ours, theirs in zip(model.arrays(), reference.arrays(), strict=True):
        np.testing.assert_array_equal(ours, theirs)
    # what moves is still checked: the same camera welded to link a is refused
    moved = good + WELDED.replace('<parent link="base"/>', '<parent link="a"/>')
    with pytest.raises(ConfigError, match="link 'cam' <inertial> <inertia>: principal moments"):
        from_urdf(urdf(tmp_path, moved, "moved.urdf"))


def test_zero_limit_placeholders_are_no_limits(tmp_path: Path) -> None:
    """SolidWorks' exporter writes ``lower="0" upper="0" effort="0" velocity="0"`` for limits
    it does not know (example-robot-data's double pendulum): read as no limit, and said so.
    Was: ``joints[0].velocity: joint 'ja': must be > 0``."""
    body = branching().replace(
        'lower="-1" upper="1" effort="10" velocity="2"',
        'lower="0" upper="0" effort="0" velocity="0"',
        1,
    )
    model = from_urdf(urdf(tmp_path, body))
    lim = model.limits()
    assert lim["lower"][0] == -np.inf and lim["upper"][0] == np.inf
    assert lim["velocity"][0] == np.inf and lim["effort"][0] == np.inf
    assert lim["velocity"][1] == 2.0  # jb keeps its own
    assert "<limit> zeros read as no limit on ja" in model.description


def erd_urdf(loader: str) -> Path:
    """The URDF file of an example-robot-data loader (skips without the package)."""
    erd = pytest.importorskip("example_robot_data")
    spec = getattr(erd.robots_loader, loader)
    sub = f"{spec.path}/{spec.urdf_subpath}/{spec.urdf_filename}"
    return Path(erd.getModelPath(sub)) / sub


@pytest.mark.parametrize("loader", ["ANYmalLoader", "DoublePendulumLoader"])
def test_example_robot_data_anymal_and_double_pendulum_load(loader: str) -> None:
    """anymal (an invalid placeholder inertia on its base) and the double pendulum (zero
    limits), fixed at their root link: their dynamics against Pinocchio's parser."""
    from ftcarm import load_arm

    path = erd_urdf(loader)
    model = load_arm(path)
    assert isinstance(model, ArmModel) and model.n == {"ANYmalLoader": 12}.get(loader, 2)
    compare(model, pin.buildModelFromUrdf(str(path)), None, seed=5, count=2)


# ---------------------------------------------------------------- options: base, tip, lock


def test_option_errors_are_option_errors(tmp_path: Path) -> None:
    from ftcarm.model.urdf import OptionError

    path = urdf(tmp_path, branching())
    cases = [
        ({"tip": "nope"}, "tip", ""),
        ({"base": "nope"}, "base", ""),
        ({"lock": {"nope": 0.0}}, "lock", "nope"),
        ({"lock": {"jd": 0.0}}, "lock", "jd"),  # a fixed joint
        ({"base": "c", "tip": "b"}, "tip", ""),  # b is not below c
    ]
    for kwargs, option, entry in cases:
        with pytest.raises(OptionError) as err:
            from_urdf(path, **kwargs)
        assert (err.value.option, err.value.entry) == (option, entry), kwargs
        assert err.value.source == str(path)


def test_lock_advice_is_the_scenario_toml(tmp_path: Path) -> None:
    """The refusal of a joint that must be locked shows the scenario form, which loads.
    Was: ``lock it with lock={'jc': value}``, which only the Python API takes."""
    import tomllib

    path = urdf(tmp_path, branching())
    with pytest.raises(ConfigError) as err:
        from_urdf(path, tip="b")
    message = err.value.message
    assert "lock={" not in message
    advice = message[message.index("arm = {") :]
    assert tomllib.loads(advice)["arm"] == {"file": "r.urdf", "tip": "b", "lock": {"jc": 0.0}}
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO.format(arm=advice))
    from ftcarm.config.scenario import load_scenario

    assert load_scenario(scenario).arm.names == ("ja", "jb")


SCENARIO = """name = "r"
{arm}
[simulation]
duration = 1.0
[reference]
kind = "joint_sine"
amplitude = 0.1
frequency = 0.5
[controllers.pd_g]
"""


def test_scenario_arm_table_reads_base_tip_lock_and_reproduces(tmp_path: Path) -> None:
    """``[arm] file, tip, lock`` gives from_urdf's model; the resolved scenario writes it as
    arm.toml, and that reloads to the same arm (every array bit for bit) and scenario."""
    from ftcarm.analysis.resolved import scenario_files
    from ftcarm.config.scenario import load_scenario

    urdf(tmp_path, branching())
    table = '[arm]\nfile = "r.urdf"\ntip = "b"\nlock = { jc = 0.4 }\n'
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(arm="").replace("[simulation]", table + "[simulation]"))
    sc = load_scenario(path)
    want = from_urdf(tmp_path / "r.urdf", tip="b", lock={"jc": 0.4})
    assert sc.arm.to_toml() == want.to_toml()
    files = scenario_files(sc)
    assert '\narm = "arm.toml"\n' in files["scenario.toml"]
    out = tmp_path / "out"
    out.mkdir()
    for name, text in files.items():
        (out / name).write_text(text)
    again = load_scenario(out / "scenario.toml")
    assert again.arm.to_toml() == sc.arm.to_toml()
    for ours, theirs in zip(again.arm.arrays(), sc.arm.arrays(), strict=True):
        np.testing.assert_array_equal(ours, theirs)
    assert again.controllers == sc.controllers and again.reference == sc.reference


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ('file = "r.urdf"\ncolour = "red"', "arm.colour", "unknown key"),
        ('file = "r.urdf"\ntip = "b"\nlock = { nope = 0.0 }', "arm.lock.nope", "no joint"),
        ('file = "r.urdf"\nlock = { "odd name" = 0.0 }', 'arm.lock."odd name"', "no joint"),
        ('file = "r.urdf"\nlock = { jc = "up" }', "arm.lock.jc", "expected a number"),
        ('file = "r.urdf"\ntip = "nope"', "arm.tip", "no link 'nope' (r.urdf)"),
        ('file = "r.urdf"\nbase = "nope"', "arm.base", "no link 'nope'"),
        ('file = "r.urdf"\ntip = 3', "arm.tip", "expected a string"),
        ('file = "paper"\ntip = "b"', "arm.tip", "only a URDF file takes it"),
        ('file = "missing.urdf"', "arm.file", "no such file"),
        ('tip = "b"', "arm.file", "missing required key"),
    ],
)
def test_scenario_arm_table_errors(tmp_path: Path, table: str, key: str, words: str) -> None:
    from ftcarm.config.scenario import load_scenario

    urdf(tmp_path, branching())
    path = tmp_path / "s.toml"
    path.write_text(
        SCENARIO.format(arm="").replace("[simulation]", f"[arm]\n{table}\n[simulation]")
    )
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.source == str(path) and err.value.key == key, str(err.value)
    assert words in err.value.message and "\n" not in str(err.value)


HUGE = "1e308 1e308 1e308"


@pytest.mark.parametrize(
    ("edit", "words"),
    [  # each found by tests/test_fuzz_readers.py; was a RuntimeWarning (an error here)
        (lambda b: b.replace('axis xyz="0 0.6 0.8"', f'axis xyz="{HUGE}"'), None),
        (lambda b: b.replace(LINK.format("b", 0.5, 0.01), LINK.format("b", 0.5, "1e308")),
         "link 'b' <inertial> <inertia>: principal moments [0.015, 0.02, 1e+308] break"),
        (lambda b: b.replace(LINK.format("d", 0.3, 0.01), LINK.format("d", "1e308", 0.01))
         .replace(LINK.format("c", 0.7, 0.01), LINK.format("c", "1e308", 0.01)),
         "link 'c' <inertial>: must be finite"),  # c and d merged: 2e308 kg
    ],
)  # fmt: skip
def test_huge_numbers_give_a_model_or_one_line(tmp_path: Path, edit, words) -> None:
    path = urdf(tmp_path, edit(branching()))
    if words is None:
        model = from_urdf(path)
        np.testing.assert_allclose(model.joints[1].axis, np.full(3, 3**-0.5), rtol=0, atol=1e-15)
        return
    with pytest.raises(ConfigError) as err:
        from_urdf(path)
    assert words in str(err.value) and "\n" not in str(err.value)
