"""An animation of a run: the arm in 3D, one panel per controller, as a GIF or an MP4.

``animate(folder)`` reads a results folder of ``ftcarm run``
(:func:`ftcarm.outputs.report.read_results`) and draws, per controller, the links as
segments from each point to its parent, with a marker at each joint
(``link_points`` and ``link_parents`` of the arm, a :class:`ftcarm.model.tree.ArmModel`,
which may branch), the tool's path so far and
the whole reference tool path (dashed), on axes whose limits are fixed over the
whole run and equal in x, y and z. Each panel's title gives the time, the
controller and the faults active at that time (``onset <= t < end``, with their
joints and interval: :class:`ftcarm.outputs.display.FaultMark`).

Frames are ``speed / fps`` seconds of simulated time apart, from t = 0 to the
end of the run (both included); the defaults (10 fps, 2x) make the 30 s paper
run 151 frames, 15.1 s long. Figures are built on an Agg canvas, never through
``pyplot`` (as in :mod:`ftcarm.outputs.plots`). A GIF is written with Pillow (one
palette for all frames); an MP4 needs an ``ffmpeg``: on the PATH, or from the
``imageio-ffmpeg`` package.

Where the file goes (:mod:`ftcarm.outdir`): by default ``DIR/arm.gif``, a file
that ftcarm owns, staged and renamed in and listed in ``DIR/manifest.json``.
An ``out`` directly in the run folder is owned the same way; an ``out``
anywhere else never replaces an existing file.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import textwrap
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcarm import outdir
from ftcarm.errors import ConfigError

if TYPE_CHECKING:
    from ftcarm.outputs.report import RunFolder

DEFAULT_FPS = 10.0
DEFAULT_SPEED = 2.0
DEFAULT_NAME = "arm.gif"
MAX_FRAMES = 3000
MAX_GIF_FPS = 50.0  # GIF delays are whole 1/100 s, and viewers slow down shorter ones
SUFFIXES = (".gif", ".mp4")
PANEL_INCHES = 4.8
DPI = 80  # 384 px square panels
TITLE_WIDTH = 64  # characters of a title line before the active faults wrap: one panel's width
FFMPEG_HINT = "pip install imageio-ffmpeg"


@dataclass(frozen=True)
class Animation:
    """What :func:`animate` wrote."""

    path: Path
    frames: int
    fps: float
    size: int  # bytes

    @property
    def duration(self) -> float:
        """Playing time, s."""
        return self.frames / self.fps


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the frames: 0, speed/fps, ... up to t_end (included when on the grid)."""
    step = speed / fps
    n = math.floor(t_end / step + 1e-9) + 1
    if n > MAX_FRAMES:
        raise ConfigError(
            "--fps/--speed", "",
            f"{n} frames for {t_end:g} s at {fps:g} fps and speed {speed:g}; at most "
            f"{MAX_FRAMES}: lower --fps or raise --speed",
        )  # fmt: skip
    return np.arange(n) * step


def check_options(fps: float, speed: float, suffix: str) -> None:
    for flag, value in (("--fps", fps), ("--speed", speed)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(flag, "", f"must be a number > 0, got {value:g}")
    if suffix not in SUFFIXES:
        raise ConfigError("--out", "", f"unknown suffix {suffix or '(none)'!r}: use .gif or .mp4")
    if suffix == ".gif" and fps > MAX_GIF_FPS:
        raise ConfigError(
            "--fps", "",
            f"{fps:g} is over {MAX_GIF_FPS:g} for a GIF (frame delays are whole 1/100 s); "
            "lower --fps or write an .mp4",
        )  # fmt: skip


def animate(
    folder: str | Path,
    controller: str | None = None,
    out: str | Path | None = None,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    progress: bool = False,
) -> Animation:
    """Animate the run in ``folder``: all its controllers side by side, or ``controller``.

    ``out``: a ``.gif`` or ``.mp4`` path (default ``folder/arm.gif``). Bad input is a
    :class:`~ftcarm.errors.ConfigError` (one line in the CLI), raised before any drawing.
    """
    from ftcarm.outputs.report import read_results

    folder = Path(folder)
    target = Path(out) if out is not None else folder / DEFAULT_NAME
    check_options(fps, speed, target.suffix.lower())
    run = read_results(folder)
    names = list(run.logs)
    if controller is not None:
        if controller not in run.logs:
            raise ConfigError(
                "--controller", controller, f"not in the run in {folder} ({', '.join(names)})"
            )
        names = [controller]
    t_end = min(float(run.logs[c].t[-1]) for c in names)
    times = frame_times(t_end, fps, speed)
    writer = _gif if target.suffix.lower() == ".gif" else _mp4_writer()

    def write(path: Path) -> None:
        from ftcarm.feedback import Progress

        with Progress(len(times), "animate", unit="frame", enabled=progress) as bar:
            frames = _frames(run, names, times, bar.set)
            writer(path, frames, fps)

    owned = target.parent.absolute().resolve() == folder.absolute().resolve()
    if owned:
        _write_owned(folder, target.name, write)
    else:
        _write_new(target, write)
    return Animation(target, len(times), fps, target.stat().st_size)


# ------------------------------------------------------------------------------ output


def _write_owned(folder: Path, name: str, write: Callable[[Path], None]) -> None:
    """Write ``folder/name`` as one of the run's files: staged, renamed in, in the manifest."""
    outdir.write_run_files(folder, [name], lambda staging: write(staging / name))


def _write_new(target: Path, write: Callable[[Path], None]) -> None:
    """Write a file that must not exist yet: to a temporary name beside it, then into place."""
    if target.exists() or target.is_symlink():
        raise outdir.OutputError(target, "exists; ftcarm does not replace it: choose another --out")
    parent = target.parent
    if not parent.is_dir():
        raise outdir.OutputError(parent, "is not a folder; create it or choose another --out")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=parent)
        os.close(fd)
    except OSError as exc:
        raise outdir.os_error(parent, exc) from None
    tmp = Path(tmp_name)
    try:
        write(tmp)
        if target.exists():  # made while we drew
            raise outdir.OutputError(target, "was created meanwhile; ftcarm does not replace it")
        os.replace(tmp, target)
    except OSError as exc:
        raise outdir.os_error(target, exc) from None
    finally:
        tmp.unlink(missing_ok=True)


