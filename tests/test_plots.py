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

from ftcarm.config.scenario import load_scenario
from ftcarm.outputs import display, plot_panels, plots
from ftcarm.sim.simulator import simulate
from tests.conftest import bias_scenario_file, short_scenario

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
    assert np.allclose(plot_panels.moving_mean(t, x)[10:-10], 5.0)
    assert plot_panels.chatters(t, x[:, None])
    assert not plot_panels.chatters(t, np.sin(t)[:, None])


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
        "import sys, ftcarm, ftcarm.sim.simulator, ftcarm.config.scenario\n"
        "import ftcarm.components.metrics, ftcarm.cli\n"
        "assert 'matplotlib' not in sys.modules, 'core imported matplotlib'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------ faults by interval and joints


@pytest.fixture(scope="module")
def bias(tmp_path_factory):
    """:data:`tests.conftest.BIAS_SCENARIO` run: biases on joint 2 for 0.5-1.5 s and on
    joints 1 and 4 from 1 s (the kernel of tests/test_torque_bias.py)."""
    sc = load_scenario(bias_scenario_file(tmp_path_factory.mktemp("bias")))
    return sc, {"pd_g": simulate(sc, "pd_g")}


def _fault_lines(ax) -> dict[str, set[float]]:
    """The vertical fault lines of a panel by style: dashed (onsets), dotted (ends)."""
    out: dict[str, set[float]] = {"--": set(), ":": set()}
    for ln in ax.get_lines():
        x = np.asarray(ln.get_xdata(), dtype=float)
        if ln.get_linestyle() in out and x.size == 2 and x[0] == x[1]:
            out[ln.get_linestyle()].add(float(x[0]))
    return out


def test_fault_marks_say_interval_and_joints():
    from ftcarm.components.faults.torque_bias import TorqueBias

    sc = load_scenario("paper")
    faults = [*sc.faults, TorqueBias(bias=(0.0, 3.0, 0.0, 0.0), onset=5, end=8, joints=(2,)),
              TorqueBias(bias=(1.0,) * 4, onset=6, joints=(1, 4))]  # fmt: skip
    marks = display.fault_marks(faults)
    assert [m.describe() for m in marks] == [
        "friction from 10 s", "α = 0.5 from 20 s", "torque_bias on joint 2, 5-8 s",
        "torque_bias on joints 1, 4 from 6 s",
    ]  # fmt: skip
    bias = marks[2]
    assert [bias.active(t) for t in (4.99, 5.0, 7.99, 8.0, 24.0)] == [0, 1, 1, 0, 0]
    assert [bias.acts_on(j) for j in (1, 2, 3, 4)] == [False, True, False, False]
    assert display.active_faults(marks, 9.0) == "torque_bias on joints 1, 4 from 6 s"
    assert display.active_faults(marks, 7.0) == (
        "torque_bias on joint 2, 5-8 s; torque_bias on joints 1, 4 from 6 s"
    )
    assert display.active_faults(marks, 1.0) == "none"


def test_figures_mark_onset_and_end_only_on_the_joints_of_the_fault(bias):
    """Joint 2: the first bias's onset (0.5 s, dashed) and end (1.5 s, dotted, "ends");
    joints 1 and 4: the second's onset only (1 s); joint 3: nothing. (Before: both onsets
    on every joint, no end.)"""
    sc, results = bias
    expect = {1: ({1.0}, set()), 2: ({0.5}, {1.5}), 3: (set(), set()), 4: ({1.0}, set())}
    for name, fig in plots.paper_figure_set(results, faults=sc.faults, dpi=40).items():
        for j, ax in enumerate(_visible_axes(fig), start=1):
            lines = _fault_lines(ax)
            assert (lines["--"], lines[":"]) == expect[j], (name, j, lines)
            texts = {t.get_text().strip() for t in ax.texts} & {"torque_bias", "torque_bias ends"}
            assert texts == {2: {"torque_bias", "torque_bias ends"}, 3: set()}.get(
                j, {"torque_bias"}
            ), (name, j, texts)
    one = plots.plot_result(results["pd_g"], faults=sc.faults)
    grid = np.asarray(one.axes).reshape(4, 4)
    for j in range(4):
        for i in range(4):
            lines = _fault_lines(grid[i, j])
            assert (lines["--"], lines[":"]) == expect[j + 1], (i, j)


