"""Fuzzing the data-file readers (issue 9): the shipped scenario, sweep spec and arm,
randomly mutated, either load or fail with one ConfigError that names a key; the
shipped URDFs, mutated as XML, load or fail with one ConfigError that names the file.

Nothing is simulated: loading is what is fuzzed. The mutations change a value's
type, put in huge, tiny, negative and non-finite numbers, long and empty lists,
odd strings, add unknown keys at any level, delete keys, and swap tables and
scalars. The examples are derandomized, so a CI failure reproduces locally;
``FTCARM_FUZZ_EXAMPLES=2000`` explores further.
"""

from __future__ import annotations

import copy
import datetime
import importlib.util
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftcarm.analysis.sweep import SweepSpec, phase_edges, run_parameters
from ftcarm.analysis.sweep_load import sweep_from_dict
from ftcarm.config.scenario import Scenario, scenario_from_dict
from ftcarm.errors import ConfigError
from ftcarm.model.dh import arm_from_dict
from ftcarm.model.toml import parse, toml_string
from tests.conftest import shipped

EXAMPLES = int(os.environ.get("FTCARM_FUZZ_EXAMPLES", "300"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


SCENARIO = shipped("scenarios", "paper")
SWEEP = shipped("sweeps", "paper-robustness")
ARM = shipped("arms", "paper")


def _richer(data: dict[str, Any], **tables: dict[str, Any]) -> dict[str, Any]:
    """``data`` with the keys it leaves out (valid values), so mutations reach their checks."""
    out = copy.deepcopy(data)
    for name, extra in tables.items():
        out.setdefault(name, {}).update(copy.deepcopy(extra))
    return out


SCENARIOS = [
    SCENARIO,
    _richer(SCENARIO, metrics={"phases": [10.0, 20.0]}, controllers={
        "mine": {"type": "smc_rbf", "lambda": 40.0,
                 "rbf": {"centers": "lhs", "spread": 0.3, "law": "printed"}}}),
]  # fmt: skip
SWEEPS = [
    SWEEP,
    _richer(SWEEP, parameters={
        "mass_scale": {"dist": "loguniform", "low": 0.8, "high": 1.25}, "k_scale": 1.0,
        "eta_scale": {"dist": "fixed", "value": 1.0},
        "lambda_scale": {"dist": "grid", "values": [0.9, 1.1]},
        "sample_time": {"dist": "grid", "values": [0.01, 0.02]}}),
]  # fmt: skip

# --------------------------------------------------------------------------- values

# Words the readers know, so that a mutation sometimes gets past the first check.
WORDS = ["paper", "smc", "smc_rbf", "friction", "efficiency", "cosine_line", "rosw2", "ros2",
         "ros34pw2", "consistent", "printed", "grid", "lhs", "uniform", "loguniform", "fixed",
         "paper-robustness", "alpha", "friction_onset", "efficiency_onset", "friction_scale",
         "mass_scale", "k_scale", "lambda_scale", "eta_scale", "sample_time"]  # fmt: skip
ODD_TEXT = ["", " ", "\x00", "a\nb", "\t\r", "\x7f", "é", "\u202e", "\U0001f4a5", "/", "\\",
            ".", "..", "../../etc/passwd", "~", "C:\\x", "nan", "inf", "-1", "1e999",
            "x" * 300, "y" * 5000, "paper.toml", "scenarios/paper"]  # fmt: skip
SPECIAL_NUMBERS = [0, -0.0, 1, -1, 0.5, -0.5, 2, 10, 100, 1e-300, 5e-324, -5e-324, 1e300,
                   1e308, -1e308, 2**53 + 1, 2**63 - 1, 2**63, -(2**63) - 1, 2**64 + 1,
                   10**400, -(10**400), math.nan, math.inf, -math.inf]  # fmt: skip

strings = st.sampled_from(WORDS + ODD_TEXT) | st.text(max_size=12)
numbers = st.sampled_from(SPECIAL_NUMBERS) | st.integers() | st.floats()
moments = st.datetimes() | st.dates() | st.times()  # TOML has dates and times too
scalars = numbers | strings | st.booleans() | moments
# Key names the readers know (any level), and others.
KNOWN_KEYS = ["name", "description", "arm", "seed", "simulation", "plant", "reference",
              "faults", "metrics", "controllers", "kind", "onset", "viscous", "coulomb", "psi",
              "alpha", "phases", "type", "lambda", "eta", "k", "rbf", "neurons", "centers",
              "scenario", "runs", "chunk", "parameters", "dist", "value", "values", "low",
              "high", "joints", "gravity", "tool", "mass", "inertia", "com", "a", "d",
              "friction_onset", "efficiency_onset", "friction_scale", "mass_scale",
              "lambda_scale", "eta_scale", "k_scale", "sample_time"]  # fmt: skip
keys = st.sampled_from([*KNOWN_KEYS, "extra", "", "a.b", "x\ny", "\u2028"]) | st.text(max_size=8)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(keys, inner, max_size=3),
    max_leaves=8,
) | st.sampled_from([[], {}, [0.1] * 10_000, [{}] * 50, list(range(1000))]).map(copy.deepcopy)


# --------------------------------------------------------------------------- mutations


def _paths(node: Any, path: tuple = ()) -> list[tuple]:
    """Every path into ``node`` (dict keys and list indices), the root included."""
    out = [path]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*path, k))
    elif isinstance(node, list) and len(node) <= 20:
        for i, v in enumerate(node):
            out += _paths(v, (*path, i))
    return out


