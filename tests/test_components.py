"""The component core: registries, parameter declarations, sweep paths, fault composition.

Per-component laws are tested in their own files (test_controllers.py, test_pd_g.py,
test_torque_bias.py, test_integrator.py); here what every component gets from the core.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm import components
from ftcarm.analysis.sweep import load_sweep, run_scenario
from ftcarm.cli import main
from ftcarm.components import specs
from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults import Efficiency, Friction
from ftcarm.config import paths
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.model.toml import Reader, parse
from ftcarm.oracles.radau import simulate_radau
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario_file


def test_every_component_has_its_parts():
    """Every registered spec loads and checks; the module names the engines read agree."""
    ctrl, flt = components.registry()
    assert [c.name for c in ctrl] == list(components.CONTROLLERS)
    assert [f.name for f in flt] == list(components.FAULTS)
    for c in ctrl:
        mod = components.controller(c.name)
        assert c.default_params(4).kind == c.name and c.params is mod.Params
        for attr in ("TERMS", "SIGNALS", "STEP", "WORKSPACE"):  # the spec is the one copy
            assert not hasattr(mod, attr), f"{c.name}.{attr}"
        params, ctx = c.default_params(4), components.Context(4)
        m = c.neurons(params)
        assert c.packed(params, ctx).shape == (c.layout.params.size(4, m),)
        assert c.layout.state.neurons(c.initial_state(params, ctx).size, 4) == m
    for f in flt:
        mod = components.fault(f.name)
        assert f.params.kind == f.name and not hasattr(mod, "EFFECT")
        if f.effect == "plant":  # a payload scales its mass, a field of its own
            assert set(f.scaled) <= {x.name for x in dataclasses.fields(f.params)}
        else:
            assert set(f.scaled) <= set(f.levels)
    assert [f.order for f in flt] == sorted(f.order for f in flt)
    assert components.role_signal("estimate") == "d_hat"
    assert components.role_signal("sliding") == "s"


def test_spec_fields_reach_the_outputs():
    """Names, colours, CSV units, Table 2 and the figures' fault labels come from the specs."""
    from ftcarm.outputs import display, report
    from ftcarm.sim import logs

    assert display.display_name("smc_rbf") == "SMC-RBFNN" and display.display_name("pd_g") == "pd_g"
    assert display.display_name("my_own") == "my_own"
    assert display.controller_colors(["pd_g", "smc", "smc_rbf", "ctc"]) == {
        "pd_g": "tab:green",
        "smc": "tab:blue",
        "smc_rbf": "tab:red",
        "ctc": "tab:orange",
    }
    assert logs.units()["d_hat"] == "Nm" and logs.units()["s"] == "rad_s"
    assert report.paper_table2()["smc"][0] == 5.1409 and set(report.paper_table2()) == {
        "smc",
        "smc_rbf",
    }
    marks = display.fault_marks([Efficiency(onset=20.0, alpha=(0.5,) * 4),
                                 Friction(onset=10.0, viscous=(5.0,) * 4, coulomb=(50.0,) * 4,
                                          psi=(0.05,) * 4)])  # fmt: skip
    assert [m.label for m in marks] == ["α = 0.5", "friction"]
    assert (
        components.controller_spec("smc_rbf").neurons(
            components.controller_spec("smc_rbf").default_params(4)
        )
        == 100
    )
    assert components.controller_spec("smc").neurons(components.controller_spec("smc")
                                                     .default_params(4)) == 0  # fmt: skip
    assert components.controller_spec("eso").neurons(None) == 0  # ESO's state is no network


