"""Data-file readers: one regression test per defect that the fuzzer
(tests/test_fuzz_readers.py) or issue 9 found. Loading only, nothing simulated."""

from __future__ import annotations

import copy
import dataclasses
import math
from importlib import resources
from typing import Any

import pytest

from ftcarm import load_arm
from ftcarm.analysis.sweep import load_sweep
from ftcarm.analysis.sweep_load import sweep_from_dict
from ftcarm.cli import main
from ftcarm.config.scenario import load_scenario, scenario_from_dict
from ftcarm.errors import ConfigError
from ftcarm.model.dh import arm_from_dict, dh_arm
from ftcarm.model.toml import parse, toml_string
from tests.conftest import shipped

SCENARIO = shipped("scenarios", "paper")
SWEEP = shipped("sweeps", "paper-robustness")
ARM = shipped("arms", "paper")


def _scenario(**changes: Any) -> dict[str, Any]:
    """The paper scenario as a dict, ``changes`` applied by dotted key ("a.b": value)."""
    data = copy.deepcopy(SCENARIO)
    for dotted, value in changes.items():
        *path, last = dotted.split("__")
        node = data
        for p in path:
            node = node[int(p)] if isinstance(node, list) else node[p]
        node[last] = value
    return data


def _refused(data: dict[str, Any], key: str, reader=scenario_from_dict, **kw: Any) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        reader(data, "bad.toml", **kw)
    err = info.value
    assert err.key == key, str(err)
    assert "\n" not in str(err) and len(str(err).splitlines()) == 1, repr(str(err))
    return err


# --------------------------------------------------------------------------- Reader


@pytest.mark.parametrize(
    ("dotted", "key"),
    [("seed", "seed"), ("simulation__max_speed", "simulation.max_speed"),
     ("reference__center", "reference.center[1]")],
)  # fmt: skip
def test_integer_beyond_64_bits_is_refused_not_overflow(dotted, key):
    # was: OverflowError (int too large to convert to float) from math.isfinite
    err = _refused(_scenario(**{dotted: 10**400}), key)
    assert "64 bits" in err.message


def test_integer_beyond_64_bits_in_a_sweep(tmp_path):
    data = {**copy.deepcopy(SWEEP), "chunk": 2**64}
    _refused(data, "chunk", sweep_from_dict)


