"""The one Python sampled loop (ftcarm.sim.sampled_loop) and its FaultSchedule: the compiled
engine held to it, every SimResult field from every engine, a plant's failure as a status,
and the schedule's semantics one by one."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults import Efficiency, Friction, instance_names
from ftcarm.components.faults.command_delay import CommandDelay
from ftcarm.components.faults.encoder_offset import EncoderOffset
from ftcarm.components.faults.payload import Payload
from ftcarm.components.faults.sensor_freeze import SensorFreeze
from ftcarm.components.faults.stuck_actuator import StuckActuator
from ftcarm.components.faults.torque_limit_drop import TorqueLimitDrop
from ftcarm.oracles import radau
from ftcarm.sim.result import PLANT_FAILED, SimResult
from ftcarm.sim.sampled_loop import FaultSchedule, sampled_loop
from ftcarm.sim.simulator import CompiledPlant, simulate
from tests.conftest import short_scenario
from tests.test_fault_kinds import with_faults

ARRAYS = ("t", "q", "dq", "q_ref", "dq_ref", "tau", "d", "state_final", "fault_active",
          "torque_limit", "q_meas", "dq_meas")  # fmt: skip


def assert_same_result(fast: SimResult, slow: SimResult, exact: bool = True) -> None:
    """Every field of ``slow`` (the Python loop) is present where ``fast``'s (the compiled
    engine's) is, with its shape and meaning; with ``exact``, equal to it bit for bit."""
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(slow, name)
        assert (a is None) == (b is None), name
        if a is None:
            continue
        assert a.shape == b.shape and a.dtype == b.dtype, name
        if name == "d" and exact:  # the force laws' tanh: NumPy's and the kernel's, ulps apart
            np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13, err_msg=name)
        elif exact or name in ("t", "q_ref", "dq_ref", "fault_active", "torque_limit"):
            np.testing.assert_array_equal(b, a, err_msg=name)
    assert fast.signals.keys() == slow.signals.keys()
    for key in fast.signals:
        if exact:
            np.testing.assert_array_equal(slow.signals[key], fast.signals[key], err_msg=key)
        assert slow.signals[key].shape == fast.signals[key].shape
    assert (slow.scenario, slow.controller, slow.phases, slow.fault_names) == (
        fast.scenario, fast.controller, fast.phases, fast.fault_names)  # fmt: skip
    assert (slow.status, slow.success) == (fast.status, fast.success)
    if not fast.success:
        assert slow.message == fast.message
    # NaN from the same sample on
    np.testing.assert_array_equal(np.isnan(slow.q), np.isnan(fast.q))


@pytest.fixture(scope="module")
def fault_base(paper):
    """The paper arm, PD + G, 0.5 s (tests/test_fault_kinds.py's kernel module)."""
    sim = dataclasses.replace(paper.simulation, duration=0.5)
    return paper.replace(simulation=sim, faults=(), controllers={"pd": PDGParams()})


def many_faults(fault_base, payload: bool = True):
    """Sensor, command and actuator faults with onsets and ends inside hold intervals, a
    torque limit, and (``payload``) a payload from inside one."""
    faults = (EncoderOffset(onset=0.105, joints=(1,), offset=(0.01,) * 4),
              SensorFreeze(onset=0.153, end=0.2557, joints=(3,)),
              CommandDelay(onset=0.2, joints=(2,), samples=(2.0,) * 4),
              StuckActuator(onset=0.3, end=0.4101, joints=(4,)),
              TorqueLimitDrop(onset=0.12, end=0.4, joints=(2,), limit=(8.0,) * 4),
              *([Payload(onset=0.2525, end=0.45, mass=1.0)] if payload else []))  # fmt: skip
    sc = with_faults(fault_base, *faults)
    return dataclasses.replace(sc, torque_limit=(40.0, 60.0, 30.0, 5.0))


def paper_short(paper, max_error=None):
    """The paper scenario for 1 s, friction from 0.205 s (inside a hold), efficiency 0.5
    from 0.6 s; ``max_error`` tightens the divergence stop."""
    sc = short_scenario(paper, 1.0, friction=0.205, eff=0.6)
    if max_error is not None:
        sc = dataclasses.replace(
            sc, simulation=dataclasses.replace(sc.simulation, max_error=max_error)
        )
    return sc


