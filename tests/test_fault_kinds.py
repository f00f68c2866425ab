"""Every fault kind does what its docs say: on the plant's torque, on the drive's command, or
on what the controller measures; the controller never sees the true fault state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults.command_delay import CommandDelay
from ftcarm.components.faults.dead_actuator import DeadActuator
from ftcarm.components.faults.encoder_noise import EncoderNoise
from ftcarm.components.faults.encoder_offset import EncoderOffset
from ftcarm.components.faults.payload import Payload
from ftcarm.components.faults.sensor_freeze import SensorFreeze
from ftcarm.components.faults.stuck_actuator import StuckActuator
from ftcarm.components.faults.torque_limit_drop import TorqueLimitDrop
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.simulator import plant_stepper, simulate, simulate_batch
from tests.conftest import short_scenario_with

ONSET = 0.5  # s, sample 50
K0 = 50


@pytest.fixture(scope="module")
def base(paper):
    """The paper arm and reference, 1 s, PD + G (stateless: its law is checked by hand)."""
    sim = dataclasses.replace(paper.simulation, duration=1.0)
    return paper.replace(simulation=sim, faults=(), controllers={"pd": PDGParams()})


LATER = 99.0  # an onset after the run: present (one kernel module for every test), never active
IDLE = (DeadActuator(onset=LATER), TorqueLimitDrop(onset=LATER, limit=(1.0,) * 4),
        StuckActuator(onset=LATER), CommandDelay(onset=LATER, samples=(1.0,) * 4),
        EncoderOffset(onset=LATER, offset=(1.0,) * 4), SensorFreeze(onset=LATER),
        EncoderNoise(onset=LATER, sigma=(1.0,) * 4), Payload(onset=LATER, mass=1.0))  # fmt: skip


def with_faults(base, *faults):
    """``base`` with ``faults`` and an idle instance of every other new kind: every test of
    this file runs the same generated module, compiled once."""
    kinds = {f.kind for f in faults}
    # idle faults (onset after the run) are no file's: not Scenario.replace, which refuses them
    return dataclasses.replace(base, faults=(*faults, *(f for f in IDLE if f.kind not in kinds)))


def run(base, *faults):
    res = simulate(with_faults(base, *faults), "pd")
    assert res.success, res.message
    return res


def pd_law(base, q, dq, res, k):
    p = PDGParams()
    return (np.asarray(p.kp) * (res.q_ref[k] - q) + np.asarray(p.kd) * (res.dq_ref[k] - dq)
            + base.arm.gravity(q))  # fmt: skip


def replay_plant(base, res, applied):
    """Each hold interval replayed from the logged true state with the torque ``applied``."""
    step = plant_stepper(base.plant_arm)
    ts, sub = base.simulation.sample_time, base.simulation.substeps
    for k in range(len(res.t) - 1):
        q, dq = res.q[k], res.dq[k]
        for _ in range(sub):
            q, dq, _ok = step(q, dq, applied[k], res.t[k], ts / sub)
        np.testing.assert_allclose(q, res.q[k + 1], rtol=0, atol=1e-12)


def test_torque_side_faults(base):
    """From the onset each joint gets its fault's documented torque (dead on joint 1, a
    limit drop on 2, stuck on 3, a 3-sample command delay on 4); the lumped uncertainty
    says the same, and the plant integrates exactly that torque."""
    res = run(base, DeadActuator(onset=ONSET, joints=(1,)),
              TorqueLimitDrop(onset=ONSET, joints=(2,), limit=(1.0,) * 4),
              StuckActuator(onset=ONSET, joints=(3,)),
              CommandDelay(onset=ONSET, joints=(4,), samples=(3.0,) * 4))  # fmt: skip
    tau = res.tau
    applied = tau - res.d  # no fault force: d = tau - applied
    np.testing.assert_array_equal(applied[:K0], tau[:K0])
    after = slice(K0, len(res.t))
    expected = np.column_stack([
        np.zeros(len(res.t) - K0),
        np.clip(tau[after, 1], -1.0, 1.0),
        np.full(len(res.t) - K0, tau[K0, 2]),
        tau[K0 - 3 : len(res.t) - 3, 3],
    ])  # fmt: skip
    np.testing.assert_allclose(applied[after], expected, rtol=0, atol=1e-12)
    assert np.all(np.max(np.abs(applied[after] - tau[after]), axis=0) > 1e-3)  # each matters
    replay_plant(base, res, applied)
    np.testing.assert_array_equal(res.q_meas, res.q)  # no sensor fault acts: it saw the truth


def test_stuck_actuator_releases_at_the_end_and_holds_anew(base):
    res = run(base, StuckActuator(onset=0.3, end=0.6, joints=(1,)))
    applied = res.tau - res.d
    np.testing.assert_array_equal(applied[30:60, 0], res.tau[30, 0])
    np.testing.assert_array_equal(applied[60:, 0], res.tau[60:, 0])


def test_sensor_faults_change_only_what_the_controller_sees(base):
    """An offset on joint 1, a freeze on joint 2, noise on joint 3; joint 4 is healthy."""
    res = run(base, EncoderOffset(onset=ONSET, joints=(1,), offset=(0.02,) * 4),
              SensorFreeze(onset=ONSET, joints=(2,)),
              EncoderNoise(onset=ONSET, joints=(3,), sigma=(0.001,) * 4,
                           sigma_rate=(0.01,) * 4, seed=3))  # fmt: skip
    qm, dqm = res.q_meas, res.dq_meas
    np.testing.assert_array_equal(qm[:K0], res.q[:K0])  # before the onset: the truth
    np.testing.assert_array_equal(dqm[:K0], res.dq[:K0])
    np.testing.assert_array_equal(qm[:, 3], res.q[:, 3])
    np.testing.assert_allclose(qm[K0:, 0], res.q[K0:, 0] + 0.02, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(dqm[:, 0], res.dq[:, 0])
    np.testing.assert_array_equal(qm[K0:, 1], res.q[K0 - 1, 1])
    np.testing.assert_array_equal(dqm[K0:, 1], res.dq[K0 - 1, 1])
    z = (qm[K0:, 2] - res.q[K0:, 2]) / 0.001
    zr = (dqm[K0:, 2] - res.dq[K0:, 2]) / 0.01
    assert abs(z.mean()) < 0.35 and 0.7 < z.std() < 1.3  # 51 draws of N(0, 1)
    assert abs(zr.mean()) < 0.35 and 0.7 < zr.std() < 1.3
    assert abs(np.corrcoef(z, zr)[0, 1]) < 0.35
    # the controller acted on the measurement, never on the true state
    for k in range(len(res.t)):
        np.testing.assert_allclose(res.tau[k], pd_law(base, qm[k], dqm[k], res, k), rtol=1e-12,
                                   atol=1e-9)  # fmt: skip
    assert np.max(np.abs(res.tau - np.array([pd_law(base, res.q[k], res.dq[k], res, k)
                                             for k in range(len(res.t))]))) > 1.0  # fmt: skip
    # the plant and the metrics stay on the true state
    replay_plant(base, res, res.tau)
    np.testing.assert_array_equal(res.error, res.q - res.q_ref)
    np.testing.assert_array_equal(res.d, 0.0)  # no plant-side fault: no lumped uncertainty


def test_encoder_noise_is_seeded_and_equal_in_lanes(base):
    def noise(seed):
        return with_faults(base, EncoderNoise(onset=0.0, sigma=(0.001,) * 4, seed=seed))

    a, b = simulate(noise(1), "pd"), simulate(noise(1), "pd")
    np.testing.assert_array_equal(a.q_meas, b.q_meas)
    other = simulate(noise(2), "pd")
    assert not np.allclose(a.q_meas - a.q, other.q_meas - other.q)
    z = (a.q_meas - a.q) / 0.001
    assert np.max(np.abs(np.corrcoef(z.T) - np.eye(4))) < 0.35  # 101 draws: SE 0.1
    lanes = simulate_batch([noise(2), noise(1)], "pd")
    np.testing.assert_array_equal(lanes[1].q_meas, a.q_meas)
    np.testing.assert_array_equal(lanes[1].tau, a.tau)


def test_the_oracle_plants_apply_the_same_faults(base):
    """The Radau oracle's NumPy fault evaluation (shared with the MuJoCo plant) follows the
    compiled loop's semantics: sensor, command, stateful actuator and their order."""
    from ftcarm.oracles.radau import simulate_radau

    faults = (EncoderOffset(onset=0.2, joints=(1,), offset=(0.01,) * 4),
              CommandDelay(onset=0.3, joints=(2,), samples=(2.0,) * 4),
              StuckActuator(onset=0.6, joints=(4,)),
              SensorFreeze(onset=0.4, end=0.45, joints=(3,)))  # fmt: skip
    sc = with_faults(base, *faults)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(base.simulation, duration=0.8))
    fast, slow = simulate(sc, "pd"), simulate_radau(sc, "pd")
    assert fast.success and slow.success
    np.testing.assert_allclose(slow.q, fast.q, rtol=0, atol=2e-6)
    np.testing.assert_allclose(slow.tau, fast.tau, rtol=0, atol=2e-3)