def test_integer_too_long_for_python_in_a_file(tmp_path):
    # was: ValueError (int max str digits) from tomllib, not a TOMLDecodeError
    path = tmp_path / "long.toml"
    path.write_text("seed = " + "1" * 5000 + "\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.source == str(path) and "\n" not in str(info.value)


def test_huge_integer_in_a_message_does_not_fail_to_print():
    # was: ValueError from repr() of an int of more than 4300 digits
    err = _refused(_scenario(description=10**5000), "description")
    assert "too large to show" in err.message


def test_long_value_in_a_message_is_shortened():
    err = _refused(_scenario(description=[0.1] * 10_000), "description")
    assert len(str(err)) < 200


@pytest.mark.parametrize("name", ["x" * 300, "y" * 5000])
def test_too_long_file_name_is_no_such_file(tmp_path, name):
    # was: OSError (File name too long) from Path.is_file
    _refused(_scenario(arm=name), "arm", base=tmp_path)
    _refused({**copy.deepcopy(SWEEP), "scenario": name}, "scenario", sweep_from_dict,
             base_dir=tmp_path)  # fmt: skip
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(name)


@pytest.mark.parametrize(
    ("where", "name", "key"),
    [((), "", '""'),  # was: key "" (no key at all) and the line "bad.toml: unknown key"
     (("simulation",), "a\nb", 'simulation."a\\nb"'),  # was: a line break in the message
     (("simulation",), "a.b", 'simulation."a.b"'),
     (("faults", 0), "\u2028", 'faults[1]."\\u2028"'),
     (("controllers",), "my ctrl", 'controllers."my ctrl".type')],
)  # fmt: skip
def test_odd_key_names_are_quoted_on_one_line(where, name, key):
    data = _scenario()
    node = data
    for p in where:
        node = node[p]
    node[name] = {} if where == ("controllers",) else 1.0
    _refused(data, key)


@pytest.mark.parametrize("text", ["\u2028", "\u2029", "\x85", "\u202e", "a\x1fb", "\U0001f4a5"])
def test_toml_string_escapes_what_would_break_a_line_and_round_trips(text):
    quoted = toml_string(text)
    assert quoted.isprintable()
    assert len(quoted.splitlines()) == 1
    assert parse("x", f"a = {quoted}\n") == {"a": text}


# --------------------------------------------------------------------------- reference


@pytest.mark.parametrize(
    ("dotted", "value", "why"),
    [("reference__frequency", 1e308, "out of reach"),  # was: RuntimeWarning (invalid, cos)
     ("reference__amplitude", 1e308, "out of reach"),  # was: RuntimeWarning (overflow, IK)
     ("reference__center", [0.38, 0.0, 1e300], "out of reach"),
     ("reference__frequency", 1e154, "acceleration is not finite")],  # was: accepted
)  # fmt: skip
def test_overflowing_reference_is_refused_without_warnings(dotted, value, why):
    err = _refused(_scenario(**{dotted: value}), "reference")
    assert why in err.message


# --------------------------------------------------------------------------- arm


def _arm_with(**joint0: Any) -> dict[str, Any]:
    data = copy.deepcopy(ARM)
    data["joints"][0].update(joint0)
    return data


def test_huge_negative_inertia_is_reported_as_it_is():
    # was: RuntimeWarning (overflow) from np.round in the message
    err = _refused(
        _arm_with(inertia=[-1e308, 1.0, 1.0, 0, 0, 0]), "joints[1].inertia", arm_from_dict
    )
    assert "not positive definite" in err.message and "-1e+308" in err.message


def test_huge_inertia_checks_the_triangle_inequality_without_overflow():
    # was: RuntimeWarning (overflow in I1 + I2)
    arm = arm_from_dict(_arm_with(inertia=[1e308, 1e308, 1e308, 0, 0, 0]), "big.toml")
    assert arm.dh is not None


@pytest.mark.parametrize("field", ["mass", "armature", "inertia"])
def test_arm_with_infinite_values_is_refused(field):
    # was: accepted (only the TOML reader checked finiteness; a scaled arm overflows)
    paper = load_arm("paper")
    j = paper.dh.joints[0]
    value = (math.inf, *j.inertia[1:]) if field == "inertia" else math.inf
    joints = [dataclasses.replace(j, **{field: value}), *paper.dh.joints[1:]]
    with pytest.raises(ConfigError) as info:
        dh_arm("inf", joints)
    assert info.value.key == f"joints[1].{field}" and info.value.message == "must be finite"


# --------------------------------------------------------------------------- plant mass_scale


@pytest.mark.parametrize("scale", [1e308, 1e-320])
def test_mass_scale_that_breaks_the_plant_arm_names_mass_scale(scale):
    # was: 1e308 accepted (infinite plant masses); 1e-320 refused as the arm file's inertia
    err = _refused(_scenario(plant__mass_scale=scale), "plant.mass_scale")
    assert err.source == "bad.toml" and "plant arm" in err.message


@pytest.mark.parametrize(
    "value",
    [1e308, {"dist": "uniform", "low": 1e-320, "high": 1.0},
     {"dist": "loguniform", "low": 0.5, "high": 1e308}, {"dist": "grid", "values": [1.0, 1e-320]}],
)  # fmt: skip
def test_sweep_mass_scale_that_breaks_the_plant_arm_names_the_parameter(value):
    # was: a ConfigError on the arm file's joints[0] (run 0), or nothing (another run)
    data = copy.deepcopy(SWEEP)
    data["parameters"]["mass_scale"] = value
    err = _refused(data, "parameters.mass_scale", sweep_from_dict)
    assert err.source == "bad.toml"


# --------------------------------------------------------------------------- issue 9: 3a-3c


@pytest.mark.parametrize("chunk", [0, -1])
def test_sweep_chunk_must_be_at_least_one(chunk):
    # was: chunk = 0 accepted as "automatic"
    err = _refused({**copy.deepcopy(SWEEP), "chunk": chunk}, "chunk", sweep_from_dict)
    assert err.message == f"must be >= 1, got {chunk}"


def test_sweep_chunk_absent_is_automatic_and_one_is_kept():
    assert sweep_from_dict(copy.deepcopy(SWEEP), "ok.toml").chunk is None
    assert sweep_from_dict({**copy.deepcopy(SWEEP), "chunk": 1}, "ok.toml").chunk == 1


@pytest.mark.parametrize(("i", "onset"), [(0, 30.5), (1, 1e300)])
def test_fault_onset_after_the_run_is_refused(i, onset):
    # was: accepted; the fault never acted
    err = _refused(_scenario(**{f"faults__{i}__onset": onset}), f"faults[{i + 1}].onset")
    assert "would never act" in err.message


def test_fault_onset_at_the_end_of_the_run_is_kept():
    # the sweeps' onset ranges end at the duration too: "no fault within the run"
    sc = scenario_from_dict(_scenario(faults__1__onset=30.0), "ok.toml")
    assert sc.faults[1].onset == 30.0


@pytest.mark.parametrize(
    ("phases", "i"),
    [([0.0, 10.0], 0), ([10.0, 30.0], 1), ([10.0, 45.0], 1), ([-1.0], 0),  # were dropped
     ([10.0, 10.0], 1), ([20.0, 10.0], 1)],  # an empty window; decreasing
)  # fmt: skip
def test_phase_boundaries_outside_the_run_or_not_increasing_are_refused(phases, i):
    _refused(_scenario(metrics={"phases": phases}), f"metrics.phases[{i + 1}]")


def test_phase_boundaries_inside_the_run_are_used():
    sc = scenario_from_dict(_scenario(metrics={"phases": [5.0, 25.0]}), "ok.toml")
    assert [(p.t0, p.t1) for p in sc.phases()] == [(0, 5), (5, 25), (25, 30)]


FILES = {"arm": ("arms", "paper"), "scenario": ("scenarios", "paper"),
         "sweep": ("sweeps", "paper-robustness")}  # fmt: skip
LOADERS = {"arm": load_arm, "scenario": load_scenario, "sweep": load_sweep}
EXPECTED = {
    "arm": 'this is an arm file, not {what} (ftcarm arm show {path}, or arm = "{path}" in a '
    "scenario)",
    "scenario": "this is a scenario file, not {what} (ftcarm run {path})",
    "sweep": "this is a sweep spec, not {what} (ftcarm sweep {path})",
}
WHAT = {"arm": "an arm file", "scenario": "a scenario file", "sweep": "a sweep spec"}
MIXES = [(given, wanted) for given in FILES for wanted in FILES if given != wanted]


def _copy(tmp_path, kind: str):
    folder, name = FILES[kind]
    path = tmp_path / "my.toml"
    path.write_text((resources.files("ftcarm") / folder / f"{name}.toml").read_text("utf-8"))
    return path


@pytest.mark.parametrize(("given", "wanted"), MIXES, ids=[f"{g}-as-{w}" for g, w in MIXES])
def test_a_file_of_another_kind_says_what_it_is(tmp_path, given, wanted):
    # was: "unknown key" errors about the first key that the other reader does not know
    path = _copy(tmp_path, given)
    with pytest.raises(ConfigError) as info:
        LOADERS[wanted](path)
    expected = EXPECTED[given].format(what=WHAT[wanted], path=path)
    assert str(info.value) == f"{path}: {expected}"


@pytest.mark.parametrize(
    ("given", "argv"),
    [("scenario", ["arm", "show"]), ("arm", ["run", "--no-figures", "--out", "OUT"]),
     ("scenario", ["sweep", "--out", "OUT"]), ("sweep", ["run", "--no-figures", "--out", "OUT"])],
)  # fmt: skip
def test_cli_file_of_another_kind_is_one_line(tmp_path, capsys, given, argv):
    path = _copy(tmp_path, given)
    out = tmp_path / "out"
    assert main([str(out) if a == "OUT" else a for a in argv] + [str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"ftcarm: error: {path}: this is "), err
    assert not out.exists()


def test_a_scenario_named_as_the_arm_of_a_scenario(tmp_path):
    # an error inside an existing arm file names that file (as a TOML syntax error there
    # does, whose line is that file's), not the scenario's arm key
    path = _copy(tmp_path, "scenario")
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(_scenario(arm=str(path)), "bad.toml")
    assert (info.value.source, info.value.key) == (str(path), "")
    assert info.value.message.startswith("this is a scenario file, not an arm file (ftcarm run ")


def test_files_of_unclear_kind_get_the_usual_errors():
    # keys of two kinds (a scenario with a stray runs key): the reader names the key
    _refused({**_scenario(), "runs": 3}, "runs")
    _refused({"name": "x"}, "joints", arm_from_dict)
