"""The arm data file: the paper arm's numbers, validation errors, CLI, round trip.

A bad file must fail when it is read (a model is validated when it is built),
with one line that names the file and the dotted key; the CLI turns that line
into ``ftcarm: error: ...`` and exit status 2.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import subprocess
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftcarm import ConfigError, dh_arm, load_arm
from ftcarm.cli import main
from ftcarm.model.tree import ArmModel
from tests.conftest import FAULT_KINDS

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

R_CYLINDER = 0.03
PAPER_TEXT = (resources.files("ftcarm") / "arms" / "paper.toml").read_text(encoding="utf-8")
PAPER = tomllib.loads(PAPER_TEXT)


# ------------------------------------------------------------------ helpers
def toml_value(value: Any) -> str:
    """A TOML literal for the few value types arm files use (and some they must not)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML literal for {value!r}")


def dump_arm(data: dict[str, Any]) -> str:
    """An arm dict as TOML: top-level keys, then one [[joints]] table per joint."""
    joints = data.get("joints")
    tables = isinstance(joints, list) and joints and all(isinstance(j, dict) for j in joints)
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not (k == "joints" and tables)]
    for joint in joints if tables else []:
        lines += ["", "[[joints]]"] + [f"{k} = {toml_value(v)}" for k, v in joint.items()]
    return "\n".join(lines) + "\n"


