"""The torque budget of a scenario's reference (ftcarm.analysis.budget): the plant's inverse
dynamics through the faults, per phase and joint, and the note where it exceeds the limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm import components
from ftcarm.analysis.budget import note_infeasible, torque_budget
from ftcarm.analysis.sweep_load import load_sweep
from ftcarm.cli import main
from ftcarm.components.faults.dead_actuator import DeadActuator
from ftcarm.config.scenario import load_scenario
from ftcarm.oracles.pinocchio_model import pinocchio_arm
from ftcarm.sim.result import sample_count
from ftcarm.sim.run_inputs import reference_cached
from tests.conftest import short_scenario_file


def test_fault_free_need_is_pinocchios_inverse_dynamics(paper):
    """Without faults the need is max |M(q_d) q̈_d + b(q_d, q̇_d)| over the evaluated samples
    (every sample of a 3 s run), Pinocchio's CRBA and bias forces the oracle."""
    sc = dataclasses.replace(paper, simulation=dataclasses.replace(paper.simulation, duration=3.0),
                             faults=())  # fmt: skip
    budget = torque_budget(sc)
    sim = sc.simulation
    ref, _ = reference_cached(sc.arm, sc.reference, sim.sample_time,
                              sample_count(sim.duration, sim.sample_time))  # fmt: skip
    oracle = pinocchio_arm(sc.plant_arm)
    want = np.max([np.abs(oracle.mass_matrix(q) @ a + oracle.bias_forces(q, v))
                   for q, v, a in zip(ref.q, ref.dq, ref.ddq, strict=True)], axis=0)  # fmt: skip
    np.testing.assert_allclose(budget.need[0], want, rtol=1e-10)
    assert budget.faults == ((),) and np.isinf(budget.limit).all()


def test_efficiency_halves_what_the_joints_deliver(paper):
    """α = 0.5 from 20 s: the command needed there is twice the torque the joints must
    deliver (the same phases without the efficiency fault), bit for bit."""
    fric, _ = paper.faults
    alone = paper.replace(faults=(fric,), phase_bounds=(10.0, 20.0))
    both, fric_only = torque_budget(paper), torque_budget(alone)
    assert both.phases == fric_only.phases
    np.testing.assert_array_equal(both.need[:2], fric_only.need[:2])
    np.testing.assert_array_equal(both.need[2], 2.0 * fric_only.need[2])
    assert both.faults[2] == ("friction.1", "efficiency.1")
    # the friction adds ~ c = 50 N·m on every joint once it acts
    assert (both.need[1] - both.need[0] > 40.0).all()


def test_panda_faults_past_its_limit_is_said(capsys):
    """The shipped Panda scenario needs 118 % of joint 2's limit after α = 0.5: said once,
    naming the file, joint, window and margin."""
    sc = load_scenario("panda-faults")
    lines = note_infeasible(sc)
    err = capsys.readouterr().err
    assert len(lines) == 1 and err == f"ftcarm: {lines[0]}\n"
    assert lines[0].startswith("panda-faults (built-in): the reference needs ")
    assert "joint 2 in [20, 30) s (acting: friction.1, efficiency.1), 1.18x its torque limit 87" \
        in lines[0]  # fmt: skip
    assert torque_budget(sc).exceeded() == [(2, 1)]


def test_no_limits_nothing_to_say(paper, capsys):
    assert note_infeasible(paper) == [] and capsys.readouterr().err == ""


def test_a_dead_actuator_cannot_deliver(paper):
    sc = paper.replace(faults=(DeadActuator(onset=1.0, joints=(3,)),),
                       torque_limit=(200.0,) * 4)  # fmt: skip
    budget = torque_budget(sc)
    assert np.isinf(budget.need[1, 2]) and np.isfinite(budget.need[1, [0, 1, 3]]).all()
    (line,) = budget.messages("x.toml")
    assert line.startswith("x.toml: the reference needs a torque that joint 3 in [1, 30) s")
    assert "cannot deliver" in line and "cannot" in budget.table()


def _limited(tmp_path):
    """The short paper scenario with 60 N·m torque limits: past them after the faults."""
    return short_scenario_file(tmp_path, {"mass_scale = 1.0": "mass_scale = 1.0\n"
                                                              "torque_limit = 60.0"})  # fmt: skip


def test_scenario_show_prints_the_budget(tmp_path, capsys):
    assert main(["scenario", "show", str(_limited(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert "# Torque budget" in out and "# | [2, 3) s | friction.1, efficiency.1 | " in out


def test_run_says_it_before_the_runs(tmp_path, capsys):
    path, out = _limited(tmp_path), tmp_path / "out"
    assert main(["run", str(path), "--controllers", "smc", "--no-figures", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"ftcarm: {path}: the reference needs " in err and "x its torque limit 60" in err


@pytest.mark.parametrize("name", ["ur5-bench", "panda-bench"])
def test_the_bench_scenarios_are_well_posed(name):
    """Their references need at most 35 % of any effort limit before the faults and stay
    inside them after both (docs/benchmark.md); they start off the reference and name
    every registered controller."""
    sc = load_scenario(name)
    ratio = torque_budget(sc).ratio
    assert ratio[0].max() <= 0.35 and ratio.max() < 1.0, ratio
    assert sc.initial.q_offset == (0.02,) * sc.arm.n and not sc.initial.at_rest_on_reference
    assert set(sc.controllers) == set(components.CONTROLLERS)


@pytest.mark.parametrize("name", ["ur5-bench", "panda-bench"])
def test_the_suites_draw_every_single_joint_fault_kind(name):
    """ftcarm/sweeps/{ur5,panda}-bench.toml: every registered fault kind but the payload
    (which has no joint to draw), on the bench scenario, every controller, diagnosed."""
    spec = load_sweep(name)
    assert set(spec.draw.kinds()) == set(components.FAULTS) - {"payload"}
    assert spec.base.name == name and set(spec.controllers) == set(components.CONTROLLERS)
    assert spec.draw.diagnose