def _faults(tmp_path, table: str):
    return short_scenario_with(tmp_path, table)


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ('[[faults]]\nkind = "dead_actuator"\njoints = [5]', "faults[3].joints[1]", "1..4"),
        ('[[faults]]\nkind = "sensor_freeze"\nonset = 2.0\nend = 1.0', "faults[3].end",
         "must be after the onset"),
        ('[[faults]]\nkind = "encoder_noise"\nsigma = -0.1', "faults[3].sigma[1]", ">= 0"),
        ('[[faults]]\nkind = "bit_flip"', "faults[3].kind", "must be one of"),
        ('[[faults]]\nkind = "command_delay"\nsamples = 2.5', "faults[3].samples[1]",
         "whole number"),
        ('[[faults]]\nkind = "command_delay"\nsamples = 101', "faults[3].samples[1]", "<= 100"),
    ],
)  # fmt: skip
def test_bad_fault_input(tmp_path, table, key, words):
    with pytest.raises(ConfigError) as info:
        load_scenario(_faults(tmp_path, table))
    assert info.value.key == key and words in info.value.message, str(info.value)


def test_the_noise_generator_is_standard_normal_and_independent():
    from ftcarm.components.faults.encoder_noise import normal_pair

    draws = np.array([[normal_pair(s, k) for k in range(5000)] for s in (0, 1, 64)])  # (3, N, 2)
    z = draws.reshape(3, -1)
    assert np.all(np.abs(z.mean(axis=1)) < 0.05) and np.all(np.abs(z.std(axis=1) - 1) < 0.03)
    flat = draws.transpose(0, 2, 1).reshape(6, -1)  # every stream and both draws
    assert np.max(np.abs(np.corrcoef(flat) - np.eye(6))) < 0.05  # SE 0.014
    tail = np.mean(np.abs(z) > 1.96)
    assert abs(tail - 0.05) < 0.01


