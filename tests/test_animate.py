"""`ftcarm animate`: the GIF of a short run, its ownership, and one line for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ftcarm.cli import main
from ftcarm.outputs import animate as anim
from tests.conftest import bias_scenario_file, short_tree_scenario_file
from tests.conftest import short_scenario_file as _short

PANEL = round(anim.PANEL_INCHES * anim.DPI)  # px, one controller's panel


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("anim")
    out = tmp / "run"
    cmd = [sys.executable, "-m", "ftcarm", "run", str(_short(tmp)), "--out", str(out)]
    proc = subprocess.run([*cmd, "--no-figures", "-q"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def _frames(path: Path) -> tuple[tuple[int, int], list[np.ndarray], list[int]]:
    """The GIF's size, its frames (RGB) and their durations (ms)."""
    with Image.open(path) as img:
        frames, durations = [], []
        for k in range(img.n_frames):
            img.seek(k)
            durations.append(img.info["duration"])
            frames.append(np.asarray(img.convert("RGB")))
        return img.size, frames, durations


def _one_line_error(capsys, *argv: str) -> str:
    assert main(["-q", "animate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ftcarm: error: ") and len(err.strip().splitlines()) == 1, err
    return err


def test_default_gif_both_controllers_in_the_manifest(run_dir, capsys):
    assert main(["-q", "animate", str(run_dir)]) == 0
    line = capsys.readouterr().out.strip()
    gif = run_dir / "arm.gif"
    # 3 s at 2x and 10 fps: a frame every 0.2 s, t = 0 .. 3 both included.
    assert line == f"# wrote {gif} (16 frames, 1.6 s at 10 fps, {gif.stat().st_size / 1e6:.2f} MB)"
    size, frames, durations = _frames(gif)
    assert len(frames) == 16 and set(durations) == {100}
    assert size == (2 * PANEL, PANEL)
    assert not np.array_equal(frames[0], frames[-1])  # the arm moves, the title changes
    assert not np.array_equal(frames[7], frames[8])
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert "arm.gif" in manifest["files"] and "summary.json" in manifest["files"]
    assert not list(run_dir.glob(".ftcarm-staging-*"))
    assert main(["-q", "animate", str(run_dir)]) == 0  # its own file: replaced


def test_one_controller_to_a_new_file(run_dir, tmp_path, capsys):
    out = tmp_path / "one.gif"
    argv = [str(run_dir), "--controller", "smc_rbf", "--out", str(out)]
    argv += ["--fps", "4", "--speed", "1"]
    assert main(["-q", "animate", *argv]) == 0
    size, frames, durations = _frames(out)
    assert len(frames) == 13 and set(durations) == {250}  # every 0.25 s of 0 .. 3 s
    assert size == (PANEL, PANEL)  # one panel
    before = out.read_bytes()
    capsys.readouterr()
    assert "exists" in _one_line_error(capsys, *argv)  # never replaced
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.gif"]  # no temporary left


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["{tmp}"], "is not a results folder"),
        (["{run}", "--controller", "pid"], "--controller: pid: not in the run"),
        (["{run}", "--fps", "0"], "--fps: must be a number > 0"),
        (["{run}", "--speed", "-1"], "--speed: must be a number > 0"),
        (["{run}", "--speed", "nan"], "--speed: must be a number > 0"),
        (["{run}", "--out", "{tmp}/arm.avi"], "unknown suffix '.avi'"),
        (["{run}", "--speed", "0.001"], "at most 3000: lower --fps or raise --speed"),
        (["{run}", "--fps", "100"], "over 50 for a GIF"),
        (["{run}", "--out", "{tmp}/no/arm.gif"], "is not a folder"),
    ],
)
def test_bad_input_is_one_line(run_dir, tmp_path, capsys, argv, expect):
    argv = [a.format(run=run_dir, tmp=tmp_path) for a in argv]
    assert expect in _one_line_error(capsys, *argv)
    assert list(tmp_path.iterdir()) == []


def test_a_users_gif_in_the_run_folder_is_not_replaced(run_dir, capsys):
    mine = run_dir / "mine.gif"
    mine.write_bytes(b"not ftcarm's")
    try:
        assert "not written by ftcarm" in _one_line_error(capsys, str(run_dir), "--out", str(mine))
        assert mine.read_bytes() == b"not ftcarm's"
    finally:
        mine.unlink()


