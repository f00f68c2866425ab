"""Figures: the five paper figures are written, readable and labelled; plot_result draws one run."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

from ftcarm import plots
from ftcarm.scenario import load_scenario
from ftcarm.simulator import simulate
from tests.conftest import short_scenario

matplotlib.use("Agg")

UNIT = re.compile(r"\((deg|N·m)\)")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short():
    """The paper scenario cut to 2 s, friction from 0.5 s and alpha = 0.5 from 1.0 s."""
    sc = short_scenario(load_scenario("paper"), 2.0, friction=0.5, eff=1.0)
    results = {c: simulate(sc, c) for c in sc.controllers}
    return sc, results


def _visible_axes(fig: Figure):
    return [ax for ax in fig.axes if ax.get_visible()]


def _legend_texts(fig: Figure) -> list[str]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for leg in legends for t in leg.get_texts()]


def test_paper_figures_writes_five_pngs(short, tmp_path):
    import matplotlib.pyplot as plt

    sc, results = short
    onsets = [f.onset for f in sc.faults]
    paths = plots.paper_figures(results, tmp_path / "figs", onsets, dpi=60)
    assert [p.name for p in paths] == list(plots.FIGURE_FILES)
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(plots.FIGURE_FILES)
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC), p
        assert len(data) > 10_000, p
        width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        assert width >= 500 and height >= 350, (p, width, height)
    assert plt.get_fignums() == []  # nothing left open in pyplot


def test_each_figure_has_four_labelled_joint_panels(short):
    sc, results = short
    figs = plots.paper_figure_set(results, faults=sc.faults, dpi=60)
    assert list(figs) == list(plots.FIGURE_FILES)
    for name, fig in figs.items():
        axes = _visible_axes(fig)
        assert len(axes) == 4, name
        assert fig.get_suptitle(), name
        assert _legend_texts(fig), name
        for j, ax in enumerate(axes):
            assert ax.get_title().startswith(f"({'abcd'[j]}) Joint {j + 1}"), name
            assert "s" in ax.get_xlabel() and "(s)" in ax.get_xlabel(), name
            assert UNIT.search(ax.get_ylabel()), (name, ax.get_ylabel())
            assert ax.get_xlim() == (0.0, pytest.approx(2.0))
            # Fault onsets: dashed vertical lines at 0.5 s and 1.0 s, with their labels.
            vlines = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
            xs = {float(np.asarray(ln.get_xdata())[0]) for ln in vlines}
            assert {0.5, 1.0} <= xs, name
            texts = {t.get_text().strip() for t in ax.texts}
            assert {"friction", "α = 0.5"} <= texts, (name, texts)


def test_units_and_controllers(short):
    _, results = short
    figs = plots.paper_figure_set(results, [0.5, 1.0], ["a", "b"], dpi=60)
    ref_deg = np.degrees(results["smc"].q_ref[:, 0])
    lines = _visible_axes(figs["fig4_tracking.png"])[0].get_lines()
    assert any(np.allclose(ln.get_ydata(), ref_deg) for ln in lines)  # θ in degrees
    legend4 = _legend_texts(figs["fig4_tracking.png"])
    assert any(t.startswith("SMC-RBFNN") for t in legend4)
    assert any(re.match(r"SMC(,|$)", t) for t in legend4)
    # Figure 6 holds only the controller with an estimator.
    legend6 = _legend_texts(figs["fig6_estimate.png"])
    assert any("D̂, SMC-RBFNN" in t for t in legend6)
    assert not any(re.search(r"D̂, SMC(,|$)", t) for t in legend6)


def test_any_controller_names(short, tmp_path):
    _, results = short
    renamed = {"mine": results["smc"], "theirs": results["smc_rbf"]}
    figs = plots.paper_figure_set(renamed, dpi=60)
    texts = _legend_texts(figs["fig8_torque.png"])
    assert any(t.startswith("mine") for t in texts)
    assert any(t.startswith("theirs") for t in texts)
    assert len(plots.paper_figures({"only": results["smc"]}, tmp_path, dpi=40)) == 5


def test_spikes_are_clipped_and_said(short):
    _, results = short
    r = results["smc_rbf"]
    tau = r.tau.copy()
    tau[100, 0] = 1e5
    fig = plots.paper_figure_set({"x": dataclasses.replace(r, tau=tau)}, dpi=60)["fig8_torque.png"]
    ax = _visible_axes(fig)[0]
    assert "clipped" in ax.get_title()
    assert ax.get_ylim()[1] < 1e4


def test_stopped_run_is_drawn_and_labelled(short):
    """A run that stopped has NaN logs after the stop: drawn up to it, said in the legend."""
    _, results = short
    r = results["smc"]
    logs = {k: getattr(r, k).copy() for k in ("q", "dq", "tau", "d")}
    signals = {k: v.copy() for k, v in r.signals.items()}
    for a in (*logs.values(), *signals.values()):
        a[120:] = np.nan
    stopped = dataclasses.replace(r, success=False, message="diverged", signals=signals, **logs)
    figs = plots.paper_figure_set({"smc": stopped, "smc_rbf": results["smc_rbf"]}, dpi=60)
    texts = _legend_texts(figs["fig8_torque.png"])
    assert "SMC (stopped early), 0.1 s mean" in texts  # the chattering torque, averaged


def test_fault_label_count_must_match(short):
    _, results = short
    with pytest.raises(ValueError, match="one each"):
        plots.paper_figure_set(results, [0.5, 1.0], ["only one"])


def test_moving_mean_removes_period_two_chattering():
    t = np.arange(200) * 0.01
    x = 5.0 + 80.0 * (-1.0) ** np.arange(200)
    assert np.allclose(plots._moving_mean(t, x)[10:-10], 5.0)
    assert plots._chatters(t, x[:, None])
    assert not plots._chatters(t, np.sin(t)[:, None])


def test_plot_result_returns_figure(short):
    sc, results = short
    fig = results["smc_rbf"].plot(faults=sc.faults)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 16
    assert fig.axes[-1].get_xlabel() == "time (s)"
    fig2 = plots.plot_result(results["smc"], fault_onsets=[0.5])
    assert isinstance(fig2, Figure)


def test_core_does_not_import_matplotlib():
    code = (
        "import sys, ftcarm, ftcarm.simulator, ftcarm.scenario, ftcarm.metrics, ftcarm.cli\n"
        "assert 'matplotlib' not in sys.modules, 'core imported matplotlib'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