def _gif(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    """A looping GIF, all frames on the palette of the first one (no dithering)."""
    from PIL import Image

    first: Any = None
    images = []
    for rgb in frames:
        img = Image.fromarray(rgb)
        if first is None:
            first = img.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
            images.append(first)
        else:
            images.append(img.quantize(palette=first, dither=Image.Dither.NONE))
    first.save(
        path, format="GIF", save_all=True, append_images=images[1:],
        duration=round(1000 / fps), loop=0,
    )  # fmt: skip


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: on the PATH, else the one of the ``imageio-ffmpeg`` package."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def _mp4_writer() -> Callable[[Path, Iterator[np.ndarray], float], None]:
    exe = find_ffmpeg()
    if exe is None:
        raise ConfigError(
            "--out", "", f"an .mp4 needs ffmpeg, found neither on the PATH nor from "
            f"imageio-ffmpeg: `{FFMPEG_HINT}`, or write a .gif",
        )  # fmt: skip

    def write(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
        proc: subprocess.Popen | None = None
        try:
            for rgb in frames:
                if proc is None:
                    h, w = rgb.shape[:2]
                    cmd = [
                        exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
                        "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-",
                        "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
                        "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", str(path),
                    ]  # fmt: skip
                    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
                assert proc.stdin is not None
                proc.stdin.write(np.ascontiguousarray(rgb).tobytes())
        finally:
            if proc is not None:
                err = proc.communicate()[1].decode(errors="replace")  # closes stdin, waits
                if proc.returncode != 0:
                    last = (err.strip().splitlines() or ["no message"])[-1]
                    raise OSError(f"ffmpeg failed: {last}")

    return write


# ----------------------------------------------------------------------------- drawing


def _frames(
    run: RunFolder, names: Sequence[str], times: np.ndarray, done: Callable[[int], None]
) -> Iterator[np.ndarray]:
    """RGB frames (H, W, 3) of the panels at ``times``, drawn one by one on one figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ftcarm.outputs import display

    arm = run.scenario.arm
    colors = display.controller_colors(names)
    marks = display.fault_marks(run.scenario.faults)
    data, points = {}, []
    for c in names:
        log = run.logs[c]
        lp = arm.link_points(log.q)  # (N, n + 2, 3): base, joints, tool
        points.append(lp.reshape(-1, 3))
        data[c] = (
            log.t,
            display.link_polyline(lp, arm.link_parents),  # parent -> child, a gap where it branches
            arm.tool_position(log.q),
            arm.tool_position(log.q_ref),
        )
        points.append(data[c][3])
    pts = np.concatenate(points)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 * 1.05, 1e-3)

    fig = Figure(figsize=(PANEL_INCHES * len(names), PANEL_INCHES), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.03, top=0.9, wspace=0.0)
    panels = []
    for k, c in enumerate(names):
        ax = fig.add_subplot(1, len(names), k + 1, projection="3d")
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1), zoom=0.95)
        for axis, label in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz", strict=True):
            axis.set_label_text(f"{label} (m)", fontsize=8)
            axis.labelpad = -6
            axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
        ax.tick_params(labelsize=7, pad=-2)
        ax.view_init(elev=25, azim=-60)
        _, _, _, ref = data[c]
        ax.plot(*ref.T, color=display.REFERENCE_COLOR, lw=0.8, ls="--", label="reference tool path")
        # The moving parts are drawn over a background drawn once (blitting).
        (path,) = ax.plot([], [], [], color=colors[c], lw=1.2, label="tool path", animated=True)
        (links,) = ax.plot(
            [], [], [], color="0.25", lw=3.0, marker="o", ms=5, mfc=colors[c], mec="0.1",
            solid_capstyle="round", animated=True,
        )  # fmt: skip
        (tool,) = ax.plot(
            [], [], [], ls="", marker="*", ms=10, color=colors[c], mec="0.1", animated=True
        )
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, 1.0), fontsize=7, frameon=False)
        title = fig.text(
            (k + 0.5) / len(names), 0.985, "", ha="center", va="top", fontsize=9, animated=True
        )
        panels.append((c, ax, (path, links, tool), title))
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    for i, tk in enumerate(times):
        canvas.restore_region(background)
        for c, ax, (path, links, tool), title in panels:
            t, lp, tp, ref = data[c]
            j = min(int(np.searchsorted(t, tk - 1e-9)), len(t) - 1)
            path.set_data_3d(*tp[: j + 1].T)
            links.set_data_3d(*lp[j].T)
            tool.set_data_3d(*tp[j : j + 1].T)
            err = float(np.linalg.norm(tp[j] - ref[j])) * 1e3
            faults = textwrap.fill(f"faults: {display.active_faults(marks, t[j])}", TITLE_WIDTH)
            title.set_text(
                f"{display.display_name(c)}   t = {t[j]:5.2f} s   tool error {err:5.1f} mm\n"
                f"{faults}"
            )
            for artist in (path, links, tool):
                ax.draw_artist(artist)
            fig.draw_artist(title)
        yield np.asarray(canvas.buffer_rgba())[..., :3].copy()
        done(i + 1)
