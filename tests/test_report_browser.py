"""report.html in a real browser: headless Chromium, the network cut off.

The page's own script records every error (``window.onerror``, unhandled
rejections, ``console.error``) and, once every Plotly promise has resolved,
writes into ``#ftcarm-status`` how many plots were drawn (the 3D one counts only
if its WebGL scene exists) and where each lies on the page. ``--dump-dom``
reads that back; ``--screenshot``, in the same Chromium run, shows whether the
plot areas hold a picture. The reports of four arms (:data:`ARMS`): the paper's
DH arm, two tree arms and a URDF arm. Skipped only where Chromium is not
installed (.ci/run installs it)."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ftcarm.cli import main
from tests.conftest import short_scenario_file as _short
from tests.conftest import short_tree_scenario_file, upstream_ur5_urdf

CHROMIUM = shutil.which("chromium") or (
    "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="chromium is not installed (apt-get install chromium; .ci/run installs it)",
)
TIMEOUT = 180  # s: bound on every subprocess wait
WIDTH = 1400
OFFLINE = ["--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND"]
SPEC_RE = re.compile(r'<script type="application/json" data-plot="([\w-]+)">(.*?)</script>', re.S)


def _chromium(url: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", *OFFLINE,
        "--enable-unsafe-swiftshader",  # WebGL in software for the 3D view (no GPU here)
        "--enable-logging=stderr", "--v=0", "--hide-scrollbars",
        "--virtual-time-budget=30000", *args, url,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)


def _status(dom: str) -> dict[str, str]:
    m = re.search(r'<div id="ftcarm-status"([^>]*)>', dom)
    assert m, "no #ftcarm-status in the page"
    return {k: html.unescape(v) for k, v in re.findall(r'data-([\w-]+)="([^"]*)"', m.group(1))}


ARMS = ("paper", "ur5", "panda", "urdf")
"""The reports opened: the paper arm (ftcarm.model.dh.Arm, a 3 s run of both controllers), the
UR5 and the Panda (ftcarm.model.tree.ArmModel, 2 s of PD + G) and example-robot-data's own UR5
URDF loaded as a URDF arm (tests/conftest.py: short_tree_scenario_file)."""
HEIGHT = 4000  # px: the screenshot's window, taller than any of these pages
AT = 1.5  # s: the time in the URL (#t=1.5) that the 3D view must move to


@pytest.fixture(scope="module", params=ARMS)
def report(request, tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp(f"browser-{request.param}")
    if request.param == "paper":
        scenario = _short(tmp)
    elif request.param == "urdf":
        urdf = upstream_ur5_urdf()
        if urdf is None:
            pytest.skip("example-robot-data is not installed (pip install example-robot-data)")
        scenario = short_tree_scenario_file(tmp, "ur5", urdf)
    else:
        scenario = short_tree_scenario_file(tmp, request.param)
    out = tmp / "out"
    argv = ["-q", "run", str(scenario), "--out", str(out), "--no-figures", "--report"]
    assert main(argv) == 0  # in this process: the ur5 and URDF runs share their kernels
    assert (out / "report.html").is_file()
    return out / "report.html"


def _blank_regions(img: np.ndarray, rects: list) -> list:
    """The plot areas of a screenshot that look blank: (name, std, ink, coloured) each."""
    bad = []
    for name, x, y, w, h in rects:
        region = img[y : y + h, x : x + w]
        ink = np.mean(np.any(region < 200, axis=2))  # share of pixels that are not near-white
        # The traces: one arm of PD + G alone, 7 px wide, is 0.2 % of the 3D view.
        coloured = np.mean((region.max(axis=2) - region.min(axis=2)) > 80)
        if not (region.size and region.std() > 15 and ink > 0.01 and coloured > 0.001):
            bad.append((name, region.std() if region.size else 0.0, ink, coloured))
    # The 3D scene's middle (WebGL) holds the arm, not an empty canvas.
    name, x, y, w, h = rects[2]
    middle = img[y + h // 4 : y + 3 * h // 4, x + w // 4 : x + 3 * w // 4]
    if not np.mean((middle.max(axis=2) - middle.min(axis=2)) > 80) > 0.001:
        bad.append(("plot-3d middle", 0.0, 0.0, 0.0))
    return bad


@pytest.fixture(scope="module")
def page(report, tmp_path_factory):
    """The page after rendering (``#t=1.5`` asks the 3D view to go to t = 1.5 s): the DOM
    and a screenshot, from one Chromium run. SwiftShader draws the WebGL frame in real time,
    and with the cores busy (a test suite beside it) one screenshot in a run of many came
    back with the 3D view half drawn, so up to three runs are made: the first whose plot
    areas all hold a picture is kept, else the last. Returns the run, its status, the plot
    rectangles and the blank areas of the screenshot (a list, empty if none)."""
    from PIL import Image

    tmp = tmp_path_factory.mktemp("page")
    for attempt in range(3):
        shot = tmp / f"report{attempt}.png"
        proc = _chromium(
            f"{report.as_uri()}#t={AT}", tmp / f"profile{attempt}", "--dump-dom",
            f"--screenshot={shot}", f"--window-size={WIDTH},{HEIGHT}",
        )  # fmt: skip
        assert proc.returncode == 0 and shot.exists(), proc.stderr[-3000:]
        status = _status(proc.stdout)
        rects = json.loads(status.get("rects", "[]"))
        img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
        assert img.shape[:2] == (HEIGHT, WIDTH)
        assert rects and max(y + h for _, _, y, _, h in rects) <= HEIGHT, rects
        bad = _blank_regions(img, rects)
        if not bad:
            break
    return proc, status, rects, bad


def test_no_errors_and_every_plot_rendered(page, report):
    proc, status, _, _ = page
    assert status.get("done") == "1", "the page's script did not finish"
    assert status["errors"] == ""
    console = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln]
    assert not [ln for ln in console if re.search(r"error|uncaught", ln, re.I)], console
    expected = len(SPEC_RE.findall(report.read_text(encoding="utf-8")))
    assert expected == 3  # time plots, task space, 3D
    assert status["expected"] == status["rendered"] == str(expected)
    assert "3 of 3 plots rendered" in proc.stdout


def test_a_time_in_the_url_moves_the_3d_view(page, report):
    # The same code path as hovering a time plot: goTo(t) -> Plotly.animate on the frame.
    specs = dict(SPEC_RE.findall(report.read_text(encoding="utf-8")))
    times = np.array(json.loads(specs["plot-3d"])["extra"]["frame_times"])
    assert page[1]["frame"] == str(int(np.argmin(np.abs(times - AT))))


def test_the_screenshot_shows_every_plot(page):
    """Every plot area of the screenshot is drawn, the middle of the 3D scene included."""
    _, _, rects, bad = page
    assert [r[0] for r in rects] == ["plot-time", "plot-task", "plot-3d"]
    assert not bad, bad
