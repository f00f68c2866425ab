"""simulate(): status of failed runs, NaN tails, and the batch form's grouping."""

from __future__ import annotations

import dataclasses

import numpy as np

from ftcarm.sim.simulator import simulate, simulate_batch
from tests.conftest import short_scenario


def test_diverged_run_has_status_time_and_joint(paper):
    sc = short_scenario(paper, duration=1.0)
    sc = sc.replace(simulation=dataclasses.replace(sc.simulation, max_error=1e-4))
    res = simulate(sc, "smc")
    assert not res.success and res.status == "diverged"
    assert "diverged at t = " in res.message and "joint" in res.message
    k = int(np.argmax(np.isnan(res.q[:, 0])))
    assert k > 0 and np.all(np.isnan(res.q[k:])) and np.all(np.isfinite(res.q[:k]))


def test_ok_run_status(paper):
    res = simulate(short_scenario(paper, duration=0.5), "smc")
    assert res.success and res.status == "ok" and res.message.startswith("completed")


def test_batch_groups_by_shape_and_keeps_order(paper):
    base = short_scenario(paper, duration=0.5)
    # base's efficiency fault is after its end (short_scenario): no file's, so dataclasses.replace
    fast = dataclasses.replace(
        base, simulation=dataclasses.replace(base.simulation, sample_time=0.005)
    )
    heavy = dataclasses.replace(base, mass_scale=1.3)
    scs = [base, fast, heavy]
    out = simulate_batch(scs, "smc_rbf")
    assert [len(r.t) for r in out] == [51, 101, 51]
    for sc, r in zip(scs, out, strict=True):
        ref = simulate(sc, "smc_rbf")
        np.testing.assert_array_equal(r.q, ref.q)
        np.testing.assert_array_equal(r.d_hat, ref.d_hat)
        assert r.status == ref.status
