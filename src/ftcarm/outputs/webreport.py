"""One self-contained, interactive HTML report of a results folder: ``report.html``.

``write_report(folder)`` (``ftcarm report DIR``, or ``--report`` on ``ftcarm run``
and ``ftcarm sweep``) reads what a run or a sweep wrote and writes one HTML file
that needs nothing else at view time: plotly.js is embedded once, every number is
embedded, and nothing is fetched from the network (docs/report.md).

- A run's folder: the scenario (name, description, source, ``scenario.toml``),
  Table 2 and the per-phase table from ``summary.json``; time plots of θ against
  θd, the error, τ, d_t and D̂ (one row per quantity, one column per joint, one
  linked time axis, each fault's onset and end marked on the joints it acts on); the
  tool's path x, y, z against x_d; and the arm in 3D (any arm: its links parent ->
  child, so a branching tree too), animated over time (slider, play), the time and
  the faults active then in its title. Hovering or clicking a time in any time plot
  moves the 3D view to that time. Faults are described by
  :class:`ftcarm.outputs.display.FaultMark`, as in the figures and the animation.
- A sweep's folder: the status counts, box plots of RMSE per joint and
  controller (overall and per phase), and parameter-against-RMSE scatter plots.

Why Plotly: a maintained library (plotly.py and plotly.js, MIT) whose figures
zoom, pan and hover in the browser with no server, whose 3D scenes and animation
frames are built in, and whose whole JavaScript bundle can be inlined in one
file, so a report is one file to mail or archive. Its Python side turns NumPy
arrays into compact base64 typed arrays. The price is the bundle, about 4.8 MB,
once per report; the data are kept small beside it (at most
:data:`MAX_POINTS` points per trace, :data:`MAX_FRAMES` animation frames).

The report is an ftcarm output: in a run's folder it is written through
:mod:`ftcarm.outdir` and listed in ``manifest.json``; in a sweep's folder it is
one of the names the sweep owns (:meth:`ftcarm.analysis.sweep_store.Store.outputs`), written
beside its place and renamed in. Plotly is imported only when a report is built.

The run's report is built in :mod:`ftcarm.outputs.webreport_run`, the sweep's in
:mod:`ftcarm.outputs.webreport_sweep`, both from the pieces and the page of
:mod:`ftcarm.outputs.webreport_page`.
"""

from __future__ import annotations

from pathlib import Path

from ftcarm import outdir
from ftcarm.errors import ConfigError
from ftcarm.feedback import Progress
from ftcarm.outputs.webreport_run import MAX_FRAMES, MAX_POINTS, RUN_PLOTS, run_report_html
from ftcarm.outputs.webreport_sweep import SWEEP_PLOTS, sweep_report_html

REPORT = "report.html"


def write_report(folder: str | Path, progress: bool = False) -> Path:
    """Write ``folder/report.html`` for a run's or a sweep's results folder; return its path.

    Any other folder is a ConfigError (one line in the CLI). ``progress``: a bar (or a line
    every 10 s) on stderr, one step per plot (:class:`ftcarm.feedback.Progress`; silent under
    ``--quiet``)."""
    folder = Path(folder)
    manifest = outdir.read_manifest(folder) if folder.is_dir() else None
    kind = outdir.manifest_kind(manifest)
    if kind == "run":
        return _write_run(folder, progress)
    if kind == "sweep":
        return _write_sweep(folder, progress)
    if not folder.exists():
        raise ConfigError(folder, "", "does not exist")
    if kind is not None:  # another command's folder (ftcarm tune): no report of its own
        raise ConfigError(
            folder, "", f"is a results folder of `ftcarm {kind}`, which has no report; a report "
            "is written for the folders of `ftcarm run`, `ftcarm compare` and `ftcarm sweep`",
        )  # fmt: skip
    raise ConfigError(
        folder, "", "is not a results folder of `ftcarm run` or `ftcarm sweep` (no ftcarm manifest)"
    )


def _write_run(folder: Path, progress: bool) -> Path:
    from ftcarm.outputs.report import read_results

    run = read_results(folder)
    with Progress(RUN_PLOTS, "report", unit="plot", enabled=progress) as bar:
        text = run_report_html(run, bar.update)
    outdir.write_run_files(
        folder, [REPORT], lambda staging: (staging / REPORT).write_text(text, encoding="utf-8")
    )
    return folder / REPORT


def _write_sweep(folder: Path, progress: bool) -> Path:
    with Progress(SWEEP_PLOTS, "report", unit="plot", enabled=progress) as bar:
        text = sweep_report_html(folder, bar.update)
    path = folder / REPORT
    try:
        outdir.write_atomically(path, text)
    except OSError as exc:
        raise outdir.os_error(folder, exc) from None
    return path


__all__ = [
    "MAX_FRAMES",
    "MAX_POINTS",
    "REPORT",
    "run_report_html",
    "sweep_report_html",
    "write_report",
]
