"""ftcarm.analysis.diagnosis: the momentum observer against hand-computed cases, the detectors and
the calibration on synthetic residuals, the signature classes, and end to end on the
paper scenario (docs/diagnosis.md)."""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest

from ftcarm.analysis import diagnosis as D
from ftcarm.analysis import diagnosis_signatures as S
from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults.torque_bias import TorqueBias
from ftcarm.sim.simulator import LOGS, simulate
from tests.conftest import short_scenario

TS = 0.01
K_O = D.Settings().observer_gain


# ----------------------------------------------------------------------------- observer


@pytest.mark.parametrize("kind", ["dh", "tree"])
def test_observer_at_rest_with_a_constant_disturbance_is_one_minus_exp(paper, kind):
    """At rest, τ = G(q0) + d0 from sample k0 is exactly a constant d0 (M q̈ = τ - d - G = 0):
    r(t_k) = d0 (1 - exp(-K_O (t_k - t_k0))) at the samples, 0 before. For the DH arm and
    the same arm as a kinematic tree (``gravity`` on both)."""
    from ftcarm.model.dh import from_dh

    arm = paper.arm if kind == "dh" else from_dh(paper.arm)
    N, k0 = 200, 37
    q0 = np.array([0.3, 0.4, -0.7, 0.2])
    q = np.tile(q0, (N, 1))
    dq = np.zeros((N, 4))
    d0 = np.array([0.0, 8.0, -3.0, 1.5])
    tau = np.tile(paper.arm.gravity(q0), (N, 1))
    tau[k0:] += d0
    r = D.momentum_residual(arm, q, dq, tau, TS, K_O)
    t = np.arange(N) * TS
    expected = d0 * (1.0 - np.exp(-K_O * np.clip(t - t[k0], 0.0, None)))[:, None]
    np.testing.assert_allclose(r, expected, atol=1e-9)
    assert np.all(r[: k0 + 1] == pytest.approx(0.0, abs=1e-12))


def test_two_column_nnls_against_scipy():
    from scipy.optimize import nnls

    rng = np.random.default_rng(5)
    for _ in range(300):
        X = rng.standard_normal((40, 2))
        X[:, 1] = rng.uniform(0.01, 3) * X[:, 1] + rng.uniform(-1, 1) * X[:, 0]
        y = X @ rng.uniform(-2, 2, 2) + rng.standard_normal(40)
        want, rnorm = nnls(X, y)
        got, sse = S._nnls2(X, y)
        np.testing.assert_allclose(got, want, atol=1e-8)
        assert sse == pytest.approx(rnorm**2, rel=1e-8, abs=1e-10)


def test_lowpass_is_the_exact_hold_discretisation():
    u = np.ones(50)
    y = D.lowpass(u, D.observer_pole(K_O, TS))
    np.testing.assert_allclose(y, 1.0 - np.exp(-K_O * TS * np.arange(51)), rtol=1e-12)


def _bias_scenario(paper, bias, duration=1.0):
    sim = dataclasses.replace(paper.simulation, duration=duration, substeps=20)
    return paper.replace(simulation=sim, faults=(bias,), controllers={"pd": PDGParams()})


def test_momentum_residual_converges_to_a_torque_bias_at_the_observer_rate(paper):
    """pd_g on the moving paper reference, +8 N·m on joint 2 from 0.5 s (d = -8): the
    residual follows -8 (1 - exp(-K_O (t - 0.5))) within 0.01 N·m; the other joints and
    the time before stay within 0.001 N·m of 0."""
    sc = _bias_scenario(paper, TorqueBias(bias=(0.0, 8.0, 0.0, 0.0), joints=(2,), onset=0.5))
    res = simulate(sc, "pd")
    assert res.success
    r = D.momentum_residual(sc.arm, res.q, res.dq, res.tau, TS, K_O)
    t = res.t
    expected = np.where(t >= 0.5 - 1e-9, -8.0 * (1 - np.exp(-K_O * np.clip(t - 0.5, 0, None))), 0)
    assert np.abs(r[:, 1] - expected).max() < 0.01
    assert np.abs(r[:, [0, 2, 3]]).max() < 1e-3
    assert np.abs(r[t < 0.5]).max() < 1e-3


@pytest.fixture(scope="module")
def paper_pd_g(paper):
    return simulate(paper.replace(controllers={"pd_g": PDGParams()}), "pd_g")