def _at(data: Any, path: tuple) -> Any:
    for p in path:
        data = data[p]
    return data


def _like(node: Any) -> st.SearchStrategy:
    """Values of ``node``'s own type, which get past the type checks to the next ones."""
    if isinstance(node, (bool, int, float)):
        return numbers
    if isinstance(node, str):
        return strings
    if isinstance(node, list):  # the same elements, fewer or more of them, or other numbers
        cut = st.integers(0, len(node) + 2).map(lambda k: copy.deepcopy((node * 2)[:k]))
        return cut | st.lists(numbers, max_size=6)
    return st.just(copy.deepcopy(node))


@st.composite
def _mutation(draw: st.DrawFn, data: Any) -> None:
    """Apply one random mutation to ``data`` in place."""
    path = draw(st.sampled_from(_paths(data)))
    node = _at(data, path)
    ops = ["add"] if not path else ["replace", "like", "like", "delete", "add", "scale", "grow"]
    op = draw(st.sampled_from(ops))
    number = isinstance(node, (int, float)) and not isinstance(node, bool)
    if op == "add" or (op == "grow" and not isinstance(node, (list, dict))):
        if isinstance(node, dict):
            node[draw(keys)] = draw(values)
            return
        if isinstance(node, list):
            node.append(draw(values))
            return
        op = "replace"
    parent, last = _at(data, path[:-1]), path[-1]
    if op == "replace":
        parent[last] = draw(values)
    elif op == "like" or (op == "scale" and not number):
        parent[last] = draw(_like(node))
    elif op == "delete":
        del parent[last]
    elif op == "scale":
        factor = draw(st.sampled_from([-1, 0, 1e-300, 1e-9, 0.5, 2, 1e9, 1e300, math.nan]))
        try:
            parent[last] = node * factor
        except OverflowError:  # a huge int times a float
            parent[last] = math.inf
    elif isinstance(node, list):  # grow
        node.extend(copy.deepcopy(node) * draw(st.sampled_from([1, 2, 10])))
    elif node:  # grow a table: one of its entries again, under another name
        k = draw(st.sampled_from(sorted(node, key=str)))
        node[f"{k}_copy"] = copy.deepcopy(node[k])


@st.composite
def mutated(draw: st.DrawFn, originals: list[dict], kind: str, most: int = 3) -> dict:
    data = copy.deepcopy(draw(st.sampled_from(originals)))
    for _ in range(draw(st.integers(1, most))):
        draw(_mutation(data))
    return data