def test_the_run_csv_has_the_measured_state_with_sensor_faults(base, tmp_path):
    from ftcarm.outputs.report import csv_columns, read_csv, write_csv

    sc = with_faults(base, EncoderOffset(onset=ONSET, joints=(1,), offset=(0.02,) * 4))
    res = simulate(sc, "pd")
    write_csv(tmp_path / "pd.csv", res)
    header = (tmp_path / "pd.csv").read_text().splitlines()[0].split(",")
    assert header == csv_columns(4, measured=True) and header[-8:-4] == [
        f"q_meas_rad_j{i}" for i in range(1, 5)]  # fmt: skip
    back = read_csv(tmp_path / "pd.csv", sc, "pd")
    np.testing.assert_allclose(back.q_meas, res.q_meas, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.q, res.q, rtol=1e-9, atol=1e-12)


def test_a_stepped_run_observes_the_sensor_and_keeps_the_truth_apart(base):
    """Stepped one sample at a time (ftcarm.sim.stepping.Simulation) with pd compiled into
    the step and a zero residual, a run with an encoder offset equals simulate's bit for
    bit (q_meas too); observe() is what the controller measures (the offset from its
    onset on), truth() the true state and which fault acts."""
    from ftcarm.sim.stepping import Simulation

    sc = with_faults(base, EncoderOffset(onset=ONSET, joints=(1,), offset=(0.02,) * 4))
    ref = simulate(sc, "pd")
    sim = Simulation(sc, base="pd")
    obs = sim.reset()
    names = sim.fault_names
    g = names.index("encoder_offset.1")
    while not sim.done:
        truth = sim.truth()
        assert truth.fault_active[0, g] == (obs.k >= K0)
        np.testing.assert_array_equal(truth.q[0], ref.q[obs.k])
        np.testing.assert_array_equal(obs.q[0], ref.q_meas[obs.k])
        offset = obs.q[0] - truth.q[0]
        assert offset[0] == pytest.approx(0.02 if obs.k >= K0 else 0.0, abs=1e-15)
        assert not offset[1:].any()
        obs = sim.step()
    got = sim.result(0, controller="pd")
    for name in ("q", "dq", "tau", "d", "q_meas", "dq_meas", "fault_active"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    assert got.success and got.message == ref.message
