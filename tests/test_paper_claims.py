"""The paper's claims, on our arm (docs/paper.md §6.5): the shape of Table 2, not its numbers."""

from __future__ import annotations

import dataclasses

import numpy as np

from ftcarm.components.metrics import correlation
from ftcarm.sim.simulator import simulate


def _phase(res, t0, t1):
    return res.rmse(t0=t0, t1=t1)


def test_both_runs_complete(paper_runs):
    for res in paper_runs.values():
        assert res.success, res.message
        assert res.q.shape == (3001, 4)
        assert np.all(np.isfinite(res.q))


def test_controllers_alike_before_the_faults(paper_runs):
    smc = _phase(paper_runs["smc"], 0, 10)
    rbf = _phase(paper_runs["smc_rbf"], 0, 10)
    after = _phase(paper_runs["smc"], 10, 20)
    # Both at the chattering floor, far below what the faults cause afterwards.
    assert np.all(smc < 0.1) and np.all(rbf < 0.1)
    assert np.all(np.abs(smc - rbf) < 0.05)
    assert np.all(np.maximum(smc, rbf) < 0.2 * after)


def test_smc_rbf_better_overall_and_in_each_fault_phase(paper_runs):
    smc, rbf = paper_runs["smc"], paper_runs["smc_rbf"]
    assert np.all(rbf.rmse() < smc.rmse())
    assert np.all(_phase(rbf, 10, 20) < _phase(smc, 10, 20))
    assert np.all(_phase(rbf, 20, None) < _phase(smc, 20, None))


def test_smc_rbf_at_least_twice_better_after_efficiency_loss(paper_runs):
    ratio = _phase(paper_runs["smc"], 20, None) / _phase(paper_runs["smc_rbf"], 20, None)
    assert np.all(ratio >= 2.0), ratio


def test_estimate_follows_lumped_uncertainty_after_faults(paper_runs):
    res = paper_runs["smc_rbf"]
    before = res.t < 10
    after = res.t >= 10
    # Nothing to estimate before the faults: d_t is exactly zero there.
    assert np.all(res.d[before] == 0.0)
    r = correlation(res.d[after], res.d_hat[after])
    assert np.all(r > 0.5), r
    # And the estimate removes a large part of the uncertainty's energy.
    err = np.sqrt(np.mean((res.d[after] - res.d_hat[after]) ** 2, axis=0))
    rms = np.sqrt(np.mean(res.d[after] ** 2, axis=0))
    assert np.all(err < 0.8 * rms)


def test_plain_smc_has_no_estimate(paper_runs):
    assert np.all(paper_runs["smc"].d_hat == 0.0)


def test_printed_adaptation_sign_tracks_worse(paper, paper_runs):
    p = paper.controllers["smc_rbf"]
    printed = dataclasses.replace(p, rbf=dataclasses.replace(p.rbf, law="printed"))
    sc = paper.replace(controllers={"printed": printed})
    res = simulate(sc, "printed")
    good = paper_runs["smc_rbf"]
    assert np.all(res.rmse() > good.rmse())
    assert np.all(_phase(res, 20, None) > _phase(good, 20, None))


def test_spread_centres_also_beat_smc(paper, paper_runs):
    p = paper.controllers["smc_rbf"]
    for layout in ("grid", "lhs"):
        spread = dataclasses.replace(p, rbf=dataclasses.replace(p.rbf, centers=layout))
        res = simulate(paper.replace(controllers={layout: spread}), layout)
        assert res.success
        assert np.all(_phase(res, 20, None) < _phase(paper_runs["smc"], 20, None))