# --------------------------------------------------------------------------- TOML out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return repr(v) if math.isfinite(v) else "inf" if v > 0 else "-inf"
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (datetime.date, datetime.time)):  # datetime is a date
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{toml_string(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(data: dict[str, Any]) -> str:
    """``data`` as TOML text, every table inline (tomllib reads it back as ``data``)."""
    return "".join(f"{toml_string(k)} = {_toml_value(v)}\n" for k, v in data.items())


def _write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(to_toml(data), encoding="utf-8")
    return path


def test_the_starting_points_load_and_the_toml_writer_round_trips_them(tmp_path):
    for data in (*SCENARIOS, *SWEEPS, ARM):
        assert parse("x", to_toml(data)) == data
    for data in SCENARIOS:
        scenario_from_dict(data, "s.toml")
    for data in SWEEPS:
        assert len(sweep_from_dict(data, "w.toml").hash) == 16
    _write(tmp_path / "base.toml", SCENARIOS[1])
    sweep_from_dict({**SWEEPS[1], "scenario": "base.toml"}, "w.toml", tmp_path)
    arm_from_dict(ARM, "a.toml")


# --------------------------------------------------------------------------- the fuzz


def _refused_cleanly(exc: ConfigError) -> None:
    # A file of another kind is the one error about the whole file (no key);
    # three mutations cannot turn one kind into another, but the rule is general.
    whole_file = exc.message.startswith("this is ")
    assert exc.key or whole_file, f"ConfigError without a key: {exc}"
    assert "\n" not in str(exc) and "\r" not in str(exc), repr(str(exc))


@FUZZ
@given(data=mutated([ARM], "arm"))
def test_fuzz_arm_reader(data):
    try:
        arm = arm_from_dict(data, "fuzz-arm.toml")
    except ConfigError as exc:
        _refused_cleanly(exc)
        return
    assert arm.dh is not None


@FUZZ
@given(data=mutated(SCENARIOS, "scenario"), arm=st.none() | mutated([ARM], "arm", most=1))
def test_fuzz_scenario_reader(tmp_path, data, arm):
    if arm is not None:  # a mutated arm file next to the scenario
        _write(tmp_path / "arm.toml", arm)
        data["arm"] = "arm.toml"
    try:
        sc = scenario_from_dict(data, "fuzz-scenario.toml", tmp_path)
    except ConfigError as exc:
        _refused_cleanly(exc)
        return
    assert isinstance(sc, Scenario)
    T = sc.simulation.duration
    assert all(0.0 <= p.t0 < p.t1 <= T for p in sc.phases())


@FUZZ
@given(
    data=mutated(SWEEPS, "sweep"),
    base=st.none() | mutated(SCENARIOS, "scenario", most=2),
)
def test_fuzz_sweep_reader(tmp_path, data, base):
    if base is not None:  # the base scenario mutated too, in a file next to the spec
        _write(tmp_path / "base.toml", base)
        data["scenario"] = "base.toml"
    try:
        spec = sweep_from_dict(data, "fuzz-sweep.toml", tmp_path)
    except ConfigError as exc:
        _refused_cleanly(exc)
        return
    assert isinstance(spec, SweepSpec)
    assert len(spec.hash) == 16
    run_parameters(spec, 0)
    edges = phase_edges(spec.base)
    assert edges == sorted(edges)


# --------------------------------------------------------------------------- URDF files

URDF_EXAMPLES = max(20, EXAMPLES // 5)  # a URDF read costs ~30 ms: a few seconds in all
URDF_FUZZ = settings(FUZZ, max_examples=URDF_EXAMPLES)
URDFS = {name: Path(str(resources.files("ftcarm") / "arms" / f"{name}.urdf")) for name in
         ("ur5", "panda")}  # fmt: skip
BAD_ATTRIBUTES = ["nan", "NaN", "-1", "-0.5", "0", "-0", "inf", "-inf", "1e999", "1e308",
                  "-1e308", "1e-320", "", " ", "abc", "1 2", "1 2 3 4", "nan 0 0", "0 0 0",
                  "1e308 1e308 1e308", "\u00e9", "screw", "prismatic", "floating", "planar",
                  "fixed", "continuous", "revolute", "base_link", "tool0", "panda_link0",
                  "panda_hand", "shoulder_link"]  # fmt: skip


XML_TEXT = st.text(st.characters(exclude_categories=("Cc", "Cs")), max_size=6)


@st.composite
def mutated_urdf(draw: st.DrawFn) -> tuple[str, str]:
    """``(built-in name, URDF text)``: a shipped URDF with 1-3 mutations of its elements and
    attributes (delete, duplicate, a bad or borrowed value, a deleted attribute), or its
    text cut or broken (not XML)."""
    from lxml import etree

    name = draw(st.sampled_from(sorted(URDFS)))
    root = etree.parse(str(URDFS[name])).getroot()
    for _ in range(draw(st.integers(1, 3))):
        elements = [el for el in root.iter() if el is not root and isinstance(el.tag, str)]
        el = draw(st.sampled_from(elements))
        op = draw(st.sampled_from(["delete", "duplicate", "value", "value", "value", "drop"]))
        if op == "delete":
            el.getparent().remove(el)
        elif op == "duplicate":
            el.addnext(copy.deepcopy(el))
        elif el.attrib:
            attr = draw(st.sampled_from(sorted(el.attrib)))
            if op == "drop":
                del el.attrib[attr]
            else:
                el.set(attr, draw(st.sampled_from(BAD_ATTRIBUTES) | XML_TEXT))
    text = etree.tostring(root, encoding="unicode")
    broken = draw(st.sampled_from(["no", "no", "no", "cut", "junk"]))
    if broken != "no":
        at = draw(st.integers(0, len(text)))
        text = text[:at] if broken == "cut" else text[:at] + "<&" + text[at:]
    return name, text


@pytest.mark.skipif(importlib.util.find_spec("yourdfpy") is None, reason="needs yourdfpy")
@URDF_FUZZ
@given(case=mutated_urdf(), options=st.booleans())
def test_fuzz_urdf_reader(tmp_path, case, options):
    """Mutated shipped URDFs load or give one ConfigError line naming the file (with and
    without the built-in's tip and lock, so that mutations reach the checks behind them)."""
    from ftcarm.model.catalog import builtin_urdf_spec
    from ftcarm.model.loader import load_arm
    from ftcarm.model.tree import ArmModel

    name, text = case
    path = tmp_path / f"{name}.urdf"
    path.write_text(text, encoding="utf-8")
    _, tip, lock = builtin_urdf_spec(name)
    kwargs = {"tip": tip, "lock": lock} if options else {}
    try:
        model = load_arm(path, **kwargs)
    except ConfigError as exc:
        assert exc.source == str(path), str(exc)
        assert "\n" not in str(exc) and "\r" not in str(exc), repr(str(exc))
        return
    assert isinstance(model, ArmModel)