@pytest.mark.parametrize("controller", ["smc", "smc_rbf"])
def test_compiled_engine_is_the_python_loop_paper(paper, controller):
    sc = paper_short(paper)
    fast = simulate(sc, controller)
    slow = sampled_loop(sc, controller, CompiledPlant(sc))
    assert fast.success and slow.message == "completed 101 samples (compiled ROSW2 step)"
    assert_same_result(fast, slow)


def test_compiled_engine_is_the_python_loop_divergence(paper):
    """A run stopped by the divergence check: same sample, joint, status and message."""
    sc = paper_short(paper, max_error=0.004)
    fast = simulate(sc, "smc")
    slow = sampled_loop(sc, "smc", CompiledPlant(sc))
    assert fast.status == "diverged" and "joint" in fast.message
    assert_same_result(fast, slow)


@pytest.mark.parametrize("payload", [False, True])
def test_compiled_engine_is_the_python_loop_faults(fault_base, payload):
    """Sensor, command, actuator faults, a torque limit and a payload, starting and ending
    inside hold intervals: the loops agree bit for bit."""
    sc = many_faults(fault_base, payload)
    fast = simulate(sc, "pd")
    slow = sampled_loop(sc, "pd", CompiledPlant(sc))
    assert fast.success and fast.q_meas is not None
    assert np.any(fast.q_meas != fast.q) and np.any(fast.d != 0.0)
    assert_same_result(fast, slow)


@pytest.mark.parametrize("engine", ["radau", "mujoco"])
def test_every_field_from_every_engine(fault_base, engine):
    """Radau and MuJoCo fill every field the compiled engine does, with its meaning: the
    same faults acting at the same samples, the measured state, the torque limit."""
    sc = many_faults(fault_base)
    fast = simulate(sc, "pd")
    if engine == "radau":
        slow = radau.simulate_radau(sc, "pd")
        assert slow.message == f"completed {len(fast.t)} samples (Radau)"
    else:
        from ftcarm.sim.mujoco_plant import simulate_mujoco

        pytest.importorskip("mujoco")
        slow = simulate_mujoco(sc, "pd")
        assert "MuJoCo" in slow.message
    assert_same_result(fast, slow, exact=False)
    np.testing.assert_allclose(slow.q, fast.q, rtol=0, atol=1e-5)
    np.testing.assert_allclose(slow.q_meas - slow.q, fast.q_meas - fast.q, rtol=0, atol=1e-5)
    np.testing.assert_allclose(slow.tau, fast.tau, rtol=0, atol=1e-2)
    np.testing.assert_array_equal(slow.tau[0], fast.tau[0])


def test_a_radau_failure_is_a_failure_status(paper, monkeypatch):
    """Radau that cannot integrate (the right-hand side turns NaN inside a hold interval)
    ends the run with status "plant failed" and NaN logs from the next sample on."""
    rhs = radau.PlantODE.__call__
    bad = 0.055

    def nan_after(self, t, y):
        return rhs(self, t, y) if t < bad else np.full(2 * self.n, np.nan)

    monkeypatch.setattr(radau.PlantODE, "__call__", nan_after)
    res = radau.simulate_radau(paper, "smc", duration=0.1)
    assert res.status == PLANT_FAILED and not res.success
    assert res.message.startswith("smc: plant failed on [0.05, 0.06] s: Radau: ")
    k = 6  # the state at t = 0.06 is never reached
    assert np.all(np.isfinite(res.q[:k])) and np.all(np.isnan(res.q[k:]))
    assert np.all(np.isnan(res.tau[k:])) and np.all(np.isfinite(res.tau[:k]))


# ---------------------------------------------------------------- the loop, by a recorder


