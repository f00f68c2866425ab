"""Metrics against hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.metrics import Phase, correlation, rmse, rmse_table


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