def _bad(spec, **changes):
    return dataclasses.replace(spec, **changes)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"name": "smc2"}, "registry lists it as 'smc'"),
        ({"terms": "MC"}, "SPEC.terms: expected one of G, MCG"),
        ({"summary": ""}, "SPEC.summary: expected a non-empty text"),
        ({"colour": "blue"}, "SPEC.colour: expected tab:NAME or #rrggbb"),
        ({"gain_rule": None}, "SPEC.rule_keys: a gain rule and the keys it sets"),
        ({"signals": (specs.Signal("d_hat", "Nm", "x", role="guess"),)}, "role 'guess' unknown"),
        ({"signals": (specs.Signal("s", "Nm", "x"), specs.Signal("s", "Nm", "y"))}, "given twice"),
        ({"step": 3}, "SPEC.step: expected a function"),
    ],
)
def test_a_malformed_controller_spec_is_refused(changes, message):
    spec = _bad(components.controller_spec("smc"), **changes)
    with pytest.raises(specs.SpecError, match=message.replace("(", r"\(")):
        specs.check_controller("ftcarm.components.controllers.smc", "smc", spec)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"effect": "torque"}, "SPEC.effect: expected one of force, actuator"),
        ({"law": None}, "every effect but 'plant' has a compiled law"),
        ({"levels": ("beta",)}, "SPEC.levels: not fields of Efficiency: beta"),
        ({"state": -1}, "SPEC.state: expected a count >= 0"),
        ({"diagnosis": "wear"}, "SPEC.diagnosis: expected one of friction, efficiency, bias"),
        ({"order": 2.5}, "SPEC.order: expected an integer"),
    ],
)
def test_a_malformed_fault_spec_is_refused(changes, message):
    spec = _bad(components.fault_spec("efficiency"), **changes)
    with pytest.raises(specs.SpecError, match=message):
        specs.check_fault("ftcarm.components.faults.efficiency", "efficiency", spec)


def test_the_registry_checks_what_specs_share(monkeypatch):
    ctrl, flt = components.registry()
    eso = ctrl[list(components.CONTROLLERS).index("eso")]
    other = _bad(eso, signals=(specs.Signal("estimate", "Nm", "D̂", role="estimate"),))
    with pytest.raises(specs.SpecError, match="role 'estimate' is 'd_hat' in smc: one name"):
        specs.check_registry([*ctrl, other], flt)
    wrong_unit = _bad(eso, signals=(specs.Signal("d_hat", "N", "D̂", "estimate"),))
    with pytest.raises(specs.SpecError, match="unit 'N' and role"):
        specs.check_registry([*ctrl, wrong_unit], flt)
    with pytest.raises(specs.SpecError, match="listed after 'efficiency'"):
        specs.check_registry(ctrl, [flt[1], flt[0], *flt[2:]])
    # a module whose spec is not one, loaded through the registry: one line naming it
    monkeypatch.setitem(components.CONTROLLERS, "bogus", "ftcarm.components.specs")
    with pytest.raises(
        specs.SpecError, match=r"ftcarm\.components\.specs: SPEC must be a ControllerSpec"
    ):
        components.controller("bogus")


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


def test_a_timed_force_law_is_refused():
    """A force law runs inside the integrator's stages, which pass it no time."""
    spec = _bad(components.fault_spec("friction"), timed=True)
    with pytest.raises(specs.SpecError, match=r"SPEC\.timed: a force fault has no timed law"):
        specs.check_fault("ftcarm.components.faults.friction", "friction", spec)


def test_a_per_joint_key_with_one_default_reads_from_a_file(tmp_path):
    """encoder_noise's sigma_rate defaults to one number for every joint; given in a file
    (once a TypeError from the reader) it reads as any per-joint key."""
    table = ('[[faults]]\nkind = "encoder_noise"\nsigma = 0.001\n'
             "sigma_rate = [0.01, 0.02, 0.0, 0.0]\n")  # fmt: skip
    sc = load_scenario(short_scenario_file(tmp_path, {"[metrics]": table + "\n[metrics]"}))
    assert sc.faults[-1].sigma_rate == (0.01, 0.02, 0.0, 0.0)
    bad = table.replace("[0.01, 0.02, 0.0, 0.0]", "-1.0")
    with pytest.raises(ConfigError) as info:
        load_scenario(short_scenario_file(tmp_path, {"[metrics]": bad + "\n[metrics]"}))
    assert info.value.key == "faults[3].sigma_rate[1]"
