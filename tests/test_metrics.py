"""Metrics against hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.metrics import Phase, correlation, rmse, rmse_table


def test_rmse_by_hand():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    e = np.array([[1.0, 0.0], [-1.0, 0.0], [3.0, 2.0], [0.0, 0.0]])
    # joint 1: sqrt((1 + 1 + 9 + 0) / 4) = sqrt(2.75); joint 2: sqrt(4 / 4) = 1
    np.testing.assert_allclose(rmse(t, e, degrees=False), [np.sqrt(2.75), 1.0])
    np.testing.assert_allclose(rmse(t, e), np.degrees([np.sqrt(2.75), 1.0]))
    # [0, 2): samples 0 and 1 -> joint 1 = 1, joint 2 = 0
    np.testing.assert_allclose(rmse(t, e, 0.0, 2.0, degrees=False), [1.0, 0.0])
    # [2, end]: samples 2 and 3 -> sqrt(9 / 2), sqrt(4 / 2)
    np.testing.assert_allclose(rmse(t, e, 2.0, None, degrees=False), [np.sqrt(4.5), np.sqrt(2)])
    with pytest.raises(ValueError, match="no samples"):
        rmse(t, e, 5.0, 6.0)


def test_phases_cover_every_sample_once():
    t = np.arange(3001) * 0.01
    phases = (Phase(0, 10), Phase(10, 20), Phase(20, 30, closed=True))
    counts = sum(p.mask(t).astype(int) for p in phases)
    assert np.all(counts == 1)
    assert [int(p.mask(t).sum()) for p in phases] == [1000, 1000, 1001]


def test_rmse_table_matches_rmse():
    rng = np.random.default_rng(0)
    t = np.arange(301) * 0.1
    e = rng.normal(size=(301, 4))
    phases = (Phase(0, 10), Phase(10, 30, closed=True))
    table = rmse_table(t, e, phases)
    np.testing.assert_allclose(table["rmse_rad"], rmse(t, e, degrees=False))
    np.testing.assert_allclose(table["phases"][0]["rmse_deg"], rmse(t, e, 0, 10))
    np.testing.assert_allclose(table["phases"][1]["rmse_deg"], rmse(t, e, 10, None))


def test_correlation_by_hand():
    a = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    b = np.array([[2.0, 3.0], [4.0, 2.0], [6.0, 1.0]])
    np.testing.assert_allclose(correlation(a, b), [1.0, -1.0])


def test_window_metrics_by_hand():
    from ftcarm.components.metrics import window_metrics

    t = np.array([0.0, 0.5, 1.0, 1.5])
    e = np.radians([[1.0], [-2.0], [0.0], [3.0]])  # degrees, one joint
    tau = np.array([[2.0], [-2.0], [4.0], [0.0]])
    m = window_metrics(t, e, tau, tau_max=np.array([3.0]))
    np.testing.assert_allclose(m["rmse_deg"], [np.sqrt((1 + 4 + 0 + 9) / 4)])
    np.testing.assert_allclose(m["max_error_deg"], [3.0])
    np.testing.assert_allclose(m["iae_deg_s"], [0.5 * (1 + 2 + 0 + 3)])
    np.testing.assert_allclose(m["itae_deg_s2"], [0.5 * (0 * 1 + 0.5 * 2 + 1.0 * 0 + 1.5 * 3)])
    # the time from the window's start: the same window later in a run weighs the same
    later = window_metrics(t + 10.0, e, tau)["itae_deg_s2"]
    np.testing.assert_allclose(later, m["itae_deg_s2"], rtol=1e-12)
    np.testing.assert_allclose(m["tau_rms"], [np.sqrt((4 + 4 + 16 + 0) / 4)])
    np.testing.assert_allclose(m["tau_peak"], [4.0])
    np.testing.assert_allclose(m["energy"], [0.5 * (4 + 4 + 16 + 0)])
    np.testing.assert_allclose(m["tv_rate"], [(4 + 6 + 4) / 1.5])
    np.testing.assert_allclose(m["saturated"], [0.25])
    assert "saturated" not in window_metrics(t, e, tau)


def test_high_frequency_share_separates_smooth_from_switching():
    from ftcarm.components.metrics import high_frequency_share

    ts = 0.01
    t = np.arange(3000) * ts
    smooth = 50 * np.sin(2 * np.pi * 0.1 * t)
    switching = 40 * np.where(np.arange(3000) % 2 == 0, 1.0, -1.0)  # 50 Hz
    x = np.column_stack([smooth, switching, smooth + switching, np.ones(3000)])
    share = high_frequency_share(x, ts, 5.0)
    assert share[0] < 1e-6 and share[1] > 1 - 1e-9 and share[3] == 0.0
    # the powers of the two add (orthogonal): 40² against 50² / 2
    np.testing.assert_allclose(share[2], 1600 / (1600 + 1250), rtol=1e-3)


def test_onsets_and_recovery_by_hand():
    from ftcarm.components.metrics import after_onsets, onsets_of

    t = np.arange(10) * 1.0
    active = np.zeros((10, 2), dtype=bool)
    active[3:, 0] = True  # on at 3 s, stays
    active[6:8, 1] = True  # on at 6 s, off at 8 s
    assert onsets_of(t, active) == [3.0, 6.0]
    e = np.radians(np.array([[0, 0, 0, 2, 1, 0.1, 0, 0, 0, 0],
                             [0, 0, 0, 0, 0, 0, 3, 0.2, 0, 1]], dtype=float).T)  # fmt: skip
    a, b = after_onsets(t, e, [3.0, 6.0], band_deg=0.5)
    # joint 1 leaves the band at 3 and 4, is back at 5 s: 2 s; joint 2 never leaves in [3, 6)
    assert a == {"onset": 3.0, "peak_error_deg": [2.0, 0.0], "recovery_s": [2.0, 0.0]}
    # from 6 s to the end: joint 1 stays inside; joint 2 is outside at the last sample
    assert b["recovery_s"] == [0.0, None]
    np.testing.assert_allclose(b["peak_error_deg"], [0.0, 3.0])


def test_the_registry_names_every_table():
    """Each metric is declared once: the JSON units, the column names, the comparison's
    and the sweep summary's tables, the tuner's objective all come from METRICS."""
    from ftcarm.analysis import compare, sweep_report, sweep_runs, tune
    from ftcarm.components.metrics import METRICS, UNITS, column_name

    keys = [m.key for m in METRICS]
    assert keys[-1] == "saturated" and METRICS[-1].limited
    assert [k for k in UNITS][: len(keys)] == keys
    assert [column_name(k) for k in ("rmse_deg", "iae_deg_s", "tau_rms", "energy", "tv_rate",
                                     "hf_share", "recovery_s", "t0")] == [
        "rmse_deg", "iae_deg_s", "tau_rms_Nm", "energy_N2m2s", "tv_rate_Nm_s", "hf_share",
        "recovery_s", "t0_s"]  # fmt: skip
    assert [k for k, _, _ in compare.TABLE] == keys[:-1]
    table = {k: (head, joints) for k, head, joints in compare.TABLE}
    assert table["rmse_deg"] == ("RMSE (deg)", "mean")
    assert table["energy"] == ("∫τ² dt (N²·m²·s)", "sum")
    assert [k for k, _ in sweep_report.METRIC_TABLE] == [m.key for m in METRICS if m.summary]
    assert set(sweep_runs.SWEEP_METRICS) == set(keys) - {"rmse_deg"}
    assert tune.OBJECTIVE_KEYS == tuple(keys)


def test_a_malformed_metric_is_refused():
    import dataclasses

    from ftcarm.components.metrics import METRICS, check_metrics

    rmse_ = METRICS[0]
    for changes, msg in [({"joints": "median"}, "joints 'median' is not one of mean, max, sum"),
                         ({"unit": "furlong"}, "unit 'furlong' has no ASCII form"),
                         ({"key": "rmse deg"}, "not an identifier")]:  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            check_metrics((dataclasses.replace(rmse_, **changes),))
    with pytest.raises(ValueError, match="declared twice"):
        check_metrics((rmse_, rmse_))
