"""A controller of the user's own in the loop: ``ftcarm.simulate(scenario, controller=obj)``
(the Python sampled loop on the compiled engine's plant step, ftcarm.sim.simulator)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.sim.simulator import simulate
from tests.conftest import OWN_PD_MODULE, short_scenario


class PDG:
    """PD plus gravity written out in NumPy: pd_g's law, ``Kp e + Kd ė + G(q)``."""

    name = "my_pd_g"

    def __init__(self, arm, params: PDGParams, mutate: bool = False) -> None:
        self.arm, self.kp, self.kd = arm, np.array(params.kp), np.array(params.kd)
        self.mutate = mutate

    def step(self, t, q, dq, ref, state):
        qd, dqd, _ = ref
        tau = self.kp * (qd - q) + self.kd * (dqd - dq) + self.arm.gravity(q)
        if self.mutate:  # the loop hands copies: this changes nothing
            q[:] = 0.0
            dq[:] = 1e3
        return tau, state


class CountingPD(PDG):
    """PD+G with a state of its own (the samples seen) and an initial_state."""

    def initial_state(self):
        return np.zeros(1)

    def step(self, t, q, dq, ref, state):
        tau, _ = super().step(t, q, dq, ref, state)
        return tau, state + 1.0


@pytest.fixture(scope="module")
def pd_scenario(paper):
    return short_scenario(paper, 2.0, friction=0.5, eff=1.0).replace(
        controllers={"pd": PDGParams()}
    )


@pytest.fixture(scope="module")
def compiled_pd(pd_scenario):
    return simulate(pd_scenario, "pd")


def test_a_python_pd_g_is_pd_g(pd_scenario, compiled_pd) -> None:
    """The same law in NumPy, with the faults of the paper scenario (friction from 0.5 s,
    efficiency 0.5 from 1 s), gives pd_g's run to 1e-12."""
    own = simulate(pd_scenario, PDG(pd_scenario.arm, PDGParams()))
    assert own.success and own.controller == "my_pd_g"
    assert own.q.shape == compiled_pd.q.shape
    for name in ("q", "dq", "tau", "d"):
        err = np.abs(getattr(own, name) - getattr(compiled_pd, name)).max()
        scale = np.abs(getattr(compiled_pd, name)).max()
        assert err <= 1e-12 * max(scale, 1.0), (name, err)
    np.testing.assert_array_equal(own.fault_active, compiled_pd.fault_active)
    assert own.signals == {} and own.state_final.size == 0


def test_its_state_is_its_own_and_its_inputs_are_copies(pd_scenario, compiled_pd) -> None:
    counted = simulate(pd_scenario, CountingPD(pd_scenario.arm, PDGParams(), mutate=True))
    assert counted.state_final.tolist() == [len(counted.t)]  # one step per sample
    plain = simulate(pd_scenario, PDG(pd_scenario.arm, PDGParams()))
    np.testing.assert_array_equal(counted.q, plain.q)  # mutating its q changed nothing


class Wrong:
    name = "wrong"

    def __init__(self, out):
        self.out = out

    def step(self, t, q, dq, ref, state):
        return self.out


@pytest.mark.parametrize(
    ("out", "match"),
    [
        (np.zeros(4), r"wrong.step: expected \(tau, state\)"),
        ((np.zeros(3), None), r"wrong.step: tau of shape \(3,\), expected \(4,\)"),
        (("a", None), "wrong.step: tau must be numbers"),
    ],
)
def test_a_wrong_step_is_one_error_naming_it(pd_scenario, out, match) -> None:
    with pytest.raises(ValueError, match=match):
        simulate(pd_scenario, Wrong(out))


def test_an_object_without_step_is_refused(pd_scenario) -> None:
    with pytest.raises(TypeError, match="object with a step"):
        simulate(pd_scenario, object())


def test_on_mujoco_too(pd_scenario) -> None:
    """``[plant] engine = "mujoco"``: the same sampled loop on MuJoCo's plant; the NumPy
    PD+G is pd_g there too."""
    pytest.importorskip("mujoco")
    sc = dataclasses.replace(pd_scenario, engine="mujoco")
    ours, theirs = simulate(sc, PDG(sc.arm, PDGParams())), simulate(sc, "pd")
    assert ours.success and "MuJoCo" in ours.message
    assert np.abs(ours.q - theirs.q).max() <= 1e-12


def test_run_and_compare_take_module_attribute(tmp_path, monkeypatch, capsys) -> None:
    """``--controllers smc,my_ctrl:PDG``: a controller of your own beside a registered one
    in ``ftcarm run`` (its CSV, metrics and diagnosis) and ``ftcarm compare``; a path that
    does not import is exit status 2 and one line naming it."""
    import json

    from ftcarm.cli import main
    from tests.conftest import short_scenario_file

    (tmp_path / "my_ctrl.py").write_text(OWN_PD_MODULE)
    monkeypatch.chdir(tmp_path)  # the module beside you, as `python -m` finds it
    scenario = str(short_scenario_file(tmp_path))
    out = tmp_path / "run"
    argv = ["-q", "run", scenario, "--controllers", "smc,my_ctrl:PDG", "--out", str(out),
            "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    assert (out / "my_pd_g.csv").exists() and (out / "smc.csv").exists()
    metrics = (out / "metrics.csv").read_text()
    assert "my_pd_g" in metrics and "smc" in metrics
    cmp = tmp_path / "cmp"
    assert main(["-q", "compare", scenario, "--controllers", "smc,my_ctrl:PDG", "--out",
                 str(cmp), "--no-figures"]) == 0  # fmt: skip
    rows = json.loads((cmp / "comparison.json").read_text())["controllers"]
    assert {r["controller"]: r["type"] for r in rows} == {"smc": "smc", "my_pd_g": "python"}
    capsys.readouterr()
    assert main(["-q", "run", scenario, "--controllers", "nope:PDG", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--controllers" in err[0] and "nope" in err[0]


def test_a_scenario_declares_one_of_your_own(tmp_path, monkeypatch, capsys) -> None:
    """``[controllers.mine] object = "my_ctrl:PDG"`` in a scenario: ``ftcarm run`` runs it
    beside the scenario's others under the table's name, and the resolved scenario.toml
    keeps it; a malformed path is exit status 2 naming the key."""
    from ftcarm.cli import main
    from ftcarm.config.scenario import load_scenario
    from tests.conftest import short_scenario_with

    (tmp_path / "my_ctrl.py").write_text(OWN_PD_MODULE)
    monkeypatch.chdir(tmp_path)
    path = short_scenario_with(tmp_path, '[controllers.mine]\nobject = "my_ctrl:PDG"')
    sc = load_scenario(path)
    assert sc.own_controllers == {"mine": "my_ctrl:PDG"} and "mine" not in sc.controllers
    out = tmp_path / "run"
    assert main(["-q", "run", str(path), "--out", str(out), "--no-figures"]) == 0
    assert {p.name for p in out.glob("*.csv")} >= {"smc.csv", "smc_rbf.csv", "mine.csv"}
    assert 'object = "my_ctrl:PDG"' in (out / "scenario.toml").read_text()
    assert load_scenario(out / "scenario.toml").own_controllers == sc.own_controllers
    bad = short_scenario_with(tmp_path, '[controllers.mine]\nobject = "my_ctrl"')
    capsys.readouterr()
    assert main(["-q", "run", str(bad), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controllers.mine.object" in err[0]
