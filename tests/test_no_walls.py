"""What users hit (issue "Every arm gets every output, and no traceback anywhere"): each
defect found on the old main, as a test that failed there.

Bad input is one ConfigError naming the key (exit status 2 in the CLI, nothing written);
a run with several controllers keeps the finished ones when another diverges; outputs say
their units; a results folder has one writer at a time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ftcarm import components
from ftcarm.cli import EXIT_RUN_FAILED, main
from ftcarm.config.scenario import load_scenario, scenario_from_dict
from ftcarm.config.scenario_data import scenario_table
from ftcarm.errors import ConfigError
from ftcarm.limits import SECONDS_ENV
from ftcarm.model.toml import parse
from ftcarm.outputs.report import write_results
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario, short_scenario_file
from tests.test_fuzz_readers import FUZZ, numbers, values

# --------------------------------------------------------------------------- Scenario.replace

REPLACE_ERRORS = [
    (lambda sc: {"simulation": dataclasses.replace(sc.simulation, substeps=0)},
     "simulation.substeps", "must be >= 1"),  # was: ZeroDivisionError in simulate
    (lambda sc: {"simulation": dataclasses.replace(sc.simulation, sample_time=math.nan)},
     "simulation.sample_time", "must be finite"),  # was: ValueError from the loop
    (lambda sc: {"mass_scale": -1.0}, "plant.mass_scale", "must be > 0"),  # was: joints[0].mass
    (lambda sc: {"mass_scale": 1e308}, "plant.mass_scale", "makes the plant arm invalid"),
    (lambda sc: {"masscale": 2.0}, "masscale", "not a Scenario field"),
    (lambda sc: {"faults": (dataclasses.replace(sc.faults[1], alpha=(1.5,) * 4),)},
     "faults[1].alpha[1]", "<= 1"),
    (lambda sc: {"controllers": {"smc": dataclasses.replace(sc.controllers["smc"],
                                                            eta=(-1.0,) * 4)}},
     "controllers.smc.eta[1]", ">= 0"),
    (lambda sc: {"controllers": {"smc": 3}}, "controllers", "cannot be used"),
    (lambda sc: {"torque_limit": (1.0, 2.0)}, "plant.torque_limit", "expected 4 numbers"),
    (lambda sc: {"name": "../x"}, "name", "not a valid name"),
    (lambda sc: {"phase_bounds": (10.001, 10.005)}, "metrics.phases[2]", "no controller sample"),
]  # fmt: skip


@pytest.mark.parametrize(("change", "key", "fragment"), REPLACE_ERRORS)
def test_replace_is_checked_as_a_file_would_be(paper, change, key, fragment):
    with pytest.raises(ConfigError) as info:
        paper.replace(**change(paper))
    assert info.value.key == key and fragment in info.value.message, str(info.value)
    assert info.value.source == f"Scenario.replace on {paper.source}"


def test_replace_keeps_what_is_valid(paper):
    sim = dataclasses.replace(paper.simulation, substeps=20)
    sc = paper.replace(simulation=sim, mass_scale=1.2, seed=3)
    assert sc.simulation.substeps == 20 and sc.mass_scale == 1.2 and sc.seed == 3
    assert sc.plant_arm.joints[0].mass == pytest.approx(1.2 * paper.arm.joints[0].mass)
    assert sc.controllers == paper.controllers and sc.faults == paper.faults
    # what replace checks is the scenario's file form, which reads back to the same scenario
    back = scenario_from_dict(scenario_table(sc, "paper"), "x")
    assert back.simulation == sc.simulation and back.faults == sc.faults
    assert back.controllers == sc.controllers and back.mass_scale == sc.mass_scale


# --------------------------------------------------------------------------- scenario files


def _cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ftcarm", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)  # fmt: skip


def test_phases_without_a_sample_are_refused_at_load(tmp_path):
    """`[metrics] phases = [1.001, 1.005]`: was a ValueError traceback after the results
    folder was written."""
    path = short_scenario_file(tmp_path, {"# phases = [10.0, 20.0]": "phases = [1.001, 1.005]"})
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.key == "metrics.phases[2]" and "no controller sample" in info.value.message
    proc = _cli("run", str(path), "--out", "out", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and not (tmp_path / "out").exists()


def test_two_onsets_inside_one_sample_give_one_window(tmp_path):
    """Two fault onsets with no sample between them: one metric window starts at the later
    one (the samples after it see both faults); was `no samples in [1.001, 1.004)`."""
    path = short_scenario_file(
        tmp_path, {"onset = 1.0": "onset = 1.001", "onset = 2.0": "onset = 1.004"}
    )
    sc = load_scenario(path)
    assert [(p.t0, p.t1) for p in sc.phases()] == [(0.0, 1.004), (1.004, 3.0)]
    proc = _cli("run", str(path), "--out", "out", "--no-figures", "--controllers", "smc",
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "[1.004, 3]" in proc.stdout


def test_rbf_width_is_bounded(tmp_path):
    """`rbf.width = 1e-300` made b² underflow to 0: ZeroDivisionError in the kernel."""
    path = short_scenario_file(tmp_path, {"width = 10.0": "width = 1e-300"})
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.key == "controllers.smc_rbf.rbf.width" and ">= 1e-06" in info.value.message


def test_plant_hint_lists_torque_limit(tmp_path):
    path = short_scenario_file(tmp_path, {"mass_scale = 1.0": "mass_scale = 1.0\nmass = 2"})
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.key == "plant.mass" and "torque_limit" in info.value.message


# --------------------------------------------------------------------------- Controller.step


def test_controller_step_checks_shapes_and_finiteness(paper):
    ctrl = make_controller("smc_rbf", paper.arm, fault_kinds=FAULT_KINDS)
    state, z = ctrl.initial_state(), np.zeros(4)
    tau, _, _ = ctrl.step(0.0, z, z, (z, z, z), state)
    assert np.all(np.isfinite(tau))
    bad = [
        ((0.0, np.zeros(3), z, (z, z, z), state), "q: expected shape (4,), got (3,)"),
        ((0.0, z, np.array([0, np.nan, 0, 0]), (z, z, z), state), "dq: must be finite"),
        ((0.0, z, z, (z, z), state), "ref: expected a tuple"),
        ((0.0, z, z, (z, z, np.full(4, np.inf)), state), "ddqd: must be finite"),
        ((0.0, z, z, (z, z, z), state[:3]), "state: expected 400 values"),
        ((math.nan, z, z, (z, z, z), state), "t: must be finite"),
        ((0.0, "q", z, (z, z, z), state), "q: expected numbers"),
    ]
    for args, message in bad:
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            ctrl.step(*args)
    # huge but finite values are finite
    big = np.array([1e300, 0.0, 0.0, 0.0])
    ctrl.step(0.0, z, z, (big, z, z), state)


# --------------------------------------------------------------------------- ftcarm run


def test_run_keeps_the_finished_controllers_when_one_diverges(tmp_path):
    """A controller that diverges: the others' results are written, each controller's
    status is in summary.json and under the table, one error line per diverged one, exit 3
    (was: "nothing written", the finished runs thrown away)."""
    path = short_scenario_file(tmp_path, {
        "max_error = 6.283185307179586": "max_error = 0.2",
        "[controllers.smc]": '[controllers.weak]\ntype = "pd_g"\nkp = 0.0\nkd = 0.0\n\n'
                             "[controllers.smc]"})  # fmt: skip
    proc = _cli("run", str(path), "--out", "out", "--no-figures", "-q", cwd=tmp_path)
    assert proc.returncode == EXIT_RUN_FAILED == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith(f"ftcarm: error: {path}: controllers.weak: diverged at t = ")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    status = {c: e["status"] for c, e in summary["controllers"].items()}
    assert status == {"weak": "diverged", "smc": "ok", "smc_rbf": "ok"}
    assert {"weak.csv", "smc.csv", "smc_rbf.csv"} <= {p.name for p in (tmp_path / "out").iterdir()}
    assert "weak: diverged (diverged at t = " in proc.stdout
    # every controller diverges: nothing written, exit 2, as before
    proc = _cli("run", str(path), "--out", "out2", "--controllers", "weak", "--no-figures", "-q",
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2 and "nothing written" in proc.stderr
    assert not (tmp_path / "out2").exists()


def test_a_results_folder_has_one_writer_at_a_time(tmp_path):
    """Two commands into one --out: the second is refused at its start (was: both exit 0,
    the last writer wins)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from ftcarm import outdir\nwith outdir.claim(Path('out')):\n"
         "    print('held', flush=True); time.sleep(60)"],
        cwd=tmp_path, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        path = short_scenario_file(tmp_path)
        proc = _cli("run", str(path), "--out", "out", "--no-figures", cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1
        assert "another ftcarm command is writing results into this folder" in proc.stderr
        assert list((tmp_path / "out").iterdir()) == []
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    t0 = time.monotonic()  # the lock went with the process: the folder is free again
    proc = _cli("run", str(path), "--out", "out", "--no-figures", "--controllers", "smc",
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0 and (tmp_path / "out" / "summary.json").exists()
    assert time.monotonic() - t0 < 120


def test_failed_run_into_a_new_folder_leaves_no_folder(tmp_path):
    path = short_scenario_file(tmp_path, {"max_error = 6.283185307179586": "max_error = 1e-9"})
    assert main(["run", str(path), "--out", str(tmp_path / "a" / "b"), "--no-figures",
                 "-q", "--controllers", "smc"]) == 2  # fmt: skip
    assert not (tmp_path / "a").exists()


# --------------------------------------------------------------------------- other commands


def test_tune_names_its_own_flag(capsys):
    assert main(["tune", "paper", "--controller", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ftcarm: error: --controller: nope: unknown controller")


def test_report_on_a_tune_folder_says_what_it_is(tmp_path, capsys):
    folder = tmp_path / "t"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"ftcarm": {"kind": "tune"}, "files": []}))
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "is a results folder of `ftcarm tune`, which has no report" in err
    assert "no ftcarm manifest" not in err


@pytest.mark.parametrize("kind", ["controller", "fault"])
def test_show_prints_toml_to_paste(kind, capsys):
    """`controller show` and `fault show` printed `end = never`, `joints = all` and a
    `[rbf]` header followed by dotted keys: not TOML."""
    names = components.CONTROLLERS if kind == "controller" else components.FAULTS
    for name in names:
        assert main([kind, "show", name]) == 0
        data = parse(f"{kind} show {name}", capsys.readouterr().out)  # ConfigError: not TOML
        if kind == "controller":
            table = data["controllers"][name]
            sc = load_scenario("paper")
            pasted = {**scenario_table(sc, "paper"), "controllers": {name: table}}
            params = scenario_from_dict(pasted, "pasted").controllers[name]
            assert params == components.controller(name).default_params(4)
        else:
            (entry,) = data["faults"]
            assert entry["kind"] == name and "end" not in entry and "joints" not in entry


# --------------------------------------------------------------------------- logs


def test_logs_say_their_units(tmp_path, paper):
    sc = short_scenario(paper, 0.5, friction=0.2, eff=0.3)
    res = simulate(sc, "smc")

    write_results(tmp_path, sc, {"smc": res})
    header = (tmp_path / "smc.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "q_rad_j1", "q_rad_j2"] and "tau_Nm_j4" in header
    assert "dq_rad_s_j1" in header and "d_hat_Nm_j1" in header
    metrics = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"t0_s", "t1_s", "tau_rms_Nm", "tv_rate_Nm_s", "rmse_deg"} <= set(metrics)

    df = res.to_frame()
    assert list(df.columns[:2]) == ["t_s", "q_rad_j1"] and len(df) == len(res.t)
    np.testing.assert_array_equal(df["tau_Nm_j2"], res.tau[:, 1])
    assert df["active_friction.1"].dtype == bool and df.attrs["controller"] == "smc"

    import scipy.io

    mat = res.to_mat(tmp_path / "smc.mat")
    m = scipy.io.loadmat(mat)
    np.testing.assert_array_equal(m["q"], res.q)
    assert m["t"].shape == (len(res.t), 1) and str(m["units"]["tau"][0, 0][0]) == "Nm"
    with pytest.raises(FileExistsError):
        res.to_mat(mat)
    res.to_mat(mat, overwrite=True)
    with pytest.raises(ValueError, match=r"ends in \.mat"):
        res.to_mat(tmp_path / "smc.txt")


def test_to_frame_without_pandas_says_how(monkeypatch, paper_runs):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"pip install 'ftcarm\[pandas\]'"):
        paper_runs["smc"].to_frame()


