"""The lane-major batch kernel equals the one-run loop bit for bit (ftcarm.codegen.template)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.sim.simulator import LOGS, simulate, simulate_batch
from tests.conftest import short_scenario


def _variants(paper):
    base = short_scenario(paper, duration=0.8, friction=0.2, eff=0.4)
    fric, eff = base.faults
    ctrl = base.controllers["smc_rbf"]
    return [
        base,
        base.replace(mass_scale=1.25),
        base.replace(faults=(dataclasses.replace(fric, onset=0.2049), eff)),  # mid-interval
        base.replace(faults=(fric, dataclasses.replace(eff, onset=0.2033, alpha=(0.3,) * 4))),
        base.replace(faults=(dataclasses.replace(fric, coulomb=(80.0,) * 4), eff)),
        base.replace(controllers={"smc_rbf": dataclasses.replace(ctrl, k=(5.0, 5.0, 5.0, 3.0))}),
        # no fault acts (onsets after the end): the same module; a batch that mixes fault
        # kinds, split into groups, is test_fast_path's
        dataclasses.replace(
            base, faults=tuple(dataclasses.replace(f, onset=5.0) for f in base.faults)
        ),
        base.replace(  # diverges: the row must stop where the one-run loop stops
            simulation=dataclasses.replace(base.simulation, max_error=2e-4)
        ),
    ]


def test_lanes_equal_simulate_bit_for_bit(paper):
    """40 runs in 32 lanes: one full chunk and one of 8 (24 lanes copy a run, unwritten).
    One module (32 lanes) serves both, so the test compiles once."""
    variants = _variants(paper)
    scs = [dataclasses.replace(sc, name=f"{sc.name}-{i}") for i in range(5) for sc in variants]
    batch = simulate_batch(scs, "smc_rbf", lanes=32)
    assert not batch[7].success and batch[7].status == "diverged"
    singles = [simulate(sc, "smc_rbf") for sc in variants]  # the name is not in the logs
    for j, got in enumerate(batch):
        ref = singles[j % len(variants)]
        assert got.status == ref.status and got.message == ref.message
        for name in LOGS:
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
        np.testing.assert_array_equal(got.W_final, ref.W_final)


def test_lanes_group_by_sample_time(paper):
    base = short_scenario(paper, duration=0.5)
    fast = dataclasses.replace(
        base, simulation=dataclasses.replace(base.simulation, sample_time=0.005)
    )
    out = simulate_batch([base, fast, base], "smc", lanes=32)
    assert [len(r.t) for r in out] == [51, 101, 51]
    np.testing.assert_array_equal(out[1].q, simulate(fast, "smc").q)


def test_negative_lanes_refused(paper):
    with pytest.raises(ValueError, match="lanes"):
        simulate_batch([paper], "smc", lanes=-1)


def test_a_stepped_batch_is_simulate_bit_for_bit(paper):
    """The 8 variants, 5 times, stepped one sample at a time in 32 lanes (two chunks, the
    module test_lanes_equal_simulate_bit_for_bit runs) with smc_rbf compiled into the step
    and a zero residual: every run equals simulate's, the diverging one included."""
    from ftcarm import Simulation  # ftcarm.sim.stepping.Simulation

    variants = _variants(paper)
    scs = [dataclasses.replace(sc, name=f"{sc.name}-{i}") for i in range(5) for sc in variants]
    sim = Simulation(scs, base="smc_rbf", lanes=32)
    obs = sim.reset()
    assert obs.q.shape == (40, 4) and obs.alive.all()
    while not sim.done:
        obs = sim.step(np.zeros((40, 4)))
    assert sim.status()[7] == "diverged" and not obs.alive.any()
    singles = [simulate(sc, "smc_rbf") for sc in variants]
    for j in range(40):
        got, ref = sim.result(j), singles[j % len(variants)]
        assert got.status == ref.status and got.message == ref.message
        for name in (*LOGS, "fault_active"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step()
    again = sim.reset()  # a new episode: every run at rest on its reference's first sample
    assert sim.k == 0 and again.alive.all() and sim.status() == ("ok",) * 40
    np.testing.assert_array_equal(again.q, again.qd)
    np.testing.assert_array_equal(again.dq, np.zeros((40, 4)))
