"""Sweeps with [draw]: one drawn fault per run, and every run diagnosed (paper-diagnosis)."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.analysis.fault_draw import Drawn, draw, faults_of
from ftcarm.analysis.sweep import load_sweep, run_scenario, run_sweep
from ftcarm.errors import ConfigError
from tests.test_sweep import _short_scenario

SPEC = """
name = "tiny-diagnosis"
scenario = "short.toml"
controllers = ["smc_rbf"]
runs = 8
seed = 3
{extra}
[draw]
fault_free = 0.25
onset = [0.6, 1.2]
scale = [0.5, 1.0]
calibration_runs = 2

[[draw.faults]]
kind = "friction"
viscous = 5.0
coulomb = 50.0
psi = 0.05

[[draw.faults]]
kind = "efficiency"
alpha = 0.5
"""


def _spec(tmp_path, extra: str = "", edit: tuple[str, str] | None = None):
    _short_scenario(tmp_path)
    text = SPEC.format(extra=extra)
    if edit is not None:
        assert edit[0] in text
        text = text.replace(*edit)
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def test_the_draw_replaces_the_faults_and_keeps_one_kernel(tmp_path):
    spec = load_sweep(_spec(tmp_path))
    kinds = set()
    for i in range(40):
        d = draw(spec.draw, spec.seed, i, 4)
        assert d == draw(spec.draw, spec.seed, i, 4)  # a pure function of (seed, index)
        sc = run_scenario(spec, i)
        assert [f.kind for f in sc.faults] == ["friction", "efficiency"]  # always both
        acting = [f for f in sc.faults if f.onset <= sc.simulation.duration]
        if d.template < 0:
            assert not acting
            kinds.add("none")
            continue
        (f,) = acting
        kinds.add(f.kind)
        assert f.joints == (d.joint,) and f.onset == d.onset and 0.6 <= d.onset <= 1.2
        level = f.coulomb if f.kind == "friction" else f.alpha
        base = 50.0 if f.kind == "friction" else 0.5
        assert np.allclose(level, base * d.scale) and 0.5 <= d.scale <= 1.0
    assert kinds == {"none", "friction", "efficiency"}
    assert faults_of(spec.draw, Drawn(-1, 0, np.nan, np.nan), 2.0)[0].onset == 3.0


def test_a_diagnosis_sweep(tmp_path):
    spec = load_sweep(_spec(tmp_path))
    table = run_sweep(spec, tmp_path / "out", progress=False)
    rows = table.to_pylist()
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    for r in rows:
        d = draw(spec.draw, spec.seed, r["run"], 4)
        assert r["fault_kind"] == ("none" if d.template < 0 else spec.draw.kinds()[d.template])
        if r["fault_kind"] == "none":  # the plant is the calibration's: no alarm
            assert r["momentum_threshold_detected"] == 0.0 and np.isnan(
                r["momentum_threshold_delay"]
            )
        elif r["momentum_threshold_detected"] == 1.0:
            assert 0.0 <= r["momentum_threshold_delay"] < 0.5
            assert r["momentum_threshold_joint"] == r["fault_joint"]
    faulty = [r for r in rows if r["fault_kind"] != "none"]
    assert faulty and np.mean([r["momentum_threshold_detected"] for r in faulty]) >= 0.5
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "## Diagnosis" in text and "Confusion matrix, smc_rbf, momentum residual" in text
    _check_the_class_column(rows, text)
    _check_before_and_after_the_fault(spec, rows, text)
    # the report plots the draw's numbers against RMSE (fault_kind, a string, it leaves out)
    from ftcarm.outputs.webreport import write_report

    html = write_report(tmp_path / "out").read_text(encoding="utf-8")
    assert '"title":{"text":"fault_onset"}' in html and "fault_kind" not in html


def _check_the_class_column(rows, text):
    """The momentum/CUSUM confusion matrix names each kind's declared class
    (FaultSpec.diagnosis) and the share of its detected runs guessed as that class."""
    from ftcarm import components

    block = text.split("Confusion matrix, smc_rbf, momentum residual")[1].split("\n\n")[1]
    table = {line.split(" | ")[0].strip("| "): [c.strip(" |") for c in line.split(" | ")]
             for line in block.splitlines()[2:]}  # fmt: skip
    for k, cells in table.items():
        own = components.fault_spec(k).diagnosis if k != "none" else None
        assert cells[-2] == (own or "–"), (k, cells)
        found = [r for r in rows if r["fault_kind"] == k and r["controller"] == "smc_rbf"
                 and r["momentum_cusum_detected"] == 1.0]  # fmt: skip
        if own and found:
            right = np.mean([r["momentum_cusum_class"] == own for r in found])
            assert cells[-1] == f"{100 * right:.1f} %", (k, cells)
        else:
            assert cells[-1] == "–", (k, cells)


def _check_before_and_after_the_fault(spec, rows, text):
    """A drawn run has one fault at most: two phases, before and after it, whatever the
    number of templates; a fault-free run's phase 1 is the whole run and it has no phase 2."""
    from ftcarm.sim.simulator import simulate

    assert spec.n_phases == 2
    assert "rmse_deg_phase2_j4" in rows[0] and "rmse_deg_phase3_j1" not in rows[0]
    j = range(1, 5)
    for r in rows:
        assert r["phase1_t0"] == 0.0
        if r["fault_kind"] == "none":
            assert r["phase2_t0"] == 2.0
            assert [r[f"rmse_deg_phase1_j{k}"] for k in j] == [r[f"rmse_deg_j{k}"] for k in j]
            assert all(np.isnan(r[f"{c}_j{k}"]) for c in ("rmse_deg_phase2",
                       "peak_error_deg_fault1", "recovery_s_fault1") for k in j)  # fmt: skip
        else:
            assert r["phase2_t0"] == r["fault_onset"]
            assert all(r[f"peak_error_deg_fault1_j{k}"] > 0 for k in j)
    r = next(r for r in rows if r["fault_kind"] != "none")
    res = simulate(run_scenario(spec, r["run"]), "smc_rbf")
    onset = r["fault_onset"]
    assert [r[f"rmse_deg_phase1_j{k}"] for k in j] == res.rmse(t1=onset).tolist()
    assert [r[f"rmse_deg_phase2_j{k}"] for k in j] == res.rmse(t0=onset).tolist()  # to T, incl.
    n_faulty = len({r["run"] for r in rows if r["fault_kind"] != "none"})
    assert (f"phase1 = [0, onset) before the fault, phase2 = [onset, T] after the fault in "
            f"{n_faulty} of 8 runs (a fault-free run has phase1 = [0, T] and no phase2)"
            ) in text  # fmt: skip
    assert "phase3" not in text


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (("onset = [0.6, 1.2]", "onset = [1.2, 0.6]"), "draw.onset", "low <= high"),
        (("fault_free = 0.25", "fault_free = 1.5"), "draw.fault_free", "<= 1"),
        (('kind = "efficiency"', 'kind = "torque_drift"'), "draw.faults[2].kind", "one of"),
        (("calibration_runs = 2", "calibration_runs = 0"), "draw.calibration_runs", ">= 1"),
    ],
)  # fmt: skip
def test_bad_draws(tmp_path, edit, key, words):
    with pytest.raises(ConfigError) as info:
        load_sweep(_spec(tmp_path, edit=edit))
    assert info.value.key == key and words in info.value.message, str(info.value)