def _small_figure(seed: int = 0) -> Figure:
    """A constrained-layout figure like the paper figures' (panels, titles, an outside
    legend), small enough to draw in a blink."""
    rng = np.random.default_rng(seed)
    fig = plot_panels.new_figure((4.0, 2.0), 40)
    for ax in fig.subplots(1, 2):
        ax.plot(rng.normal(size=200), lw=0.5, label="x")
        ax.set_title("(a) Joint 1", fontsize=10)
        ax.set_ylabel("θ (deg)")
    fig.suptitle("Joint angles")
    fig.legend(*fig.axes[0].get_legend_handles_labels(), loc="outside lower center")
    return fig


def test_save_png_is_savefig_with_one_draw(tmp_path, monkeypatch):
    """The same bytes as ``savefig``, with one draw of the figure instead of two."""
    draws = []
    original = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, r: draws.append(1) or original(self, r))
    _small_figure().savefig(tmp_path / "a.png", dpi=40)
    assert len(draws) == 2
    plots.save_png(_small_figure(), tmp_path / "b.png", 40)
    assert len(draws) == 3
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


def test_paper_figures_show_progress_unless_quiet(short, tmp_path, capsys, monkeypatch):
    """A step per figure (the figures here are empty stand-ins: the wiring is tested)."""
    from ftcarm import feedback

    _, results = short
    monkeypatch.setattr(feedback, "LINE_EVERY", 0.0)  # stderr is no terminal: a line each
    stand_ins = {
        name: lambda: plot_panels.new_figure((1.0, 1.0), 20) for name in plots.FIGURE_FILES
    }
    monkeypatch.setattr(plots, "_figure_builders", lambda *args: dict(stand_ins))
    paths = plots.paper_figures(results, tmp_path / "a", dpi=20, progress=True)
    assert [p.name for p in paths] == list(plots.FIGURE_FILES)
    err = capsys.readouterr().err.splitlines()
    assert [line.rsplit(", ", 1)[0] for line in err] == [
        f"ftcarm: figures: {100 * k / 5:.0f}% ({k} of 5 figures" for k in range(1, 6)
    ]
    feedback.set_quiet(True)
    try:
        plots.paper_figures(results, tmp_path / "b", dpi=20, progress=True)
    finally:
        feedback.set_quiet(False)
    assert capsys.readouterr().err == ""
    plots.paper_figures(results, tmp_path / "c", dpi=20)  # a library call: quiet by default
    assert capsys.readouterr().err == ""


def test_link_path_draws_every_segment_of_a_tree_once():
    chain = display.link_path((-1, 0, 1, 2))
    assert chain.tolist() == [0, 1, 2, 3]
    # base 0 -> joint 1 (point 1) -> joints 2 and 4 (points 2, 4); 2 -> 3; tool on 3.
    parents = (-1, 0, 1, 2, 1, 3)
    path = display.link_path(parents)
    assert path.tolist() == [0, 1, 2, 3, 5, -1, 1, 4]
    strokes = np.split(path, np.flatnonzero(path < 0))
    pairs = [zip(s[s >= 0][:-1], s[s >= 0][1:], strict=True) for s in strokes]
    segments = {(int(a), int(b)) for pair in pairs for a, b in pair}
    assert segments == {(p, k) for k, p in enumerate(parents) if p >= 0}
    pts = np.arange(6 * 3, dtype=float).reshape(6, 3)
    line = display.link_polyline(pts, parents)
    assert line.shape == (8, 3) and np.isnan(line[5]).all()
    np.testing.assert_array_equal(line[6], pts[1])
