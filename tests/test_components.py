"""The component core: registries, parameter declarations, sweep paths, fault composition.

Per-component laws are tested in their own files (test_controllers.py, test_pd_g.py,
test_torque_bias.py, test_integrator.py); here what every component gets from the core.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm import components, paths
from ftcarm._toml import Reader, parse
from ftcarm.cli import main
from ftcarm.controllers.pd_g import PDGParams
from ftcarm.errors import ConfigError
from ftcarm.faults import Efficiency, Friction
from ftcarm.oracles.radau import simulate_radau
from ftcarm.scenario import load_scenario
from ftcarm.simulator import simulate
from ftcarm.sweep import load_sweep, run_scenario
from tests.conftest import short_scenario_file


def test_every_component_has_its_parts():
    for name in components.CONTROLLERS:
        mod = components.controller(name)
        for attr in ("NAME", "SUMMARY", "EQUATIONS", "TERMS", "SIGNALS", "Params", "STEP",
                     "WORKSPACE", "pack", "initial_state", "default_params"):  # fmt: skip
            assert hasattr(mod, attr), f"{name}.{attr}"
        assert mod.NAME == name and mod.default_params(4).kind == name
        assert mod.TERMS in ("MCG", "G")
    for kind in components.FAULTS:
        mod = components.fault(kind)
        assert mod.NAME == kind and mod.Params.kind == kind
        law = {"force": "FORCE", "actuator": "ACTUATOR", "command": "COMMAND",
               "sensor": "SENSOR", "plant": None}[mod.EFFECT]  # fmt: skip
        assert law is None or hasattr(mod, law), f"{kind}.{law}"
        if mod.EFFECT == "plant":  # a payload scales its mass, a field of its own
            assert set(mod.SCALED) <= {f.name for f in dataclasses.fields(mod.Params)}
        else:
            assert set(mod.SCALED) <= set(mod.LEVELS)
        assert getattr(mod, "STATE", 0) >= 0 and not (
            mod.EFFECT == "force" and getattr(mod, "STATE", 0)
        )


def test_cli_lists_and_shows(capsys):
    assert main(["controller", "list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(components.CONTROLLERS)
    assert main(["fault", "list"]) == 0
    assert "eq. (5)" in capsys.readouterr().out
    assert main(["controller", "show", "smc_rbf"]) == 0
    out = capsys.readouterr().out
    assert "lambda = [42.25, 42.25, 39.0, 39.0]" in out and "[controllers.smc_rbf.rbf]" in out
    assert "\ngain = 0.4  # adaptation gain" in out
    assert main(["fault", "show", "efficiency"]) == 0
    assert "# alpha (required): efficiency α" in capsys.readouterr().out
    assert main(["fault", "show", "nope"]) == 2
    assert "unknown fault kind 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(components.CONTROLLERS))
def test_controller_params_round_trip_through_toml(name):
    """What params_toml writes, read_params reads back to the same value."""
    comp = components.controller(name)
    p = comp.default_params(4)
    fields = components.numeric_fields(p)

    def away(v):
        if isinstance(v, tuple):
            return tuple(x * 1.5 + 0.25 for x in v)
        return v + 1 if isinstance(v, int) else v * 1.5

    for path in fields:  # every numeric field away from its default
        p = paths._with(p, path, away)
    text = "[c]\n" + "\n".join(components.params_toml(p, "c"))
    table = parse("<t>", text)["c"]
    back = components.read_params(type(p), Reader("<t>", table, "c"), 4, comp.default_params(4))
    assert back == p


def test_unknown_key_names_the_component_table(tmp_path):
    edit = {"k = [10.5, 10.5, 10.5, 7.0]": "k = [10.5, 10.5, 10.5, 7.0]\ngain = 3"}
    with pytest.raises(ConfigError) as info:
        load_scenario(short_scenario_file(tmp_path, edit))
    assert info.value.key == "controllers.smc.gain" and "unknown key" in info.value.message
    edit = {'kind = "friction"': 'kind = "backlash"'}
    with pytest.raises(ConfigError) as info:
        load_scenario(short_scenario_file(tmp_path, edit))
    assert info.value.key == "faults[1].kind" and "torque_bias" in info.value.message


def test_two_frictions_and_an_ending_efficiency_loss_match_radau(paper):
    """Instances of one kind add, each with its own onset, end and joints; hold intervals
    split at every onset and end (here inside them), as the Radau oracle does."""
    psi = (0.05, 0.05, 0.025, 0.35)
    faults = (
        Friction(viscous=(2.0,) * 4, coulomb=(5.0,) * 4, psi=psi, onset=0.2, joints=(1, 2)),
        Friction(viscous=(1.0,) * 4, coulomb=(3.0,) * 4, psi=psi, onset=0.405, end=0.8025),
        Efficiency(alpha=(0.6,) * 4, onset=0.3, end=0.6055, joints=(3,)),
    )
    sim = dataclasses.replace(paper.simulation, duration=1.0, substeps=20)
    sc = paper.replace(simulation=sim, faults=faults, controllers={"pd": PDGParams()})
    fast, radau = simulate(sc, "pd"), simulate_radau(sc, "pd", rtol=1e-9, atol=1e-11)
    assert fast.success and radau.success
    assert np.abs(fast.q - radau.q).max() < 5e-5
    # d depends on q̇ through the stiff tanh (slope up to 200 N·m·s/rad here): each run's
    # own d is checked against the formula below, and both are zero before any onset.
    assert np.all(fast.d[:20] == 0.0) and np.all(radau.d[:20] == 0.0)
    assert fast.fault_names == ("friction.1", "friction.2", "efficiency.1")
    k = 50  # t = 0.5: both frictions, the efficiency loss on joint 3 only
    v = fast.dq[k]
    f1 = 2.0 * v + 5.0 * np.tanh(v / np.array(psi))
    f2 = 1.0 * v + 3.0 * np.tanh(v / np.array(psi))
    expected = np.where([True, True, False, False], f1, 0.0) + f2
    expected[2] += 0.4 * fast.tau[k, 2]  # -(alpha - 1) tau
    np.testing.assert_allclose(fast.d[k], expected, rtol=1e-12, atol=1e-12)
    assert fast.fault_active[k].tolist() == [1, 1, 1] and fast.fault_active[-1].tolist() == [
        1,
        0,
        0,
    ]


# ------------------------------------------------------------------ sweep paths


SWEEP = """
name = "paths"
scenario = "short.toml"
runs = 4
seed = 3
[parameters]
{params}
"""


def _sweep(tmp_path, params: str):
    short_scenario_file(tmp_path)
    path = tmp_path / "s.toml"
    path.write_text(SWEEP.format(params=params))
    return load_sweep(path)


def test_paths_set_and_scale_component_fields(tmp_path):
    spec = _sweep(tmp_path, "\n".join([
        '"controllers.smc_rbf.rbf.gain" = 0.8',
        '"controllers.*.lambda.scale" = 2.0',
        '"controllers.smc.eta" = 5.0',
        '"faults.2.onset" = 1.5',
        '"faults.friction.scale" = 3.0',
        '"faults.efficiency.alpha" = 0.25',
        '"plant.mass_scale" = 1.5',
    ]))  # fmt: skip
    sc = run_scenario(spec, 0)
    base = spec.base
    assert sc.controllers["smc_rbf"].rbf.gain == 0.8
    for c in ("smc", "smc_rbf"):
        assert sc.controllers[c].lam == tuple(2 * x for x in base.controllers[c].lam)
    assert sc.controllers["smc"].eta == (5.0,) * 4
    assert sc.controllers["smc_rbf"].eta == base.controllers["smc_rbf"].eta
    fric, eff = sc.faults
    assert eff.onset == 1.5 and eff.alpha == (0.25,) * 4 and fric.onset == base.faults[0].onset
    assert (
        fric.viscous == (15.0,) * 4
        and fric.coulomb == (150.0,) * 4
        and fric.psi == base.faults[0].psi
    )
    assert sc.mass_scale == 1.5


def test_aliases_are_their_paths(tmp_path):
    """The short names of the first sweep files act exactly as the paths they stand for."""
    a = _sweep(tmp_path, "friction_scale = 1.7\nlambda_scale = 0.9\nalpha = 0.3\nmass_scale = 1.2")
    paths_text = ('"faults.friction.scale" = 1.7\n"controllers.*.lambda.scale" = 0.9\n'
                  '"faults.efficiency.alpha" = 0.3\n"plant.mass_scale.scale" = 1.2')  # fmt: skip
    b = _sweep(tmp_path, paths_text)
    sa, sb = run_scenario(a, 0), run_scenario(b, 0)
    assert sa.faults == sb.faults and sa.controllers == sb.controllers
    assert sa.mass_scale == sb.mass_scale == 1.2


@pytest.mark.parametrize(
    ("param", "message"),
    [
        ('"controllers.pd.kp" = 1', "runs no controller 'pd'"),
        ('"controllers.smc.rbf.gain" = 1', "no numeric parameter 'rbf.gain'"),
        ('"controllers.smc_rbf.rbf.law" = 1', "no numeric parameter 'rbf.law'"),
        ('"faults.3.onset" = 1', "has 2 fault(s)"),
        ('"faults.torque_bias.bias" = 1', "no torque_bias fault"),
        ('"faults.friction.psi" = -1', "must be > 0"),
        ('"faults.friction.onset" = 5.0', "must be <= 3"),  # after the 3 s run
        ('"faults.friction" = 1', "needs a field"),
        ('"gains.lambda" = 1', "unknown sweep parameter"),
    ],
)
def test_bad_paths_name_the_parameter(tmp_path, param, message):
    with pytest.raises(ConfigError) as info:
        _sweep(tmp_path, param)
    key = param.split(" = ")[0]  # a dotted name, quoted as TOML writes it
    assert info.value.key == f"parameters.{key}" and message in info.value.message


def test_describe_all_lists_component_fields(paper):
    listed = dict(paths.describe_all(paper, ("smc_rbf",)))
    assert "controllers.smc_rbf.rbf.gain" in listed and "faults.1.viscous" in listed
    assert listed["alpha"] == "alias of faults.efficiency.alpha"
