"""``gear_wear``: a scenario file with it runs (the CLI's figures, report and diagnosis
included); its torque is the module's equations by hand; the compiled engine is the Python
sampled loop with it; bad parameters are one-line errors.

Every run here is PD + G on the paper arm with one gear_wear instance: one kernel module."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ftcarm import components
from ftcarm.cli import main
from ftcarm.components.faults.gear_wear import GearWear
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.sampled_loop import sampled_loop
from ftcarm.sim.simulator import CompiledPlant, plant_stepper, simulate
from tests.conftest import assert_batch_matches_single
from tests.test_sampled_loop import assert_same_result

SCENARIO = """\
name = "gear"
description = "PD + G, the shoulder's gear wearing from 2 s"
arm = "paper"

[simulation]
duration = 10.0
sample_time = 0.01
substeps = 10

[reference]
kind = "cosine_line"
center = [0.38, 0.0, 0.4]
amplitude = [0.0, 0.14, 0.14]
frequency = 0.1
pitch = 0.0

[[faults]]
kind = "gear_wear"
onset = 2.0
rate = 1.0
max_loss = 0.5
joints = [2]

[controllers.pd_g]
"""


@pytest.fixture(scope="module")
def gear(tmp_path_factory):
    path = tmp_path_factory.mktemp("gear") / "gear.toml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def gear_run(gear):
    sc = load_scenario(gear)
    res = simulate(sc, "pd_g")
    assert res.success, res.message
    return sc, res


def loss(t, onset, rate, max_loss):
    """The module's equations, written out: 0 before the onset, then min(rate (t - onset),
    max_loss)."""
    return np.where(t >= onset - 1e-12, np.minimum(rate * (t - onset), max_loss), 0.0)


def test_reads_from_a_scenario_file(gear):
    sc = load_scenario(gear)
    assert sc.faults == (GearWear(onset=2.0, rate=(1.0,) * 4, max_loss=(0.5,) * 4, joints=(2,)),)
    default = load_scenario(gear.parent / _write(gear, "max_loss = 0.5\n", ""))
    assert default.faults[0].max_loss == (1.0,) * 4  # the default: until it transmits nothing


def test_the_torque_is_the_equations(gear_run):
    """The logged lumped uncertainty is loss(t_k) τ_k on joint 2 and zero elsewhere, the
    ramp and the cap included; replaying every hold interval with the torque
    (1 - loss(t_k)) τ_k reproduces the run."""
    sc, res = gear_run
    wear = loss(res.t, 2.0, 1.0, 0.5)
    assert wear.max() == 0.5 and 0.0 < wear[230] < 0.5  # the ramp, then the cap from 2.5 s
    expected = np.zeros_like(res.d)
    expected[:, 1] = wear * res.tau[:, 1]  # d = tau - applied, eq. (2)
    np.testing.assert_allclose(res.d, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.fault_active[:, 0], res.t >= 2.0 - 1e-12)
    applied = res.tau.copy()
    applied[:, 1] *= 1.0 - wear
    step = plant_stepper(sc.plant_arm)
    ts, sub = sc.simulation.sample_time, sc.simulation.substeps
    for k in range(0, len(res.t) - 1, 7):  # every 7th hold interval
        q, dq = res.q[k], res.dq[k]
        for _ in range(sub):
            q, dq, _ok = step(q, dq, applied[k], res.t[k], ts / sub)
        np.testing.assert_allclose(q, res.q[k + 1], rtol=0, atol=1e-12)


def test_compiled_engine_is_the_python_loop(gear_run):
    """Onset and end inside hold intervals (the actuator's age is the piece's start there),
    two instances on different joints: the compiled engine equals the Python sampled loop
    (ftcarm.sim.sampled_loop, its FaultSchedule evaluating the law in NumPy) bit for bit."""
    sc, _ = gear_run
    sim = dataclasses.replace(sc.simulation, duration=1.0)
    faults = (GearWear(onset=0.2055, end=0.8033, rate=(2.0,) * 4, max_loss=(0.6,) * 4,
                       joints=(2,)),
              GearWear(onset=0.4, rate=(0.0, 0.0, 5.0, 0.5), joints=(3, 4)))  # fmt: skip
    short = dataclasses.replace(sc, simulation=sim, faults=faults)
    fast = simulate(short, "pd_g")
    slow = sampled_loop(short, "pd_g", CompiledPlant(short))
    assert fast.success and fast.fault_names == ("gear_wear.1", "gear_wear.2")
    assert_same_result(fast, slow)
    assert np.abs(fast.d[:, 2]).max() > 1.0  # joint 3 lost its whole torque from 0.6 s


def test_lanes_equal_single_runs(gear_run):
    """A batch's lanes hold runs whose instances start at different times (each lane's age
    is its own run's): bit for bit the single runs."""
    sc, _ = gear_run
    sim = dataclasses.replace(sc.simulation, duration=0.5)
    variants = [
        dataclasses.replace(
            sc,
            simulation=sim,
            faults=(GearWear(onset=onset, rate=(rate,) * 4, max_loss=(0.4,) * 4, joints=(j,)),),
        )
        for onset, rate, j in ((0.1, 2.0, 2), (0.2055, 5.0, 3), (0.3, 1.0, 1), (0.0, 0.5, 4))
    ]
    assert_batch_matches_single(variants, "pd_g", lanes=3)


