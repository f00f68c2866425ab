"""Resolved scenario and sweep files: written, loaded back, equal field by field, same numbers.

The comparison walks every init field of every dataclass (``source`` aside:
it names where a scenario was read from); floats compare by ``repr``, so
``-0.0`` and ``0.0`` differ. :func:`everything` sets every field that has a
default to something else (checked), so a field the writer dropped would load
as its default and fail the round trip.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftcarm import __version__, load_arm
from ftcarm.analysis.resolved import scenario_files, sweep_files
from ftcarm.analysis.sweep import Fixed, Grid, LogUniform, SweepSpec, Uniform, load_sweep
from ftcarm.components.controllers import RBFParams, SMCParams
from ftcarm.components.faults import Efficiency, Friction
from ftcarm.components.reference import CosineLine
from ftcarm.config.scenario import Scenario, Simulation, load_scenario
from ftcarm.model.dh import DHArm, Joint, dh_arm
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario

SCENARIO_CLASSES = (Scenario, Simulation, CosineLine, Friction, Efficiency, SMCParams, RBFParams)
ARM_CLASSES = (DHArm, Joint)  # what a DH file sets; the model derives the rest
SWEEP_CLASSES = (SweepSpec, Fixed, Uniform, LogUniform, Grid)


def data(obj: Any, seen: set[tuple[str, str]]) -> Any:
    """``obj`` as plain data, every init field but ``source``; records ``(class, field)``."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        names = [f.name for f in dataclasses.fields(obj) if f.init and f.name != "source"]
        seen.update((type(obj).__name__, name) for name in names)
        return [type(obj).__name__, *([name, data(getattr(obj, name), seen)] for name in names)]
    if isinstance(obj, dict):  # as pairs: the order counts (the first controller is the baseline)
        return [[key, data(value, seen)] for key, value in obj.items()]
    if isinstance(obj, (list, tuple)):
        return [data(value, seen) for value in obj]
    if isinstance(obj, float):
        return repr(float(obj))
    assert obj is None or isinstance(obj, (bool, int, str)), type(obj)
    return obj


def every_field(classes: tuple[type, ...]) -> set[tuple[str, str]]:
    return {
        (cls.__name__, f.name)
        for cls in classes
        for f in dataclasses.fields(cls)
        if f.init and f.name != "source"
    }


def assert_same(a: Any, b: Any, classes: tuple[type, ...]) -> None:
    """``a`` and ``b`` equal in every field, and every field of ``classes`` was compared."""
    seen: set[tuple[str, str]] = set()
    assert data(a, seen) == data(b, seen)
    assert seen >= every_field(classes)


def write(files: dict[str, str], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    return folder


def reload(sc: Scenario, folder: Path) -> Scenario:
    return load_scenario(write(scenario_files(sc), folder) / "scenario.toml")


def everything(tmp_path: Path) -> Scenario:
    """A scenario with every option away from its default: its own arm file, faults, gains."""
    text = (resources.files("ftcarm") / "arms" / "paper.toml").read_text(encoding="utf-8")
    edits = {'name = "paper"': 'name = "paper-copy"', 'description = "': 'description = "copy: ',
             "-9.81]": "-9.80665]", "tool = [0.0, 0.0, 0.0]": "tool = [0.02, -0.0, 0.0]",
             "offset = 0.0": "offset = 0.125", "armature = 0.1": "armature = 0.0625",
             "mass = 3.0": "mass = 3.3"}  # fmt: skip
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new)
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "copy.toml").write_text(text, encoding="utf-8")
    arm = load_arm(tmp_path / "arms" / "copy.toml")

    rbf = RBFParams(neurons=7, width=3.5, gain=0.25, leakage=0.05, law="printed",
                    centers="lhs", center_value=0.25, spread=0.125)  # fmt: skip
    psi = (0.05, 0.06, 0.07, 0.08)
    return Scenario(
        name="every-option",
        arm=arm,
        reference=CosineLine(
            center=(0.37, 0.01, 0.41),
            amplitude=(0.01, 0.12, 0.13),
            frequency=0.2,
            phase=0.3,
            pitch=0.1,
        ),
        faults=(
            Friction(
                viscous=(1.0, 2.0, 3.0, 4.0), coulomb=(10.0, 20.0, 30.0, 40.0), psi=psi, onset=1.0
            ),
            Efficiency(alpha=(0.9, 0.8, 0.7, 0.6), onset=2.0),
            Friction(
                viscous=(0.5,) * 4, coulomb=(0.25,) * 4, psi=psi, onset=1.5, end=2.5, joints=(1, 3)
            ),
            Efficiency(alpha=(0.5,) * 4, onset=2.0, end=2.75, joints=(4,)),
        ),
        controllers={
            "smc_rbf": SMCParams(
                lam=(30.0, 31.0, 32.0, 33.0), eta=(1.0, 2.0, 3.0, 4.0), k=(0.1, 0.2, 0.3, 1 / 3)
            ),  # plain: its type is not its name
            "tuned v2": SMCParams(lam=(20.0,) * 4, rbf=rbf),
            "grid": SMCParams(rbf=dataclasses.replace(rbf, centers="grid", law="consistent")),
        },
        simulation=Simulation(
            duration=3.0,
            sample_time=0.005,
            substeps=4,
            integrator="ros34pw2",
            max_speed=50.0,
            max_error=3.0,
        ),
        description="quotes \" ' and \\ and\na new line, §4",
        seed=7,
        mass_scale=1.25,
        engine="mujoco",
        torque_limit=(150.0, 140.0, 80.5, 40.25),
        phase_bounds=(0.5, 1.5, 2.5),
    )


