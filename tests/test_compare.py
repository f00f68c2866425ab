"""`ftcarm compare`: the controllers it picks, what it writes, and what it refuses."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ftcarm import components
from ftcarm.analysis.compare import comparison_scenario
from ftcarm.cli import main
from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.errors import ConfigError
from tests.conftest import short_scenario_file as _short


def test_default_is_every_registered_controller_with_the_scenarios_own_gains(tmp_path):
    path = _short(tmp_path, {"eta = [42.25, 42.25, 39.0, 39.0]      #": "eta = 5.0 #"})
    sc = comparison_scenario(path, None)
    assert list(sc.controllers) == list(components.CONTROLLERS)
    assert sc.controllers["smc"].eta == (5.0,) * 4  # the scenario's table
    assert sc.controllers["pd_g"] == PDGParams()  # the component's defaults


def test_names_are_checked():
    with pytest.raises(ConfigError) as info:
        comparison_scenario("paper", ["smc", "lqr"])
    assert info.value.key == "lqr" and "unknown controller" in info.value.message
    assert "pd_g" in info.value.message  # says what is known
    with pytest.raises(ConfigError, match="twice"):
        comparison_scenario("paper", ["smc", "smc"])
    with pytest.raises(ConfigError, match="names no controller"):
        comparison_scenario("paper", [])


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cmp")
    # pd_g with a derivative gain the sampled loop cannot hold: it diverges (a result)
    path = _short(tmp, {"[controllers.smc]": '[controllers.wild]\ntype = "pd_g"\nkd = 400.0\n'
                                               "\n[controllers.smc]"})  # fmt: skip
    out = tmp / "out"
    status = main(["compare", str(path), "--controllers", "smc,pd_g,wild", "--out", str(out),
                   "-q"])  # fmt: skip
    return status, out


def test_writes_one_row_per_controller(compared):
    status, out = compared
    assert status == 0
    names = {p.name for p in out.iterdir()}
    assert {"comparison.md", "comparison.json", "summary.json", "metrics.csv", "smc.csv",
            "pd_g.csv", "wild.csv", "compare_error.png", "compare_torque.png",
            "compare_metrics.png", "scenario.toml", "manifest.json"} == names  # fmt: skip
    data = json.loads((out / "comparison.json").read_text())
    rows = {r["controller"]: r for r in data["controllers"]}
    assert list(rows) == ["smc", "pd_g", "wild"]
    summary = json.loads((out / "summary.json").read_text())["controllers"]
    for name in ("smc", "pd_g"):
        assert rows[name]["status"] == "ok"
        np.testing.assert_allclose(rows[name]["overall"]["rmse_deg"], summary[name]["rmse_deg"])
        assert len(rows[name]["phases"]) == 3 and len(rows[name]["faults"]) == 2
    assert rows["pd_g"]["params"] == {"kp": list(PDGParams().kp), "kd": list(PDGParams().kd)}
    assert rows["wild"]["status"] == "diverged" and "diverged at t = " in rows["wild"]["message"]
    assert rows["wild"]["overall"]["rmse_deg"] == [None] * 4  # NaN as null: strict JSON
    md = (out / "comparison.md").read_text()
    for name in rows:
        assert f"| `{name}` |" in md
    assert "wild: diverged at t = " in md
    # SMC chatters and PD + G does not: the chattering index says so
    assert min(rows["smc"]["overall"]["tv_rate"]) > 100 * max(rows["pd_g"]["overall"]["tv_rate"])


def test_bad_input_is_one_line_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "comparison.md").write_text("my notes")
    assert main(["compare", "paper", "--controllers", "smc,nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--controllers" in err[0] and "nope" in err[0]
    assert main(["compare", "paper", "--controllers", "pd_g", "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "comparison.md" in err and "not written by ftcarm" in err
    assert (out / "comparison.md").read_text() == "my notes"
    assert sorted(p.name for p in out.iterdir()) == ["comparison.md"]


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        ({"[controllers.smc]": '[controllers.x]\ntype = "lqr"\n\n[controllers.smc]'},
         "controllers.x.type: must be one of"),
        ({"[controllers.smc]": '[controllers.x]\ntype = "ctc"\nkp = [1, 2]\n\n[controllers.smc]'},
         "controllers.x.kp: expected 4 numbers"),
        ({"[plant]\n": "[plant]\ntorque_limit = 0\n"}, "plant.torque_limit: must be > 0"),
    ],
)  # fmt: skip
def test_bad_scenarios_are_one_line_exit_2(tmp_path, capsys, edit, words):
    path = _short(tmp_path, edit)
    for cmd in (["run", str(path)], ["compare", str(path), "--controllers", "smc"]):
        assert main([*cmd, "--out", str(tmp_path / "o"), "-q"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and str(path) in err[0], err
    assert not (tmp_path / "o").exists()
