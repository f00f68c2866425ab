"""`ftcarm tune`: the objective, the search space, a resumable seeded study, bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

pytest.importorskip("optuna")

from ftcarm.analysis.tune import (
    DEFAULT_OBJECTIVE,
    FAILED_COST,
    cost,
    parse_objective,
    scaled,
    tunable,
    tune,
    tuning_draws,
)
from ftcarm.cli import main
from ftcarm.components.controllers.smc import SMCParams
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario, short_scenario_file


def test_objective_text():
    assert parse_objective(None) == DEFAULT_OBJECTIVE
    assert parse_objective("rmse_deg=2, energy=1e-6") == {"rmse_deg": 2.0, "energy": 1e-6}
    assert parse_objective("max_error_deg") == {"max_error_deg": 1.0}
    for text, key, message in (("rmse=1", "rmse", "unknown metric"),
                               ("rmse_deg=-1", "rmse_deg", ">= 0"),
                               ("rmse_deg=x", "rmse_deg", "not a number"),
                               ("rmse_deg=0", "", "weight > 0")):  # fmt: skip
        with pytest.raises(ConfigError) as info:
            parse_objective(text)
        assert info.value.source == "--objective" and info.value.key == key
        assert message in info.value.message


def test_search_space_and_scaling():
    p = SMCParams()
    assert tunable(p) == ["lambda", "eta", "k"]
    q = scaled(p, {"eta": 0.5, "k": 2.0})
    assert q.eta == tuple(0.5 * x for x in p.eta) and q.k == tuple(2 * x for x in p.k)
    assert q.lam == p.lam
    rbf = load_scenario("paper").controllers["smc_rbf"]
    assert tunable(rbf) == ["lambda", "eta", "k", "rbf.width", "rbf.gain", "rbf.leakage"]
    assert scaled(rbf, {"rbf.gain": 3.0}).rbf.gain == pytest.approx(3 * rbf.rbf.gain)


def test_cost_is_the_weighted_mean_over_draws(paper):
    sc = short_scenario(paper, 1.0)
    res = simulate(sc, "smc")
    m = res.metrics()["overall"]
    expected = np.mean(m["rmse_deg"]) + 1e-4 * np.mean(m["tv_rate"])
    assert cost([res, res], DEFAULT_OBJECTIVE) == pytest.approx(expected)
    slow = dataclasses.replace(sc.simulation, max_speed=1e-3)  # every run "diverges" at once
    bad = simulate(sc.replace(simulation=slow), "smc")
    assert not bad.success
    assert cost([res, bad], DEFAULT_OBJECTIVE) == pytest.approx((expected + FAILED_COST) / 2)


def test_tuning_draws_differ_from_the_evaluation_draws(paper):
    from ftcarm.analysis.sweep import load_sweep, run_scenario

    draws = tuning_draws(paper, "smc", "paper-robustness", 3)
    spec = load_sweep("paper-robustness")
    evaluation = [run_scenario(spec, i) for i in range(3)]
    onsets = {f.onset for d in draws for f in d.faults}
    assert len(onsets) == 6 and not onsets & {f.onset for d in evaluation for f in d.faults}
    assert all(list(d.controllers) == ["smc"] for d in draws)


@pytest.fixture
def short(tmp_path):
    sc = load_scenario(short_scenario_file(tmp_path))
    # 1 s: the efficiency fault (at 2 s) never acts, which no file may say (Scenario.replace
    # refuses it); the same kernel as the 3 s scenario
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration=1.0))


def test_study_is_seeded_resumable_and_writes_a_fragment(short, tmp_path):
    out = tmp_path / "tune"
    first = tune(short, "smc", out, trials=3, progress=False)
    assert first.trials == 3 and first.best_cost <= first.default_cost
    data = json.loads((out / "tune.json").read_text())
    assert [t["number"] for t in data["trials"]] == [0, 1, 2]
    assert data["trials"][0]["scales"] == {"lambda": 1.0, "eta": 1.0, "k": 1.0}  # untuned first
    again = tune(short, "smc", out, trials=5, progress=False)  # resumes: 2 more
    more = json.loads((out / "tune.json").read_text())["trials"]
    assert again.trials == 5 and more[:3] == data["trials"]
    # the same seed in a fresh folder draws the same trials
    other = tune(short, "smc", tmp_path / "other", trials=3, progress=False)
    other_trials = json.loads((tmp_path / "other" / "tune.json").read_text())["trials"]
    assert other_trials == data["trials"] and other.best_cost == first.best_cost
    # tuned.toml is a scenario fragment: pasted in, it loads to the tuned gains
    fragment = (out / "tuned.toml").read_text()
    table = fragment.replace("[controllers.smc]", '[controllers.smc_tuned]\ntype = "smc"')
    (tmp_path / "s").mkdir()
    path = short_scenario_file(
        tmp_path / "s", {"[controllers.smc_rbf]": f"{table}\n[controllers.smc_rbf]"}
    )
    tuned = load_scenario(path).controllers["smc_tuned"]
    np.testing.assert_allclose(tuned.eta, again.best_params.eta, rtol=1e-15)
    # another objective in the same folder is refused, unless fresh
    with pytest.raises(ConfigError, match="other settings"):
        tune(short, "smc", out, trials=5, weights={"rmse_deg": 1.0}, progress=False)
    assert tune(short, "smc", out, trials=2, weights={"rmse_deg": 1.0}, fresh=True,
                progress=False).trials == 2  # fmt: skip


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    out = tmp_path / "t"
    for args, words in ((["--controller", "smc", "--objective", "speed=1"], "unknown metric"),
                        (["--controller", "lqr"], "unknown controller"),
                        (["--controller", "smc", "--trials", "0"], "--trials"),
                        (["--controller", "smc", "--draws", "0"], "--draws")):  # fmt: skip
        assert main(["tune", "paper", *args, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert not out.exists()
    out.mkdir()
    (out / "tuned.toml").write_text("mine")
    assert main(["tune", "paper", "--controller", "smc", "--trials", "1", "--out", str(out)]) == 2
    assert "not written by ftcarm" in capsys.readouterr().err
    assert (out / "tuned.toml").read_text() == "mine"


def test_the_draws_are_bounded_before_any_work(paper, tmp_path, monkeypatch):
    monkeypatch.setenv("FTCARM_MAX_MEMORY", "5000000")  # 5 MB: 2 paper runs fit, 8 do not
    with pytest.raises(ConfigError) as info:
        tune(paper, "smc", tmp_path / "t", trials=1, draws=8, spec="paper-robustness",
             progress=False)  # fmt: skip
    assert info.value.source == "--draws" and "memory" in info.value.message
    assert not (tmp_path / "t").exists()