# --------------------------------------------------------------------------- fuzzing replace

_PAPER = load_scenario("paper")
_SCALARS = ("name", "description", "seed", "mass_scale", "engine", "torque_limit",
            "phase_bounds", "masscale")  # fmt: skip


@st.composite
def _changes(draw: st.DrawFn) -> dict:
    """One field of the paper scenario changed: a top-level one, a [simulation] setting, a
    fault's or a controller's parameter, to any value (numbers of every kind, strings,
    lists, tables)."""
    sc = _PAPER
    what = draw(st.sampled_from(["top", "simulation", "fault", "controller"]))
    value = draw(numbers | values)
    if what == "top":
        return {draw(st.sampled_from(_SCALARS)): value}
    if what == "simulation":
        name = draw(st.sampled_from([f.name for f in dataclasses.fields(sc.simulation)]))
        return {"simulation": dataclasses.replace(sc.simulation, **{name: value})}
    if what == "fault":
        i = draw(st.integers(0, len(sc.faults) - 1))
        f = sc.faults[i]
        name = draw(st.sampled_from([x.name for x in dataclasses.fields(f) if x.init]))
        faults = list(sc.faults)
        faults[i] = dataclasses.replace(f, **{name: value})
        return {"faults": tuple(faults)}
    c = draw(st.sampled_from(sorted(sc.controllers)))
    p = sc.controllers[c]
    name = draw(st.sampled_from([x.name for x in dataclasses.fields(p) if x.init]))
    return {"controllers": {**sc.controllers, c: dataclasses.replace(p, **{name: value})}}


@FUZZ
@given(_changes())
def test_replace_fuzzed_gives_a_scenario_or_one_config_error(changes):
    """Any change through Scenario.replace is a valid scenario or one ConfigError naming a
    key, never another exception; a valid one reads back from its file form. (A run budget
    of 2 s refuses the long runs an example may make valid, whose reachability check over
    every sample would take seconds each.)"""
    before = os.environ.get(SECONDS_ENV)
    os.environ[SECONDS_ENV] = "2"
    try:
        sc = _PAPER.replace(**changes)
    except ConfigError as exc:
        assert "\n" not in str(exc)
        return
    finally:
        if before is None:
            del os.environ[SECONDS_ENV]
        else:
            os.environ[SECONDS_ENV] = before
    back = scenario_from_dict(scenario_table(sc, "paper"), "back")
    assert back.simulation == sc.simulation and back.faults == sc.faults