@pytest.mark.parametrize("controller", ["smc", "pd_g"])
def test_momentum_residual_tracks_d_on_the_paper_scenario(paper, paper_runs, paper_pd_g,
                                                          controller):  # fmt: skip
    """After the friction onset (t >= 10 s) the residual follows the true d with a
    correlation above 0.9 on every joint; before any fault, past the observer's first
    0.25 s, it stays below 0.05 N·m (0.1 % of the friction's 50 N·m; measured 0.032 N·m
    under smc's switching torque, below 0.001 under pd_g)."""
    res = paper_pd_g if controller == "pd_g" else paper_runs[controller]
    r = D.momentum_residual(paper.arm, res.q, res.dq, res.tau, TS, K_O)
    after = res.t >= 10.0
    for j in range(4):
        assert np.corrcoef(r[after, j], res.d[after, j])[0, 1] > 0.9, j
    assert np.abs(r[(res.t < 10.0) & (res.t >= 0.25)]).max() < 0.05
    # The observer's own job: d low-passed at K_O (its lag) is followed within 25 % RMS.
    d_lagged = D.lowpass(res.d[:-1], D.observer_pole(K_O, TS))
    rms = np.sqrt(np.mean((r[after] - d_lagged[after]) ** 2, axis=0))
    assert np.all(rms < 0.25 * np.sqrt(np.mean(res.d[after] ** 2, axis=0)))


def test_momentum_residual_is_cheap(paper, paper_runs):
    res = paper_runs["smc"]
    D.momentum_residual(paper.arm, res.q[:10], res.dq[:10], res.tau[:10], TS, K_O)  # warm
    start = time.perf_counter()
    D.momentum_residual(paper.arm, res.q, res.dq, res.tau, TS, K_O)
    assert time.perf_counter() - start < 0.2  # 3001 samples; measured ~0.02 s


# ----------------------------------------------------------------------------- detectors


def test_dwell_detector_on_a_step_alarms_after_the_dwell():
    x = np.zeros((300, 2))
    x[120:, 0] = 1.0  # above h = 0.5 from sample 120
    x[40:44, 1] = 2.0  # 4 samples over: shorter than the dwell
    alarm = D.dwell_alarm(x, np.array([0.5, 0.5]), dwell=5)
    np.testing.assert_array_equal(D.first_alarms(alarm), [124, -1])
    np.testing.assert_array_equal(D.episodes(alarm), [1, 0])


def test_no_alarm_on_noise_below_the_threshold():
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.49, 0.49, size=(10_000, 3))
    assert not D.dwell_alarm(x, np.full(3, 0.5), dwell=1).any()
    _, _, alarm = D.cusum(x / 0.49, drift=1.0, h=0.0)  # |z| <= 1 = κ: g never grows
    assert not alarm.any()


