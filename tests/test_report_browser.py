"""report.html in a real browser: headless Chromium, the network cut off.

The page's own script records every error (``window.onerror``, unhandled
rejections, ``console.error``) and, once every Plotly promise has resolved,
writes into ``#ftcarm-status`` how many plots were drawn (the 3D one counts only
if its WebGL scene exists) and where each lies on the page. ``--dump-dom``
reads that back; ``--screenshot`` shows whether the plot areas hold a picture.
Skipped only where Chromium is not installed (.ci/run installs it)."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ftcarm
from tests.conftest import short_scenario_file as _short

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


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("browser")
    out = tmp / "out"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(ftcarm.__file__).resolve().parents[1]), *filter(None, [env.get("PYTHONPATH")])]
    )
    proc = subprocess.run(
        [sys.executable, "-m", "ftcarm", "run", str(_short(tmp)), "--out", str(out),
         "--no-figures", "--report", "-q"],
        capture_output=True, text=True, timeout=TIMEOUT, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1].startswith(f"# wrote {out / 'report.html'} (")
    return out / "report.html"


@pytest.fixture(scope="module")
def page(report, tmp_path_factory):
    """The page after rendering, with #t=2.5 asking the 3D view to go to t = 2.5 s."""
    profile = tmp_path_factory.mktemp("profile")
    proc = _chromium(
        report.as_uri() + "#t=2.5", profile, "--dump-dom", f"--window-size={WIDTH},1200"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_no_errors_and_every_plot_rendered(page, report):
    status = _status(page.stdout)
    assert status.get("done") == "1", "the page's script did not finish"
    assert status["errors"] == ""
    console = [ln for ln in page.stderr.splitlines() if "CONSOLE" in ln]
    assert not [ln for ln in console if re.search(r"error|uncaught", ln, re.I)], console
    expected = len(SPEC_RE.findall(report.read_text(encoding="utf-8")))
    assert expected == 3  # time plots, task space, 3D
    assert status["expected"] == status["rendered"] == str(expected)
    assert "3 of 3 plots rendered" in page.stdout


def test_a_time_in_the_url_moves_the_3d_view(page, report):
    # The same code path as hovering a time plot: goTo(t) -> Plotly.animate on the frame.
    specs = dict(SPEC_RE.findall(report.read_text(encoding="utf-8")))
    times = np.array(json.loads(specs["plot-3d"])["extra"]["frame_times"])
    assert _status(page.stdout)["frame"] == str(int(np.argmin(np.abs(times - 2.5))))


def _blank_regions(img: np.ndarray, rects: list) -> list:
    """The plot areas of a screenshot that look blank: (name, std, ink, coloured) each."""
    bad = []
    for name, x, y, w, h in rects:
        region = img[y : y + h, x : x + w]
        ink = np.mean(np.any(region < 200, axis=2))  # share of pixels that are not near-white
        coloured = np.mean((region.max(axis=2) - region.min(axis=2)) > 80)  # the traces
        if not (region.size and region.std() > 15 and ink > 0.01 and coloured > 0.002):
            bad.append((name, region.std() if region.size else 0.0, ink, coloured))
    # The 3D scene's middle (WebGL) holds the arm, not an empty canvas.
    name, x, y, w, h = rects[2]
    middle = img[y + h // 4 : y + 3 * h // 4, x + w // 4 : x + 3 * w // 4]
    if not np.mean((middle.max(axis=2) - middle.min(axis=2)) > 80) > 0.001:
        bad.append(("plot-3d middle", 0.0, 0.0, 0.0))
    return bad


def test_the_screenshot_shows_every_plot(page, report, tmp_path):
    """Every plot area of a screenshot is drawn. Chromium takes it when the virtual-time
    budget runs out; SwiftShader draws the WebGL frame in real time, and with the cores
    busy (a test suite beside it) one screenshot in a run of many came back with the 3D
    view half drawn, so up to three are taken: a blank area in all three fails."""
    from PIL import Image

    rects = json.loads(_status(page.stdout)["rects"])
    assert [r[0] for r in rects] == ["plot-time", "plot-task", "plot-3d"]
    height = max(y + h for _, _, y, _, h in rects) + 20
    for attempt in range(3):
        shot = tmp_path / f"report{attempt}.png"
        proc = _chromium(
            report.as_uri(), tmp_path / f"profile{attempt}", f"--screenshot={shot}",
            f"--window-size={WIDTH},{height}",
        )  # fmt: skip
        assert proc.returncode == 0 and shot.exists(), proc.stderr[-3000:]
        img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
        assert img.shape[:2] == (height, WIDTH)
        bad = _blank_regions(img, rects)
        if not bad:
            break
    assert not bad, bad