def test_scaled_in_a_sweep_by_its_rate():
    spec = components.fault_spec("gear_wear")
    assert spec.scaled == ("rate",) and spec.timed and spec.effect == "actuator"


@pytest.mark.parametrize(
    ("old", "new", "key", "message"),
    [
        ("rate = 1.0", "rate = -0.1", "faults[1].rate[1]", ">= 0"),
        ("max_loss = 0.5", "max_loss = 1.5", "faults[1].max_loss[1]", "<= 1"),
        ("rate = 1.0", "rate = [1.0, 2.0]", "faults[1].rate", "expected 4 numbers"),
        ("rate = 1.0\n", "", "faults[1].rate", "missing"),
        ("rate = 1.0", "rate = 1.0\nwear = 2.0", "faults[1].wear", "unknown"),
    ],
)
def test_bad_parameters_are_one_line_errors(gear, old, new, key, message):
    with pytest.raises(ConfigError) as info:
        load_scenario(gear.parent / _write(gear, old, new))
    assert info.value.key == key, info.value
    assert message in str(info.value) and "\n" not in str(info.value)


def test_cli_run_figures_report_and_diagnosis(gear, tmp_path):
    """``ftcarm run`` writes its figures, report and diagnosis for it with nothing of its
    own: the scenario and metrics name it, and the diagnosis detects it on joint 2 soon
    after the onset and classes it as its spec's diagnosis class (efficiency)."""
    out = tmp_path / "out"
    assert main(["run", str(gear), "--out", str(out)]) == 0
    for fig in ("fig4_tracking.png", "fig5_error.png", "fig8_torque.png", "diagnosis.png"):
        assert (out / fig).stat().st_size > 0, fig
    assert 'kind = "gear_wear"' in (out / "scenario.toml").read_text()
    assert ",fault1,2.0," in (out / "metrics.csv").read_text()  # its window, from the onset
    diag = json.loads((out / "summary.json").read_text())["diagnosis"]["controllers"]["pd_g"]
    first = diag["residuals"]["momentum"]["threshold"][0]
    assert first["detected"] and 2.0 <= first["time"] < 2.5, first
    assert 2 in first["joints"] and first["evaluation"]["faults"] == ["gear_wear.1"]
    assert components.fault_spec("gear_wear").diagnosis in first["class"], first["class"]


def _write(gear, old, new):
    """A copy of the gear scenario with ``old`` replaced by ``new``; its file name."""
    text = SCENARIO
    assert old in text
    name = f"edit{abs(hash((old, new)))}.toml"
    (gear.parent / name).write_text(text.replace(old, new, 1))
    return name