def test_cusum_by_hand():
    z = np.array([0.0, 1.0, 2.0, -1.0, 3.0, 0.0])
    gp, gn, alarm = D.cusum(z, drift=0.5, h=2.2)
    np.testing.assert_allclose(gp[:, 0], [0.0, 0.5, 2.0, 0.5, 3.0, 2.5])
    np.testing.assert_allclose(gn[:, 0], [0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    np.testing.assert_array_equal(np.flatnonzero(alarm[:, 0]), [4, 5])
    gp, _, alarm = D.cusum(z, drift=0.5, h=2.2, reset=True)
    np.testing.assert_allclose(gp[:, 0], [0.0, 0.5, 2.0, 0.5, 3.0, 0.0])  # restarts after 4
    np.testing.assert_array_equal(np.flatnonzero(alarm[:, 0]), [4])
    _, gn, alarm = D.cusum(-z, drift=0.5, h=2.2)  # the lower side mirrors it
    np.testing.assert_allclose(gn[:, 0], [0.0, 0.5, 2.0, 0.5, 3.0, 2.5])
    np.testing.assert_array_equal(np.flatnonzero(alarm[:, 0]), [4, 5])


def test_isolation_takes_the_joints_alarming_within_the_window():
    assert D.isolate(np.array([100, -1, 120, 121]), window=20) == (0, 2)
    assert D.isolate(np.array([-1, 50, -1, 50]), window=0) == (1, 3)
    assert D.isolate(np.array([-1, -1]), window=20) == ()


# ----------------------------------------------------------------------------- calibration


def _noise(rng, hours, n=1):
    return rng.standard_normal((round(hours * 3600 / TS), n))


def test_calibration_gives_the_stated_false_alarm_rate_on_noise():
    """White noise, 2 h of calibration at 200 false alarms per hour: on 2 h of fresh noise
    each detector raises 400 ± 20 % alarms (Poisson sd 5 %)."""
    rng = np.random.default_rng(7)
    rate = 200.0
    cal = D.calibrate_residual([_noise(rng, 0.5) for _ in range(4)], TS, rate)
    assert cal.resolved and cal.allowed == 400
    assert cal.alarms["threshold"][0] <= 400 and cal.alarms["cusum"][0] <= 400
    s = D.Settings()
    fresh = _noise(rng, 2.0)
    x = fresh - np.array(cal.offset)
    n_thr = D.episodes(D.dwell_alarm(x, np.array(cal.threshold), s.dwell))[0]
    _, _, alarm = D.cusum(x / np.array(cal.scale), s.cusum_drift, np.array(cal.cusum_threshold),
                          reset=True)  # fmt: skip
    for count in (n_thr, alarm.sum()):
        assert 320 <= count <= 480, count
    assert cal.scale[0] == pytest.approx(1.0, rel=0.01) and abs(cal.offset[0]) < 0.01


def test_calibration_per_joint_share_and_short_runs():
    """n joints share the run's rate (λ/n each); runs too short to show the rate get
    margin × the smallest alarm-free threshold, with the floors."""
    rng = np.random.default_rng(3)
    cal = D.calibrate_residual([_noise(rng, 1.0, n=4)], TS, 400.0)
    assert cal.allowed == 100  # 400/h over 4 joints for 1 h
    short = [0.3 * _noise(rng, 30 / 3600, n=2)]
    s = D.Settings()
    cal = D.calibrate_residual(short, TS, 1.0)
    assert not cal.resolved and cal.allowed == 0
    x = short[0] - np.array(cal.offset)
    for j in range(2):
        runmin = np.lib.stride_tricks.sliding_window_view(np.abs(x[:, j]), s.dwell).min(-1)
        assert cal.threshold[j] == pytest.approx(s.margin * runmin.max())
    assert cal.alarms == {"threshold": (0, 0), "cusum": (0, 0)}
    flat = D.calibrate_residual([np.zeros((1000, 2))], TS, 1.0)
    assert flat.scale == (s.sigma_floor,) * 2 and flat.threshold == (s.threshold_floor,) * 2
    assert flat.cusum_threshold == (s.cusum_floor,) * 2


# ----------------------------------------------------------------------------- signatures


def _signals(N=3000):
    t = np.arange(N) * TS
    dq = 0.6 * np.sin(2 * np.pi * 0.1 * t) + 0.05 * np.sin(2 * np.pi * 1.3 * t)
    tau = 20.0 + 15.0 * np.cos(2 * np.pi * 0.23 * t) + 4.0 * np.sin(2 * np.pi * 2.1 * t)
    return t, dq, tau


@pytest.mark.parametrize("filtered", [False, True])
def test_each_signature_is_recognised(filtered):
    """Friction-like, efficiency-like and bias-like residuals, as D̂ (sample by sample) or
    as the momentum residual sees them (low-passed like d̄): each gets its class, with its
    parameters back."""
    t, dq, tau = _signals()
    pole = D.observer_pole(K_O, TS) if filtered else None
    rng = np.random.default_rng(0)

    def seen(d_samples, held):
        return S._regressor(d_samples, pole, held)  # how a residual of this kind shows d

    window = slice(100, 2900)
    friction = seen(5.0 * dq + 50.0 * np.tanh(dq / 0.05), held=False)
    efficiency = seen(0.3 * tau, held=True)  # α = 0.7: d = (1 - α) τ
    bias = seen(np.full_like(t, 6.0), held=True) + 0.05 * rng.standard_normal(t.size)
    fit = D.fit_signatures(friction, dq, tau, window, pole)
    assert fit.guess == "friction"
    assert fit.params["b"] == pytest.approx(5.0, rel=0.02)
    assert fit.params["c"] == pytest.approx(50.0, rel=0.01) and fit.params["psi"] == 0.05
    fit = D.fit_signatures(efficiency, dq, tau, window, pole)
    assert fit.guess == "efficiency" and fit.params["alpha"] == pytest.approx(0.7, rel=1e-6)
    fit = D.fit_signatures(bias, dq, tau, window, pole)
    assert fit.guess == "bias" and fit.params["bias"] == pytest.approx(6.0, abs=0.01)
    fit = D.fit_signatures(rng.standard_normal(t.size), dq, tau, window, pole)
    assert fit.guess == "unknown"


def test_friction_without_a_velocity_reversal_is_ambiguous_with_bias():
    t, dq, tau = _signals()
    dq = 0.4 + 0.01 * np.sin(2 * np.pi * 0.2 * t)  # one sign: tanh(q̇/ψ) ≈ 1, a constant
    fit = D.fit_signatures(50.0 * np.tanh(dq / 0.05), dq, tau, slice(0, 3000), None)
    assert fit.guess == "friction|bias"
    assert D.overall_class([fit, dataclasses.replace(fit, guess="friction")]) == "friction|bias"


# ----------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def short_runs(paper):
    """The 2 s paper scenario (friction from 0.5 s, efficiency from 1.0 s), its fault-free
    copy, and each controller's diagnosis."""
    sc = short_scenario(paper, 2.0, friction=0.5, eff=1.0)
    out = {}
    for name in ("smc", "smc_rbf"):
        res = simulate(sc, name)
        th = D.calibrate([simulate(D.fault_free(sc), name)], sc.arm, 1.0)
        out[name] = (res, th, D.diagnose(res, sc, th))
    return sc, out


def test_friction_is_detected_after_its_onset_on_every_joint(short_runs):
    _, runs = short_runs
    for name, (_, th, diag) in runs.items():
        assert set(diag.detections) == ({"momentum", "d_hat"} if name == "smc_rbf" else
                                        {"momentum"})  # fmt: skip
        assert th.false_alarms_per_hour == 1.0 and th.runs == 1
        for kind in D.DETECTORS:
            first = diag.first("momentum", kind)
            assert first.detected and 0.5 < first.time <= 0.6, (name, kind, first.time)
            assert first.joints == (0, 1, 2, 3)  # friction on every joint
            assert first.fault_class == "friction"
            ev = diag.evaluation["momentum"][kind][0]
            assert not ev["false_alarm"] and ev["onset"] == 0.5 and ev["faults"] == ["friction.1"]
            assert ev["delay"] == pytest.approx(first.time - 0.5) and ev["isolation_correct"]
        if name == "smc_rbf":
            first = diag.first("d_hat", "threshold")
            assert first.detected and 0.5 < first.time < 0.8


def test_diagnosis_never_reads_the_ground_truth(short_runs):
    """The same detections with d and fault_active blanked out; only the evaluation goes."""
    sc, runs = short_runs
    for res, th, diag in runs.values():
        blind = dataclasses.replace(res, d=np.full_like(res.d, np.nan),
                                    fault_active=np.zeros_like(res.fault_active))  # fmt: skip
        again = D.diagnose(blind, sc, th)
        assert again.detections == diag.detections
        assert again.onsets == () and diag.onsets == (0.5, 1.0)
        direct = D.monitor(sc.arm, res.t, res.q, res.dq, res.tau, res.signals.get("d_hat"), th)
        assert direct == diag.detections


def test_as_dict_is_json(short_runs):
    _, runs = short_runs
    diag = runs["smc_rbf"][2]
    data = json.loads(json.dumps(diag.as_dict(), allow_nan=False))
    first = data["residuals"]["momentum"]["threshold"][0]
    assert first["detected"] and first["joints"] == [1, 2, 3, 4]
    assert first["evaluation"]["true_joints"] == [1, 2, 3, 4]
    assert data["residuals"]["momentum"]["calibration"]["rate_resolved"] is False
    assert data["settings"]["observer_gain"] == K_O


def test_fault_free_copy_is_the_scenario_without_faults(short_runs):
    sc, _ = short_runs
    free = D.fault_free(sc)
    assert all(f.onset > sc.simulation.duration and math.isinf(f.end) for f in free.faults)
    a, b = simulate(free, "smc_rbf"), simulate(sc.replace(faults=()), "smc_rbf")
    for name in LOGS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), name)
    assert not a.fault_active.any()


def test_a_fault_free_run_raises_no_alarm(short_runs):
    sc, runs = short_runs
    free = simulate(D.fault_free(sc), "smc")
    diag = D.diagnose(free, sc, runs["smc"][1])
    assert not any(d.detected for per in diag.detections.values() for s in per.values()
                   for d in s)  # fmt: skip


def test_diagnosis_figure(short_runs):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from ftcarm.outputs.plots import diagnosis_figure, diagnosis_overview

    sc, runs = short_runs
    res, _, diag = runs["smc_rbf"]
    fig = diagnosis_figure(res, diag, faults=sc.faults, dpi=50)
    assert isinstance(fig.canvas, FigureCanvasAgg)
    assert sum(ax.get_visible() for ax in fig.axes) == 4
    fig.canvas.draw()
    results = {k: v[0] for k, v in runs.items()}
    both = diagnosis_overview(results, {k: v[2] for k, v in runs.items()}, faults=sc.faults, dpi=50)
    assert len(both.axes) == 8
