"""The payload fault: the loaded arm's dynamics, the plant switching to it at the onset."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults.payload import Payload, with_payload
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.model.loader import builtin_arm_model
from ftcarm.sim.simulator import plant_stepper, simulate, simulate_batch
from tests.conftest import short_scenario_with
from tests.test_fault_kinds import with_faults

MASS = 2.0  # kg


@pytest.mark.parametrize("arm_name", ["paper", "ur5"])
def test_loaded_arm_adds_a_point_mass_at_the_tool(paper, arm_name):
    """M' - M = m JᵀJ and (C q̇ + G)' - (C q̇ + G) = m Jᵀ (J̇ q̇ - g), J the tool Jacobian."""
    arm = paper.arm if arm_name == "paper" else builtin_arm_model("ur5")
    loaded = with_payload(arm, MASS)
    g = np.asarray(arm.gravity_vector, dtype=float)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, dq = rng.uniform(-1.5, 1.5, arm.n), rng.uniform(-1.0, 1.0, arm.n)
        _, J, dJ = arm.jacobian_and_derivative(q, dq)
        dM = loaded.mass_matrix(q) - arm.mass_matrix(q)
        np.testing.assert_allclose(dM, MASS * J.T @ J, rtol=1e-10, atol=1e-12)
        dh = loaded.bias_forces(q, dq) - arm.bias_forces(q, dq)
        np.testing.assert_allclose(dh, MASS * J.T @ (dJ @ dq - g), rtol=1e-10, atol=1e-10)
    assert loaded.total_mass if arm_name == "paper" else True
    if arm_name == "paper":
        assert loaded.total_mass == pytest.approx(arm.total_mass + MASS)


@pytest.fixture(scope="module")
def base(paper):
    sim = dataclasses.replace(paper.simulation, duration=1.0)
    return paper.replace(simulation=sim, faults=(), controllers={"pd": PDGParams()})


def test_the_plant_switches_to_the_loaded_arm_at_the_onset(base):
    # every new fault kind present, idle but the payload: test_fault_kinds' kernel, compiled once
    sc = with_faults(base, Payload(onset=0.5, end=0.8, mass=MASS))
    res = simulate(sc, "pd")
    assert res.success
    empty, full = plant_stepper(sc.plant_arm), plant_stepper(with_payload(sc.plant_arm, MASS))
    ts, sub = sc.simulation.sample_time, sc.simulation.substeps
    for k in range(len(res.t) - 1):
        step = full if 0.5 - 1e-9 <= res.t[k] < 0.8 - 1e-9 else empty
        q, dq = res.q[k], res.dq[k]
        for _ in range(sub):
            q, dq, _ok = step(q, dq, res.tau[k], res.t[k], ts / sub)
        np.testing.assert_allclose(q, res.q[k + 1], rtol=0, atol=1e-12)
    free = simulate(with_faults(base), "pd")
    np.testing.assert_array_equal(res.q[:51], free.q[:51])  # the same until it acts
    assert np.max(np.abs(res.q[60] - free.q[60])) > 1e-4  # then 2 kg at the tool matter
    np.testing.assert_array_equal(res.d, 0.0)  # d does not carry the payload's share (docs)


def test_payload_runs_in_lanes_and_the_oracle_agrees(base):
    from ftcarm.oracles.radau import simulate_radau

    a = with_faults(base, Payload(onset=0.3, mass=MASS))
    b = with_faults(base, Payload(onset=0.6, mass=3 * MASS))
    single = [simulate(a, "pd"), simulate(b, "pd")]
    lanes = simulate_batch([a, b], "pd")
    for s, ln in zip(single, lanes, strict=True):
        np.testing.assert_array_equal(s.q, ln.q)
    slow = simulate_radau(b, "pd")  # 6 kg from 0.6 s: ROSW2's error at 1 ms is 4.6e-6 rad
    np.testing.assert_allclose(slow.q, single[1].q, rtol=0, atol=1e-5)  # (16x less at 4x steps)
    np.testing.assert_allclose(slow.q[:60], single[1].q[:60], rtol=0, atol=1e-7)


def _with(tmp_path, tables: str):
    return short_scenario_with(tmp_path, tables)


def test_payload_toml_and_bad_input(tmp_path):
    sc = load_scenario(_with(tmp_path, '[[faults]]\nkind = "payload"\nonset = 1.5\nmass = 2.5'))
    assert sc.faults[-1] == Payload(onset=1.5, mass=2.5)
    for tables, key, words in (
        ('[[faults]]\nkind = "payload"\nmass = 0', "faults[3].mass", "> 0"),
        ('[[faults]]\nkind = "payload"\nmass = 1\n[[faults]]\nkind = "payload"\nmass = 2',
         "faults[4]", "at most one payload"),
    ):  # fmt: skip
        with pytest.raises(ConfigError) as info:
            load_scenario(_with(tmp_path, tables))
        assert info.value.key == key and words in info.value.message


def test_the_mujoco_plant_takes_the_payload_too(base):
    pytest.importorskip("mujoco")
    from ftcarm.sim.mujoco_plant import simulate_mujoco

    sc = with_faults(base, Payload(onset=0.3, end=0.7, mass=3.0))
    ours, theirs = simulate(sc, "pd"), simulate_mujoco(sc, "pd")
    assert theirs.success
    np.testing.assert_allclose(theirs.q, ours.q, rtol=0, atol=1e-5)
    free = simulate(with_faults(base), "pd")
    assert np.max(np.abs(theirs.q[60] - free.q[60])) > 100 * np.max(
        np.abs(theirs.q[60] - ours.q[60])
    )