class Recorder:
    """A plant that stands still and records what the loop asks of it."""

    name = "recorder"

    def __init__(self, n, stop_at=None, value=np.nan):
        self.n, self.stop_at, self.value = n, stop_at, value
        self.calls = []
        self.q = self.dq = np.zeros(n)

    def reset(self, q0, dq0, faults):
        self.q, self.dq, self.faults = q0.copy(), dq0.copy(), faults

    def advance(self, u, t0, t1):
        self.calls.append((t0, t1, np.array(u)))
        if self.stop_at is not None and t1 > self.stop_at:
            self.dq = np.full(self.n, self.value)

    def state(self):
        return self.q.copy(), self.dq.copy()


def test_the_loop_splits_holds_and_applies_the_actuator_faults_per_piece(fault_base):
    eff = Efficiency(onset=0.105, end=0.2, alpha=(0.5,) * 4)
    sc = dataclasses.replace(fault_base, faults=(eff,))
    rec = Recorder(4)
    res = sampled_loop(sc, "pd", rec, duration=0.3)
    assert res.success and res.fault_names == ("efficiency.1",)
    pieces = [(round(a, 9), round(b, 9)) for a, b, _ in rec.calls]
    assert (0.1, 0.105) in pieces and (0.105, 0.11) in pieces and (0.19, 0.2) in pieces
    assert len(pieces) == 30 + 1  # 30 hold intervals, one split
    i = pieces.index((0.1, 0.105))
    np.testing.assert_array_equal(rec.calls[i][2], res.tau[10])
    np.testing.assert_array_equal(rec.calls[i + 1][2], 0.5 * res.tau[10])
    np.testing.assert_array_equal(res.fault_active[:, 0], (res.t >= 0.105) & (res.t < 0.2))
    np.testing.assert_array_equal(res.d[11:20], 0.5 * res.tau[11:20])  # d = -(0.5 - 1) tau
    assert np.all(res.d[:11] == 0.0) and np.all(res.d[20:] == 0.0)


@pytest.mark.parametrize(("value", "status"), [(np.nan, "non-finite state"), (1e3, "diverged")])
def test_the_loop_stops_as_the_compiled_one_says(fault_base, value, status):
    rec = Recorder(4, stop_at=0.045, value=value)
    res = sampled_loop(fault_base, "pd", rec, duration=0.1)
    assert res.status == status and not res.success
    assert res.message.startswith(f"pd: {status} at t = 0.05 s, joint 1 (|dq| > ")
    assert np.all(np.isnan(res.q[5:])) and np.all(np.isfinite(res.q[:5]))


def test_the_loop_knows_its_controllers(fault_base):
    with pytest.raises(KeyError, match=r"no controller 'smc'.*it has pd"):
        sampled_loop(fault_base, "smc", Recorder(4))


# ---------------------------------------------------------------- the fault schedule


def friction(onset=0.0, end=math.inf, joints=None, b=5.0, c=50.0, psi=0.05):
    return Friction(onset=onset, end=end, joints=joints, viscous=(b,) * 4, coulomb=(c,) * 4,
                    psi=(psi,) * 4)  # fmt: skip


def test_schedule_order_names_and_activity():
    faults = [Efficiency(onset=0.3 + 1e-13, alpha=(0.5,) * 4), friction(0.5, 1.0, (2,)),
              friction(0.2, joints=(1, 2))]  # fmt: skip
    fs = FaultSchedule(faults, 4, 0.01)
    assert fs.names == instance_names(faults) == ("friction.1", "friction.2", "efficiency.1")
    assert [i.params for i in fs.instances] == [faults[1], faults[2], faults[0]]
    assert fs.instances[2].onset == 30 * 0.01  # snapped onto the sample
    assert fs.events == (0.2, 0.3, 0.5, 1.0)
    assert fs.active(0.4999) == (False, True, True)
    assert fs.active(0.5) == (True, True, True)
    assert fs.active(1.0) == (False, True, True)  # onset <= t < end
    assert fs.active(0.0) == (False, False, False) and not fs.forced(fs.active(0.0))
    assert fs.splits(0.49, 0.5) == [0.49, 0.5]  # an event at an end splits nothing
    assert fs.splits(0.195, 0.31) == [0.195, 0.2, 0.3, 0.31]
    assert not fs.sensed and not fs.loaded(fs.active(0.6))