def test_fault_parameters_cannot_vary_under_a_draw(tmp_path):
    path = _spec(tmp_path, extra="[parameters]\nfriction_onset = 1.0\n")
    with pytest.raises(ConfigError, match="draws its faults"):
        load_sweep(path)


def test_a_failed_run_is_diagnosed_on_its_samples_before_the_failure(paper):
    import dataclasses

    from ftcarm.analysis.diagnosis import calibrate, fault_free
    from ftcarm.analysis.fault_draw import diagnose_logged, finite_prefix
    from ftcarm.sim.simulator import simulate
    from tests.conftest import short_scenario

    # friction from 0.6 s, the efficiency loss after the end: the kernel most tests compile
    sc = short_scenario(paper, 2.0, friction=0.6, eff=5.0)
    th = calibrate([simulate(fault_free(sc), "smc_rbf")], sc.arm)
    res = simulate(sc, "smc_rbf")
    cut = dataclasses.replace(res, q=res.q.copy())
    cut.q[150:] = np.nan  # as a run that failed at 1.5 s
    assert len(finite_prefix(cut).t) == 150 and finite_prefix(res) is res
    full, part = diagnose_logged(res, sc, th), diagnose_logged(cut, sc, th)
    a, b = full.first("momentum", "threshold"), part.first("momentum", "threshold")
    assert b.detected and 0.6 < b.time < 0.7 and b.time == a.time and b.joints == a.joints
    cut.q[90:] = np.nan  # failed before 1 s: too short to say anything
    assert diagnose_logged(cut, sc, th) is None


def test_the_calibration_batch_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setenv("FTCARM_MAX_MEMORY", "3000000")  # 3 MB: 2 short runs fit, 500 do not
    path = _spec(tmp_path, edit=("calibration_runs = 2", "calibration_runs = 500"))
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert info.value.key == "draw.calibration_runs" and "memory" in info.value.message