def panda_line(tmp_path: Path) -> Scenario:
    """A cosine_line on a tree arm, its resolved-rate options away from their defaults."""
    path = tmp_path / "panda-line.toml"
    path.write_text(
        'name = "panda-line"\narm = "panda"\n[simulation]\nduration = 1.0\n'
        '[reference]\nkind = "cosine_line"\ncenter = [0.5, 0.0, 0.4]\n'
        "amplitude = [0.0, 0.15, 0.1]\nposture = [0, 0.2, 0, -1.8, 0, 1.8, 0.8]\n"
        "q0 = [0, 0.1, 0, -1.8, 0, 1.8, 0.8]\nposture_gain = 2.0\n[controllers.pd_g]\n",
        encoding="utf-8",
    )
    return load_scenario(path)


def test_panda_line_round_trip(tmp_path: Path) -> None:
    sc = panda_line(tmp_path)
    assert_same(reload(sc, tmp_path / "resolved").reference, sc.reference, (CosineLine,))


def test_everything_departs_from_every_default(tmp_path: Path) -> None:
    """Each field with a default has, in some object of :func:`everything`, another value."""
    sc = everything(tmp_path)
    values: dict[tuple[str, str], list[Any]] = {}

    def walk(obj: Any) -> None:
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            for f in dataclasses.fields(obj):
                if f.init:
                    values.setdefault((type(obj).__name__, f.name), []).append(getattr(obj, f.name))
                    walk(getattr(obj, f.name))
        elif isinstance(obj, (list, tuple, dict)):
            for v in obj.values() if isinstance(obj, dict) else obj:
                walk(v)

    walk(sc)
    walk(panda_line(tmp_path))
    checked = 0
    for cls in SCENARIO_CLASSES + ARM_CLASSES:
        for f in dataclasses.fields(cls):
            if f.name in ("source", "kind", "gain_rule") or f.default is dataclasses.MISSING:
                continue  # kind: the class's own tag; gain_rule: provenance, written as a comment
            seen = {repr(v) for v in values[(cls.__name__, f.name)]}
            assert seen - {repr(f.default)}, f"{cls.__name__}.{f.name} is only its default"
            checked += 1
    assert checked >= 20
    # Defaults that live in the arm loader, not in the dataclasses.
    assert sc.arm.name not in ("paper", "") and sc.arm.gravity_vector != (0.0, 0.0, -9.81)
    assert sc.arm.dh.tool != (0.0, 0.0, 0.0)
    assert all(j.offset != 0.0 and j.armature != 0.0 for j in sc.arm.dh.joints)
    assert not any(j.name.startswith("joint") for j in sc.arm.joints)


# ------------------------------------------------------------------ scenarios


def test_paper_round_trip(paper: Scenario, tmp_path: Path) -> None:
    files = scenario_files(paper)
    assert list(files) == ["scenario.toml"]  # the built-in arm by name
    assert '\narm = "paper"\n' in files["scenario.toml"]
    assert_same(reload(paper, tmp_path), paper, SCENARIO_CLASSES)


def test_header(paper: Scenario) -> None:
    head = scenario_files(paper)["scenario.toml"].split("\nname = ")[0]
    assert head.startswith("# Resolved scenario") and __version__ in head
    assert "`ftcarm run scenario.toml`" in head
    assert all(line.startswith("#") for line in head.splitlines())