def test_schedule_forces_add_on_their_joints():
    fs = FaultSchedule([friction(joints=(2,)), friction(joints=(1, 2), b=1.0, c=2.0)], 4, 0.01)
    q, dq = np.zeros(4), np.array([0.01, -0.02, 0.03, 0.0])
    f, slope = fs.force(fs.active(0.0), q, dq)

    def fr(b, c, v, psi=0.05):
        return b * v + c * np.tanh(v / psi), b + c / psi * (1.0 - np.tanh(v / psi) ** 2)

    np.testing.assert_allclose(f, [fr(1, 2, 0.01)[0], fr(5, 50, -0.02)[0] + fr(1, 2, -0.02)[0],
                                   0.0, 0.0], rtol=1e-14)  # fmt: skip
    np.testing.assert_allclose(slope[1], fr(5, 50, -0.02)[1] + fr(1, 2, -0.02)[1], rtol=1e-14)
    assert slope[2] == slope[3] == 0.0
    # joint by joint: the same numbers; a law for one joint at a time falls back to it
    inst = fs.instances[0]

    def scalar_law(viscous, coulomb, psi, q, dq):
        th = math.tanh(dq / psi)
        return viscous * dq + coulomb * th, viscous + coulomb / psi * (1.0 - th * th)

    fs.instances = (dataclasses.replace(inst, law=scalar_law), fs.instances[1])
    f2, slope2 = fs.force(fs.active(0.0), q, dq)
    assert not fs.joints_at_once
    np.testing.assert_allclose(f2, f, rtol=1e-15)
    np.testing.assert_allclose(slope2, slope, rtol=1e-15)


def test_schedule_signal_side_faults():
    ts = 0.01
    fs = FaultSchedule([Efficiency(onset=0.02, alpha=(0.5,) * 4),
                        StuckActuator(onset=0.03, end=0.05, joints=(4,)),
                        CommandDelay(onset=0.02, joints=(1,), samples=(2.0,) * 4),
                        EncoderOffset(onset=0.02, joints=(2,), offset=(0.1,) * 4),
                        SensorFreeze(onset=0.03, joints=(3,)), Payload(onset=0.04, mass=1.0)],
                       4, ts, tau_max=(100.0, 100.0, 12.0, 100.0))  # fmt: skip
    cmds, applied, seen = [], [], []
    for k in range(7):
        act = fs.active(k * ts)
        q = np.full(4, float(k))
        qm, _ = fs.sensor(act, q, -q, k, k * ts)
        seen.append(qm)
        u = fs.command(act, np.full(4, 10.0 + k), k * ts)
        cmds.append(u)
        applied.append(fs.actuator(act, u, k * ts))
        np.testing.assert_array_equal(fs.actuator(act, u, k * ts), applied[-1])  # in the hold
    cmds, applied, seen = np.array(cmds), np.array(applied), np.array(seen)
    # command delay on joint 1 from sample 2: the command of 2 samples before
    np.testing.assert_array_equal(cmds[:, 0], [10, 11, 10, 11, 12, 13, 14])
    np.testing.assert_array_equal(cmds[:, 1], 10.0 + np.arange(7))
    # efficiency from sample 2; joint 3 limited to 12 N·m first; joint 4 stuck at samples 3, 4
    np.testing.assert_array_equal(applied[:, 1], [10, 11, 6, 6.5, 7, 7.5, 8])
    np.testing.assert_array_equal(applied[:, 2], [10, 11, 6, 6, 6, 6, 6])
    np.testing.assert_array_equal(applied[:, 3], [10, 11, 6, 6.5, 6.5, 7.5, 8])
    # encoder offset on joint 2 from sample 2; joint 3 frozen from sample 3 at sample 2's
    np.testing.assert_array_equal(seen[:, 1], np.arange(7) + np.where(np.arange(7) >= 2, 0.1, 0))
    np.testing.assert_array_equal(seen[:, 2], [0, 1, 2, 2, 2, 2, 2])
    np.testing.assert_array_equal(seen[:, 0], np.arange(7))
    assert fs.sensed and fs.loaded(fs.active(0.04)) and not fs.loaded(fs.active(0.039))
    fs.reset()
    assert all(np.all(m == 0.0) for m in fs.memory)