def write_arm(tmp_path: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    """The paper arm's file with ``edit`` applied to its parsed data."""
    data = copy.deepcopy(PAPER)
    edit(data)
    path = tmp_path / "arm.toml"
    path.write_text(dump_arm(data), encoding="utf-8")
    return path


def joint_set(i: int, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        data["joints"][i][key] = value

    return edit


def joint_del(i: int, key: str) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        del data["joints"][i][key]

    return edit


def top_set(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        data[key] = value

    return edit


def top_del(key: str) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        del data[key]

    return edit


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ftcarm", *args],
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=120,
        check=False,
    )


# (id, edit, dotted key, fragment of the message)
BAD_FILES = [
    ("negative-mass", joint_set(1, "mass", -2.0), "joints[2].mass", "must be > 0"),
    ("zero-mass", joint_set(0, "mass", 0.0), "joints[1].mass", "must be > 0"),
    ("nan-mass", joint_set(2, "mass", math.nan), "joints[3].mass", "must be finite"),
    ("negative-armature", joint_set(2, "armature", -0.1), "joints[3].armature", "must be >= 0"),
    ("missing-joint-key", joint_del(2, "a"), "joints[3].a", "missing required key"),
    ("missing-inertia", joint_del(3, "inertia"), "joints[4].inertia", "missing required key"),
    ("missing-name", top_del("name"), "name", "missing required key"),
    ("missing-joints", top_del("joints"), "joints", "missing required key"),
    ("no-joints", top_set("joints", []), "joints", "at least one joint"),
    ("joints-not-tables", top_set("joints", [1, 2]), "joints", "array of tables"),
    ("unknown-joint-key", joint_set(0, "colour", "red"), "joints[1].colour", "unknown key"),
    ("unknown-top-key", top_set("gravty", [0.0, 0.0, -9.81]), "gravty", "unknown key"),
    (
        "inertia-not-pd",
        joint_set(3, "inertia", [-0.001, 0.00105, 0.00105, 0.0, 0.0, 0.0]),
        "joints[4].inertia",
        "not positive definite",
    ),
    ("inertia-zero", joint_set(1, "inertia", [0.0] * 6), "joints[2].inertia", "positive definite"),
    (
        "inertia-off-diagonal-not-pd",
        joint_set(1, "inertia", [0.01, 0.01, 0.01, 0.02, 0.0, 0.0]),
        "joints[2].inertia",
        "not positive definite",
    ),
    (
        "inertia-triangle",
        joint_set(2, "inertia", [0.001, 0.001, 0.01, 0.0, 0.0, 0.0]),
        "joints[3].inertia",
        "triangle inequality",
    ),
    ("mass-string", joint_set(1, "mass", "heavy"), "joints[2].mass", "expected a number, got str"),
    ("d-bool", joint_set(0, "d", True), "joints[1].d", "expected a number, got bool"),
    ("com-length", joint_set(1, "com", [0.1, 0.0]), "joints[2].com", "expected 3 numbers"),
    (
        "inertia-element",
        joint_set(1, "inertia", [0.0009, 0.01545, "x", 0.0, 0.0, 0.0]),
        "joints[2].inertia[3]",
        "expected a number",
    ),
    ("inertia-length", joint_set(1, "inertia", [0.1, 0.1, 0.1]), "joints[2].inertia", "6 numbers"),
    ("gravity-length", top_set("gravity", [0.0, -9.81]), "gravity", "expected 3 numbers"),
    ("name-type", top_set("name", 3), "name", "expected a string"),
]
BAD_IDS = [case[0] for case in BAD_FILES]


# ------------------------------------------------------------------ the paper arm's data
def cylinder_inertia(m: float, length: float, axis: int) -> list[float]:
    """docs/paper.md §5: solid cylinder r = 0.03, axial m r²/2, transverse m (3 r² + L²)/12."""
    moments = [m * (3 * R_CYLINDER**2 + length**2) / 12] * 3
    moments[axis] = m * R_CYLINDER**2 / 2
    return [*moments, 0.0, 0.0, 0.0]


def test_paper_arm_matches_design() -> None:
    arm = load_arm("paper").dh
    d1, a2, a3, a4 = 0.30, 0.30, 0.25, 0.15
    np.testing.assert_array_equal(arm.dh[:, 0], [0.0, a2, a3, a4])
    np.testing.assert_array_equal(arm.dh[:, 1], [math.pi / 2, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(arm.dh[:, 2], [d1, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(arm.dh[:, 3], 0.0)
    np.testing.assert_array_equal(arm.masses, [3.0, 2.0, 1.5, 0.5])
    np.testing.assert_array_equal(arm.armatures, 0.1)
    np.testing.assert_array_equal(arm.gvec, [0.0, 0.0, -9.81])
    np.testing.assert_array_equal(arm.tool_point, 0.0)
    # COMs mid-length; frame i sits at the link's distal end. The column runs
    # along frame 1's y axis (the base z axis after the +pi/2 twist).
    np.testing.assert_allclose(
        arm.coms,
        [[0, -d1 / 2, 0], [-a2 / 2, 0, 0], [-a3 / 2, 0, 0], [-a4 / 2, 0, 0]],
        rtol=0,
        atol=1e-15,
    )


def test_paper_inertias_are_the_cylinder_formulas() -> None:
    """Recompute every inertia from mass, length and r = 0.03 (is the data file right?)."""
    joints = load_arm("paper").dh.joints
    expected = [
        cylinder_inertia(3.0, 0.30, axis=1),  # column, axis = frame 1's y
        cylinder_inertia(2.0, 0.30, axis=0),
        cylinder_inertia(1.5, 0.25, axis=0),
        cylinder_inertia(0.5, 0.15, axis=0),
    ]
    for joint, want in zip(joints, expected, strict=True):
        np.testing.assert_allclose(joint.inertia, want, rtol=1e-12, atol=0, err_msg=joint.name)


def test_paper_arm_facts() -> None:
    arm = load_arm("paper")
    assert arm.n == 4
    assert arm.total_mass == pytest.approx(7.0, abs=1e-12)
    assert [j.name for j in arm.joints] == ["yaw", "shoulder", "elbow", "wrist"]


def test_arm_is_frozen() -> None:
    arm = load_arm("paper")
    with pytest.raises(AttributeError):
        arm.name = "other"  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        arm.dh.masses[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        arm.arrays().mass[0] = 1.0


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(("edit", "key", "fragment"), [c[1:] for c in BAD_FILES], ids=BAD_IDS)
def test_bad_file_names_file_and_key(
    tmp_path: Path, edit: Callable[[dict[str, Any]], None], key: str, fragment: str
) -> None:
    path = write_arm(tmp_path, edit)
    with pytest.raises(ConfigError) as info:
        load_arm(path)
    err = info.value
    assert err.source == str(path)
    assert err.key == key
    assert fragment in err.message
    assert str(err) == f"{path}: {key}: {err.message}"
    assert "\n" not in str(err)


def test_toml_syntax_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(PAPER_TEXT.replace("mass = 2.0", "mass = 2.0 kg"), encoding="utf-8")
    with pytest.raises(ConfigError, match="TOML syntax error") as info:
        load_arm(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "line" in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError, match="no such file") as info:
        load_arm(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "paper" in str(info.value)  # lists the built-in names


def test_unknown_builtin_name() -> None:
    with pytest.raises(ConfigError, match=r"not a built-in name \(paper"):
        load_arm("no-such-arm")


def test_config_error_is_a_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        load_arm(write_arm(tmp_path, joint_set(1, "mass", -2.0)))


def test_from_joints_validates() -> None:
    good = load_arm("paper").dh.joints[1]
    bad = dataclasses.replace(good, inertia=(1.0, 1.0, 3.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"joints\[1\]\.inertia: .*triangle"):
        dh_arm("bad", [bad])


# ------------------------------------------------------------------ CLI
@pytest.mark.parametrize(("edit", "key", "fragment"), [c[1:] for c in BAD_FILES], ids=BAD_IDS)
def test_cli_bad_file_in_process(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    edit: Callable[[dict[str, Any]], None],
    key: str,
    fragment: str,
) -> None:
    path = write_arm(tmp_path, edit)
    assert main(["arm", "show", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1
    assert err.startswith(f"ftcarm: error: {path}: {key}: ")
    assert fragment in err


SUBPROCESS_CASES = ["negative-mass", "unknown-joint-key", "inertia-triangle", "mass-string"]


@pytest.mark.parametrize("case", [*SUBPROCESS_CASES, "syntax-error", "missing-file"])
def test_cli_bad_file_subprocess(tmp_path: Path, case: str) -> None:
    """The real entry point: exit status 2, one line on stderr, no traceback."""
    if case == "syntax-error":
        path = tmp_path / "broken.toml"
        path.write_text("name = \n", encoding="utf-8")
    elif case == "missing-file":
        path = tmp_path / "nowhere.toml"
    else:
        path = write_arm(tmp_path, BAD_FILES[BAD_IDS.index(case)][1])
    proc = run_cli("arm", "show", str(path))
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"ftcarm: error: {path}: ")
    assert "Traceback" not in proc.stderr


def test_cli_show_paper() -> None:
    proc = run_cli("arm", "show", "paper")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "total mass: 7 kg" in proc.stdout
    assert "#  4  wrist" in proc.stdout  # the joint table (no limits in a DH file)
    # What it prints after the facts is the arm file itself.
    data_text = proc.stdout.split("\n\n", 1)[1]
    assert tomllib.loads(data_text)["name"] == "paper"


def test_cli_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["arm", "list"]) == 0
    assert "paper" in capsys.readouterr().out.split()


# ------------------------------------------------------------------ round trip
def assert_same_arm(a: ArmModel, b: ArmModel) -> None:
    assert (a.name, a.description) == (b.name, b.description)
    assert [j.name for j in a.joints] == [j.name for j in b.joints]
    for field in ("dh", "masses", "coms", "inertias", "armatures", "gvec", "tool_point"):
        np.testing.assert_array_equal(getattr(a.dh, field), getattr(b.dh, field), err_msg=field)
    for x, y in zip(a.arrays(), b.arrays(), strict=True):
        np.testing.assert_array_equal(x, y)


def test_to_toml_round_trip(tmp_path: Path) -> None:
    arm = load_arm("paper")
    path = tmp_path / "again.toml"
    path.write_text(arm.to_toml(), encoding="utf-8")
    assert_same_arm(load_arm(path), arm)


def test_to_toml_round_trip_awkward_strings(tmp_path: Path) -> None:
    """Names and descriptions with quotes, apostrophes, backslashes, newlines, non-ASCII."""
    paper = load_arm("paper")
    joints = [dataclasses.replace(j, name=f"j\"{i}\\'s") for i, j in enumerate(paper.dh.joints)]
    arm = dh_arm(
        'it\'s "odd"',
        joints,
        gravity=(0.1, 0.0, -9.8),
        tool=(0.01, 0.0, 0.0),
        description="line one\nline two\ttabbed, §2, the paper's arm, C:\\path",
    )
    path = tmp_path / "odd.toml"
    path.write_text(arm.to_toml(), encoding="utf-8")
    assert_same_arm(load_arm(path), arm)


def test_to_toml_round_trip_numpy_scalars(tmp_path: Path) -> None:
    """Joint numbers that are numpy scalars (as arithmetic on arrays gives) write as TOML floats."""
    paper = load_arm("paper")
    joints = [
        dataclasses.replace(j, a=np.float64(j.a) * 1.1, mass=np.float64(j.mass) / 3.0)
        for j in paper.dh.joints
    ]
    arm = dh_arm("scaled", joints, paper.gravity_vector, paper.dh.tool)
    path = tmp_path / "scaled.toml"
    path.write_text(arm.to_toml(), encoding="utf-8")
    again = load_arm(path)
    assert again.dh.joints == arm.dh.joints  # exact: repr(float) round-trips every float
    assert_same_arm(again, arm)


# ------------------------------------------------------------------ every arm, one loader
README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
SNIPPET = re.search(r"^arm = ftcarm\.load_arm\(.*?^M, C, G = .*?$", README, re.M | re.S)
SHIPPED = Path(str(resources.files("ftcarm") / "arms"))
EVERY_ARM = {  # what load_arm gets -> whether the model keeps a DH table
    "paper": True,
    "ur5": False,
    "panda": False,
    str(SHIPPED / "paper.toml"): True,  # a DH file
    str(SHIPPED / "tree" / "ur5.toml"): False,  # a tree file
    str(SHIPPED / "ur5.urdf"): False,  # a URDF file (the whole tree)
}


@pytest.mark.parametrize("target", list(EVERY_ARM))
def test_readme_arm_snippet_on_every_arm(target: str) -> None:
    """The README's three lines run on every arm ``ftcarm.load_arm`` reads, with the same
    meaning of each call: G(q) is the torques (C dq + G = the bias forces), shapes (n, n),
    (n, n), (n,). Was: ``load_arm("ur5")`` refused (a DH name only), and a tree arm's
    ``gravity`` the gravity vector."""
    import ftcarm

    if target.endswith(".urdf"):
        pytest.importorskip("yourdfpy")
    assert SNIPPET is not None, "the README's arm lines moved"
    code = SNIPPET.group(0).replace('load_arm("paper")', f"load_arm({target!r})", 1)
    space: dict[str, Any] = {"np": np, "ftcarm": ftcarm}
    exec(code, space)
    arm, q, dq, M, C, G = (space[k] for k in ("arm", "q", "dq", "M", "C", "G"))
    assert type(arm) is ArmModel and (arm.dh is not None) == EVERY_ARM[target]
    n = arm.n
    assert (M.shape, C.shape, G.shape) == ((n, n), (n, n), (n,))
    np.testing.assert_allclose(C @ dq + G, arm.bias_forces(q, dq), rtol=0, atol=1e-9)
    np.testing.assert_allclose(G, arm.bias_forces(q, np.zeros(n)), rtol=0, atol=1e-12)
    assert len(arm.gravity_vector) == 3 and len(arm.names) == n
    assert set(arm.limits()) == {"lower", "upper", "velocity", "effort", "damping", "friction"}


NO_YOURDFPY = 'reading a URDF file needs yourdfpy: pip install "ftcarm[urdf]"'


def block_yourdfpy(monkeypatch: pytest.MonkeyPatch) -> Path:
    """``import yourdfpy`` fails from here on, as without the urdf extra; the shipped UR5."""
    monkeypatch.setitem(sys.modules, "yourdfpy", None)
    return SHIPPED / "ur5.urdf"


def test_urdf_without_yourdfpy_is_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    """Was: an ImportError traceback."""
    from ftcarm.config.scenario import load_scenario

    path = block_yourdfpy(monkeypatch)
    with pytest.raises(ConfigError) as err:
        load_arm(path)
    assert str(err.value) == f"{path}: {NO_YOURDFPY}"
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'name = "s"\narm = "{path}"\n[controllers.pd_g]\n')
    with pytest.raises(ConfigError) as err:
        load_scenario(scenario)
    assert str(err.value).startswith(f"{path}: ") and 'pip install "ftcarm[urdf]"' in str(err.value)


@pytest.mark.parametrize("command", [["arm", "show"], ["run", "--no-figures", "--out", "OUT"]])
def test_cli_urdf_without_yourdfpy(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path, command
) -> None:
    path = block_yourdfpy(monkeypatch)
    target = path
    if command[0] == "run":
        target = tmp_path / "s.toml"
        target.write_text(f'name = "s"\n[arm]\nfile = "{path}"\n[controllers.pd_g]\n')
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in command]
    assert main([*argv, str(target)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1, err
    assert err == f"ftcarm: error: {path}: {NO_YOURDFPY}\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["paper", "ur5"])
@pytest.mark.parametrize("scale", [-1.0, 0.0, math.nan, math.inf, 1e308])
def test_an_invalid_scaled_arm_is_a_config_error_on_a_joint(name: str, scale: float) -> None:
    """``arm.scaled(s)`` (both classes: the plant of ``mass_scale``) refuses what is no arm
    with a ConfigError naming the first joint's field, from 1, which a caller re-labels
    (``plant.mass_scale``, as ``ftcarm.config.scenario`` does); never another exception."""
    arm = load_arm(name)
    with pytest.raises(ConfigError) as err:
        arm.scaled(scale)
    assert err.value.key == "joints[1].mass", str(err.value)
    assert err.value.source == arm.source and "\n" not in str(err.value)
    bigger = arm.scaled(2.0)
    assert bigger.name == f"{name}*2" and bigger.total_mass == pytest.approx(2 * arm.total_mass)


@pytest.mark.parametrize("target", list(EVERY_ARM))
def test_every_function_that_takes_an_arm_takes_every_loaded_arm(target: str) -> None:
    """What ``ftcarm.load_arm`` returns goes wherever an arm goes: the joint reference, the
    gain rule and a controller, the payload fault, the observer, the Radau oracle, the MJCF
    of the MuJoCo plant, a Scenario (its mass_scale plant)."""
    from ftcarm import Scenario
    from ftcarm.analysis.diagnosis import momentum_residual
    from ftcarm.components.controllers import rules
    from ftcarm.components.faults.payload import with_payload
    from ftcarm.components.reference import JointSine, joint_reference
    from ftcarm.oracles.radau import PlantODE
    from ftcarm.sim.controller import Controller
    from ftcarm.sim.mujoco_plant import mjcf
    from ftcarm.sim.sampled_loop import FaultSchedule

    if target.endswith(".urdf"):
        pytest.importorskip("yourdfpy")
    arm = load_arm(target)
    n, ts = arm.n, 0.01
    ref = JointSine((0.0,) * n, (0.1,) * n, (0.5,) * n, (0.0,) * n)  # center, amplitude, f, phase
    jref = joint_reference(arm, ref, np.arange(50) * ts)
    params = rules.derived_params("pd_g", rules.arm_scale(arm, jref.q, ts))
    ctrl = Controller(arm, params, ts, fault_kinds=FAULT_KINDS)
    at0 = (jref.q[0], jref.dq[0], jref.ddq[0])
    tau, _, _ = ctrl.step(0.0, jref.q[0], jref.dq[0], at0, ctrl.initial_state())
    np.testing.assert_allclose(tau, arm.gravity(jref.q[0]), rtol=0, atol=1e-9)  # PD + G at rest
    assert with_payload(arm, 1.0).total_mass == pytest.approx(arm.total_mass + 1.0)
    G = np.tile(arm.gravity(jref.q[0]), (50, 1))
    assert momentum_residual(arm, jref.q, jref.dq, G, ts).shape == (50, n)
    ode = PlantODE(arm, FaultSchedule([], n, ts))
    assert ode(0.0, np.zeros(2 * n)).shape == (2 * n,)
    assert mjcf(arm).count("<joint ") == n
    sc = Scenario("any", arm, ref, (), {"pd_g": params}, mass_scale=1.5)
    assert sc.plant_arm.total_mass == pytest.approx(1.5 * arm.total_mass)