def test_every_option_round_trip(tmp_path: Path) -> None:
    sc = everything(tmp_path)
    files = scenario_files(sc)
    assert sorted(files) == ["arm.toml", "scenario.toml"]
    assert '\narm = "arm.toml"\n' in files["scenario.toml"]
    again = reload(sc, tmp_path / "out")
    assert again.arm.source == str(tmp_path / "out" / "arm.toml")
    assert_same(again, sc, SCENARIO_CLASSES + ARM_CLASSES)
    assert_same(again.plant_arm, sc.plant_arm, ARM_CLASSES)


@pytest.mark.parametrize("kind", ["plant", "memory", "same as built-in"])
def test_other_arms(paper: Scenario, tmp_path: Path, kind: str) -> None:
    """A plant arm (it keeps the built-in's source) or an in-memory arm goes to arm.toml."""
    arm = {
        "plant": paper.replace(mass_scale=1.5).plant_arm,
        "memory": dh_arm("mine", list(paper.arm.dh.joints), tool=(0.01, 0.0, 0.0)),
        "same as built-in": dh_arm(
            "paper", list(paper.arm.dh.joints), description=paper.arm.description
        ),
    }[kind]
    sc = paper.replace(arm=arm)
    assert ("arm.toml" in scenario_files(sc)) == (kind != "same as built-in")
    assert_same(reload(sc, tmp_path), sc, SCENARIO_CLASSES + ARM_CLASSES)


def test_rerun_is_bit_for_bit(paper: Scenario, tmp_path: Path) -> None:
    sc = short_scenario(paper, 2.0)
    again = reload(sc, tmp_path)
    for name in sc.controllers:
        a, b = simulate(sc, name), simulate(again, name)
        assert a.success and a.status == "ok", a.message
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if isinstance(x, dict):
                assert x.keys() == y.keys(), f"{name}: {f.name}"
                for k in x:
                    assert np.array_equal(x[k], y[k]), f"{name}: {f.name}.{k}"
            elif isinstance(x, np.ndarray):
                assert np.array_equal(x, y), f"{name}: {f.name}"
            else:
                assert x == y, f"{name}: {f.name}"


# ------------------------------------------------------------------ sweeps


def reload_sweep(spec: SweepSpec, folder: Path) -> SweepSpec:
    files = sweep_files(spec)
    assert '\nscenario = "scenario.toml"\n' in files["sweep.toml"]
    return load_sweep(write(files, folder) / "sweep.toml")


def test_paper_robustness_round_trip(tmp_path: Path) -> None:
    spec = load_sweep("paper-robustness")
    assert sorted(sweep_files(spec)) == ["scenario.toml", "sweep.toml"]
    assert "chunk" not in sweep_files(spec)["sweep.toml"]
    again = reload_sweep(spec, tmp_path)
    assert_same(again, spec, (*SCENARIO_CLASSES, SweepSpec, Uniform))
    assert again.hash == spec.hash


def test_sweep_with_every_distribution_round_trip(tmp_path: Path) -> None:
    base = write(scenario_files(everything(tmp_path)), tmp_path / "base")
    spec_text = """
name = "all-kinds"
description = "grids, fixed values, log-uniform, a chunk"
scenario = "base/scenario.toml"
controllers = ["tuned v2", "smc_rbf"]
runs = 12
seed = 99
chunk = 3

[parameters]
sample_time = { dist = "grid", values = [0.005, 0.01] }
friction_onset = { dist = "grid", values = [0.25, 0.5, 1.25] }
efficiency_onset = 2.5
k_scale = { dist = "fixed", value = 1.1 }
mass_scale = { dist = "loguniform", low = 0.8, high = 1.25 }
friction_scale = { dist = "uniform", low = 0.5, high = 2.0 }
"""
    assert (base / "scenario.toml").is_file()
    (tmp_path / "spec.toml").write_text(spec_text, encoding="utf-8")
    spec = load_sweep(tmp_path / "spec.toml")
    assert sorted(sweep_files(spec)) == ["arm.toml", "scenario.toml", "sweep.toml"]
    assert "\nchunk = 3\n" in sweep_files(spec)["sweep.toml"]
    again = reload_sweep(spec, tmp_path / "out")
    assert_same(again, spec, SCENARIO_CLASSES + ARM_CLASSES + SWEEP_CLASSES)
    assert again.hash == spec.hash