def test_mp4_without_ffmpeg_says_how_to_get_it(run_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(anim, "find_ffmpeg", lambda: None)
    err = _one_line_error(capsys, str(run_dir), "--out", str(tmp_path / "arm.mp4"))
    assert "pip install imageio-ffmpeg" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(anim.find_ffmpeg() is None, reason="no ffmpeg (pip install imageio-ffmpeg)")
def test_mp4_with_ffmpeg(run_dir, tmp_path):
    out = tmp_path / "arm.mp4"
    assert main(["-q", "animate", str(run_dir), "--out", str(out)]) == 0
    assert out.stat().st_size > 1000 and out.read_bytes()[4:8] == b"ftyp"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.mp4"]


# ------------------------------------------------------------------ tree arms, fault titles


@pytest.fixture(scope="module")
def ur5_dir(tmp_path_factory) -> Path:
    """A 2 s ur5-faults run of PD + G (tests/conftest.py: short_tree_scenario_file)."""
    tmp = tmp_path_factory.mktemp("ur5")
    out = tmp / "run"
    argv = ["-q", "run", str(short_tree_scenario_file(tmp, "ur5")), "--out", str(out)]
    assert main([*argv, "--no-figures"]) == 0
    return out


def test_a_tree_arm_is_animated(ur5_dir, capsys):
    """The UR5 (a tree ArmModel): one panel, 5 frames (t = 0, 0.5, ..., 2 s). Before, the
    animation knew only the DH arm: 'ArmModel' object has no attribute 'link_points'."""
    assert main(["-q", "animate", str(ur5_dir), "--fps", "2", "--speed", "1"]) == 0
    assert "(5 frames, 2.5 s at 2 fps" in capsys.readouterr().out
    size, frames, _ = _frames(ur5_dir / "arm.gif")
    assert size == (PANEL, PANEL) and len(frames) == 5
    assert not np.array_equal(frames[0], frames[-1])


def test_the_title_names_the_faults_active_then_with_joints_and_interval(tmp_path, monkeypatch):
    """Biases on joint 2 for 0.5-1.5 s and on joints 1, 4 from 1 s: the title at each frame
    names those with onset <= t < end (before: every fault since its onset, end ignored)."""
    from matplotlib.text import Text

    out = tmp_path / "run"
    assert main(["-q", "run", str(bias_scenario_file(tmp_path)), "--out", str(out),
                 "--no-figures"]) == 0  # fmt: skip
    titles: list[str] = []
    original = Text.set_text
    monkeypatch.setattr(
        Text, "set_text", lambda self, s: titles.append(str(s)) or original(self, s)
    )
    anim.animate(out, fps=2, speed=1)  # t = 0, 0.5, 1, 1.5, 2 s
    faults = [t.split("\n", 1)[1].replace("\n", " ") for t in titles if "faults:" in t]
    first, second = "torque_bias on joint 2, 0.5-1.5 s", "torque_bias on joints 1, 4 from 1 s"
    assert faults == ["faults: none", f"faults: {first}", f"faults: {first}; {second}",
                      f"faults: {second}", f"faults: {second}"]  # fmt: skip


def test_both_arm_kinds_draw_the_same_way():
    """``link_points`` (base, joint origins, tool) and ``link_parents`` on the DH arm and on
    tree arms, a branching one included: the tool is the last point, every parent comes
    before its point, and a tree's points are its frame origins."""
    from ftcarm import load_arm
    from ftcarm.model.loader import builtin_arm_model
    from tests.test_tree import random_tree

    rng = np.random.default_rng(3)
    tree = random_tree(6, 3)
    assert not tree.is_chain()
    for arm in (load_arm("paper"), builtin_arm_model("ur5"), tree):
        q = rng.uniform(-1.0, 1.0, (4, arm.n))
        pts = arm.link_points(q)
        parents = arm.link_parents
        assert pts.shape == (4, arm.n + 2, 3) and len(parents) == arm.n + 2
        assert parents[0] == -1 and all(0 <= p < k for k, p in enumerate(parents) if k)
        np.testing.assert_allclose(pts[:, -1], arm.tool_position(q), atol=1e-12)
        np.testing.assert_array_equal(arm.link_points(q[1]), pts[1])
        if arm.dh is None:  # a tree: its joint origins, parent -> child (DH: its DH frames)
            np.testing.assert_allclose(pts[1, 1:-1], arm.frames(q[1])[1], atol=1e-12)
            assert parents[1:-1] == tuple(j.parent + 1 for j in arm.joints)
    assert load_arm("paper").link_parents == (-1, 0, 1, 2, 3, 4)


def test_a_branching_tree_is_drawn(tmp_path):
    """Frames of a branching tree arm (its links in strokes with gaps) from a stand-in run."""
    from types import SimpleNamespace

    from tests.test_tree import random_tree

    arm = random_tree(5, 1)
    assert not arm.is_chain()
    t = np.linspace(0.0, 1.0, 11)
    q = 0.3 * np.sin(np.outer(t, np.arange(1, arm.n + 1)))
    log = SimpleNamespace(t=t, q=q, q_ref=q)
    run = SimpleNamespace(scenario=SimpleNamespace(arm=arm, faults=()), logs={"pd_g": log})
    frames = list(anim._frames(run, ["pd_g"], np.array([0.0, 1.0]), lambda k: None))
    assert len(frames) == 2 and frames[0].shape == (PANEL, PANEL, 3)
    assert not np.array_equal(frames[0], frames[1])
