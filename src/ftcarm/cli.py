"""The ``ftcarm`` command line.

Every command loads its input, does its work through the public API, and
prints. Bad input (:class:`~ftcarm.errors.ConfigError`) and failed runs
(:class:`~ftcarm.errors.SimulationError`) end with one line on stderr and exit
status 2, never a traceback; Ctrl-C at any moment, the start-up's imports included,
ends with ``ftcarm: interrupted`` and exit status 130. This module imports nothing
heavy at its top (nor does ``ftcarm/__init__.py``): the console script imports it
before :func:`main` can handle an interrupt, and ``ftcarm --help`` needs no NumPy.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from ftcarm import outdir
from ftcarm.errors import ConfigError, SimulationError
from ftcarm.interrupt import Sigint, is_interrupt

TYPE_CHECKING = False  # typing's own constant: the command's start-up does not import typing
if TYPE_CHECKING:
    from typing import Any

EXIT_BAD_INPUT = 2
EXIT_ALL_FAILED = 1  # a sweep whose every run failed
# `ftcarm run` with several controllers of which some did not complete (diverged): the
# others' results are written, each controller's status is in summary.json and the tables
EXIT_RUN_FAILED = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: stdout was closed early (`ftcarm run | head -1`)


def _arm_show(args: argparse.Namespace) -> int:
    """An arm: its facts, a joint table with limits, then its file (the format it was read
    from)."""
    import numpy as np

    from ftcarm.model.loader import load_arm

    model = load_arm(args.name)
    print(f"# arm {model.name!r} from {model.source}")
    print(f"# {model.description}")
    print(f"# joints: {model.n}   total mass: {model.total_mass:.4g} kg")
    q0 = np.zeros(model.n)
    print(f"# tool at q = 0: {np.round(model.tool_position(q0), 6).tolist()} m")
    print(f"# M(0) diagonal: {np.round(np.diag(model.mass_matrix(q0)), 6).tolist()} kg·m²")
    print(f"# G(0): {np.round(model.gravity(q0), 6).tolist()} N·m")
    lim = model.limits()
    print("#  i  joint                 lower (rad)  upper (rad)  velocity (rad/s)  effort (N·m)")
    for i, name in enumerate(model.names):
        row = [lim[k][i] for k in ("lower", "upper", "velocity", "effort")]
        print(f"# {i + 1:2d}  {name:20s}" + "".join(f"  {x:11.4g}" for x in row))
    print()
    print(model.to_toml(), end="")
    return 0


def _arm_list(args: argparse.Namespace) -> int:
    from ftcarm.model.catalog import builtin_description, builtin_names
    from ftcarm.model.loader import builtin_arm_model

    for name in builtin_names():
        n = builtin_arm_model(name).n
        print(f"{name:8s} {n} joints  {builtin_description(name)}")
    return 0


def _components(args: argparse.Namespace) -> int:
    from ftcarm import components

    kind = args.command  # "controller" or "fault"
    if args.sub_command == "list":
        print("\n".join(components.listing(kind)))
        return 0
    try:
        print("\n".join(components.describe(kind, args.name)))
    except KeyError as exc:
        raise ConfigError(f"ftcarm {kind} show", args.name, exc.args[0]) from None
    return 0


def _simulate_each(sc: Any, controllers: dict[str, Any]) -> dict[str, Any]:
    """Each of ``controllers`` (result name -> a controller's name or one of your own) on
    ``sc``, with progress; the scenario's own kernels compiled ahead
    (:func:`ftcarm.sim.ahead.compiled_ahead`) while the first runs."""
    from ftcarm.sim.ahead import compiled_ahead
    from ftcarm.sim.simulator import simulate

    named = [c for c in controllers.values() if isinstance(c, str) and c in sc.controllers]
    results = {}
    with compiled_ahead(sc, named) as ready:
        for name, ctrl in controllers.items():
            if isinstance(ctrl, str) and ctrl in sc.controllers:
                ready(ctrl)
            results[name] = simulate(sc, ctrl, progress=True)
    return results


def _names(value: str | None) -> list[str] | None:
    """A ``--controllers a,b,...`` value as a list of names (None if not given)."""
    return None if value is None else [c.strip() for c in value.split(",") if c.strip()]


DIAGNOSIS_FALSE_ALARMS_PER_HOUR = 1.0  # ftcarm run's target rate (docs/diagnosis.md)


def _run(args: argparse.Namespace) -> int:
    from ftcarm.analysis.budget import note_infeasible
    from ftcarm.analysis.diagnosis import diagnose_run
    from ftcarm.config.scenario import load_scenario
    from ftcarm.outputs import report, webreport
    from ftcarm.sim.controller import is_own, own_or_named

    sc = load_scenario(args.scenario)
    note_infeasible(sc)  # a reference past the torque limits: said before the runs
    controllers: dict[str, Any] = {name: name for name in (*sc.controllers, *sc.own_controllers)}
    if args.controllers is not None:
        names = _names(args.controllers)
        if not names:
            raise ConfigError(
                "--controllers", "", f"names no controller ({', '.join(sc.controllers)})"
            )
        known = [*sc.controllers, *sc.own_controllers]
        unknown = [c for c in names if c not in known and not is_own(c)]
        if unknown:
            raise ConfigError(
                "--controllers",
                unknown[0],
                f"not in scenario {sc.name!r} ({', '.join(known)}), nor a "
                "module:attribute of your own",
            )
        controllers = own_or_named(sc, names)
    names = list(controllers)
    out = Path(args.out) if args.out else Path("results") / sc.name
    with outdir.claim(out):  # no other command writes into out meanwhile
        files = _resolved_files(sc)
        extra = [webreport.REPORT] if args.report else []
        report.check_out(out, names, not args.no_figures, [*files, *extra])  # before the work
        _say(f"# scenario {sc.name!r} ({sc.source}): {sc.description}")
        results = _simulate_each(sc, controllers)
        failed = [name for name, res in results.items() if not res.success]
        if len(failed) == len(names):  # nothing worth writing: the last results stay as they were
            messages = "; ".join(results[name].message for name in failed)
            raise SimulationError(f"{sc.source}: {messages}; nothing written")
        finished = {name: res for name, res in results.items() if res.success}
        diagnoses = diagnose_run(sc, finished, DIAGNOSIS_FALSE_ALARMS_PER_HOUR,
                                 controllers=controllers)  # fmt: skip
        diagnoses.update({name: "no diagnosis: the run did not complete" for name in failed})
        diagnoses = {name: diagnoses[name] for name in names}

        figures = None
        if not args.no_figures:
            from ftcarm.outputs.plots import paper_figures

            def figures(tmp: Path) -> list[Path]:
                return paper_figures(results, tmp, faults=sc.faults, diagnoses=diagnoses,
                                     progress=True)  # fmt: skip

        report.write_results(out, sc, results, figures, files, diagnoses=diagnoses)
        written = report.output_names(names, False, files)
        _say(
            f"# RMSE per joint over t = 0 .. {sc.simulation.duration:g} s, eq. (31)",
            report.table2(results, with_paper=sc.name == "paper"),
            "",
            "# RMSE (deg) per phase",
            report.phase_table(results),
            "",
            f"# Fault diagnosis (docs/diagnosis.md): first detection and re-armed stage; "
            f"thresholds from a fault-free run, {DIAGNOSIS_FALSE_ALARMS_PER_HOUR:g} false alarm/h",
            report.diagnosis_table(diagnoses),
            "",
            f"# wrote {out}/ ({', '.join(written)}"
            f"{', fig4..fig8, diagnosis.png' if figures else ''})",
        )
        if args.report:
            _say(_write_report(out))
        if failed:  # the others' results are written; the status says that not all completed
            for name in failed:
                message = results[name].message.removeprefix(f"{name}: ")
                print(f"ftcarm: error: {sc.source}: controllers.{name}: {message}; its log up "
                      f"to there is in {out}/{name}.csv, the others completed",
                      file=sys.stderr)  # fmt: skip
            return EXIT_RUN_FAILED
        return 0


def _compare(args: argparse.Namespace) -> int:
    from ftcarm.analysis import compare
    from ftcarm.analysis.budget import note_infeasible
    from ftcarm.config.scenario import load_scenario
    from ftcarm.outputs import report
    from ftcarm.sim.controller import is_own, own_or_named

    asked = _names(args.controllers)
    if asked == []:
        raise ConfigError("--controllers", "", "names no controller")
    named = None if asked is None else [c for c in asked if not is_own(c)]
    if named == []:  # only controllers of your own: the scenario as its file has it
        sc = load_scenario(args.scenario)
    else:
        sc = compare.comparison_scenario(args.scenario, named)
    note_infeasible(sc)
    every = [*sc.controllers, *sc.own_controllers]
    controllers = own_or_named(sc, asked if asked is not None else every)
    names = list(controllers)
    out = Path(args.out) if args.out else Path("results") / f"compare-{sc.name}"
    with outdir.claim(out):  # no other command writes into out meanwhile
        files = _resolved_files(sc)
        report.check_out(out, names, not args.no_figures, [*files, *compare.FILES],
                         compare.FIGURES)  # fmt: skip
        _say(f"# scenario {sc.name!r} ({sc.source}): {len(names)} controllers, "
             "the same plant, reference and faults")  # fmt: skip
        results = _simulate_each(sc, controllers)
        data, texts = compare.files(sc, results)
        files.update(texts)
        figures = None
        if not args.no_figures:

            def figures(tmp: Path) -> list[Path]:
                return compare.write_figures(sc, results, data, tmp)

        report.write_results(out, sc, results, figures, files, figure_names=compare.FIGURES)
        written = report.output_names(names, not args.no_figures, files, compare.FIGURES)
        _say(texts["comparison.md"].split("## RMSE per joint")[0].rstrip(),
             "", f"# wrote {out}/ ({', '.join(written)})")  # fmt: skip
        return 0


def _tune(args: argparse.Namespace) -> int:
    from ftcarm.analysis import tune
    from ftcarm.analysis.compare import comparison_scenario

    weights = tune.parse_objective(args.objective)
    sc = comparison_scenario(args.scenario, [args.controller], flag="--controller")
    spec = args.sweep
    if spec is None and sc.name == "paper":
        spec = "paper-robustness"
    elif spec == "none":
        spec = None
    out = Path(args.out) if args.out else Path("results") / f"tune-{sc.name}-{args.controller}"
    res = tune.tune(sc, args.controller, out, trials=args.trials, draws=args.draws, spec=spec,
                    weights=weights, seed=args.seed, fresh=args.fresh,
                    progress=not args.quiet)  # fmt: skip
    scales = ", ".join(f"{k} x{v:.3g}" for k, v in res.best_scales.items())
    _say(
        f"# tuned {args.controller} on {sc.name!r}: {res.trials} trials, objective "
        f"{res.default_cost:.5g} untuned -> {res.best_cost:.5g} ({scales})",
        (out / "tuned.toml").read_text().rstrip(),
        f"# wrote {out}/ ({', '.join(tune.OUTPUTS)})",
    )
    return 0


def _write_report(folder: str | Path) -> str:
    """Write folder/report.html (ftcarm.outputs.webreport); the line that says where and how big."""
    from ftcarm.outputs.webreport import write_report

    path = write_report(folder, progress=True)
    return f"# wrote {path} ({path.stat().st_size / 1e6:.1f} MB)"


def _report(args: argparse.Namespace) -> int:
    _say(_write_report(args.folder))
    return 0


_stdout_closed = False


def _say(*lines: str) -> None:
    """Print to stdout; a closed stdout (`ftcarm run | head -1`) does not stop the work:
    the rest goes to /dev/null and the command ends with exit status 141."""
    global _stdout_closed
    if _stdout_closed:
        return
    try:
        print(*lines, sep="\n", flush=True)
    except BrokenPipeError:
        _stdout_closed = True
        _silence_stdout()


def _silence_stdout() -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def _resolved_files(sc: object) -> dict[str, str]:
    """The scenario as resolved TOML files, to be saved beside the results."""
    from ftcarm.analysis.resolved import scenario_files

    return scenario_files(sc)  # type: ignore[arg-type]


def _animate(args: argparse.Namespace) -> int:
    from ftcarm.outputs.animate import animate

    a = animate(
        args.dir, args.controller, args.out, fps=args.fps, speed=args.speed,
        progress=not args.quiet,
    )  # fmt: skip
    _say(
        f"# wrote {a.path} ({a.frames} frames, {a.duration:.1f} s at {a.fps:g} fps, "
        f"{a.size / 1e6:.2f} MB)"
    )
    return 0


def _scenario_list(args: argparse.Namespace) -> int:
    from ftcarm.config.scenario import list_scenarios, load_scenario

    for name in list_scenarios():
        print(f"{name:20s} {load_scenario(name).description}")
    return 0


def _scenario_show(args: argparse.Namespace) -> int:
    from ftcarm.analysis.budget import torque_budget
    from ftcarm.analysis.resolved import derived_gains_text
    from ftcarm.config.scenario import load_scenario, scenario_text

    sc = load_scenario(args.name)  # validate before printing
    print(scenario_text(args.name), end="")
    print(derived_gains_text(sc), end="")
    print(torque_budget(sc).comment(), end="")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from ftcarm.analysis.sweep import load_sweep, run_sweep
    from ftcarm.analysis.sweep_report import terminal_summary

    spec = load_sweep(args.spec, _names(args.controllers))
    out = Path(args.out) if args.out else Path("results") / "sweeps" / spec.name
    table = run_sweep(
        spec, out, runs=args.runs, workers=args.workers, scheduler=args.scheduler,
        fresh=args.fresh, progress=not args.quiet,
    )  # fmt: skip
    print(terminal_summary(spec, table, out))
    if args.report:
        _say(_write_report(out))
    statuses = table["status"].to_pylist()
    if statuses and all(s != "ok" for s in statuses):
        print(
            f"ftcarm: error: every run of sweep {spec.name!r} failed "
            f"({statuses.count('diverged')} diverged, {statuses.count('non-finite state')} "
            f"non-finite); see {out}/summary.md",
            file=sys.stderr,
        )
        return EXIT_ALL_FAILED
    return 0


def _cache(args: argparse.Namespace) -> int:
    from ftcarm import codegen

    if args.cache_command == "clear":
        removed = codegen.clear_cache()
        print(f"# removed {removed} files from {codegen.kernels_dir()}")
        return 0
    folder, modules, size = codegen.cache_summary()
    print(f"# generated kernels: {folder} (FTCARM_CACHE_DIR sets the parent)")
    print(f"# {modules} generated modules, {size / 1e6:.1f} MB with their compiled caches")
    for name, record in codegen.cache.listing():
        print(f"{name}  {codegen.cache.describe(record)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftcarm", description="Fault-tolerant control of robot manipulators."
    )
    from ftcarm import __version__

    parser.add_argument("--version", action="version", version=f"ftcarm {__version__}")
    parser.add_argument(
        "-q", "--quiet", action="store_true",
        help="no progress or notes on stderr (errors are still printed)",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)

    arm = sub.add_parser("arm", help="inspect arm descriptions").add_subparsers(
        dest="arm_command", required=True
    )
    p = arm.add_parser("show", help="print an arm's data and derived facts")
    p.add_argument("name", nargs="?", default="paper", help="built-in name or TOML path")
    p.set_defaults(func=_arm_show)
    p = arm.add_parser("list", help="list the built-in arms")
    p.set_defaults(func=_arm_list)

    quiet = argparse.ArgumentParser(add_help=False)
    quiet.add_argument(
        "-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
        help="no progress or notes on stderr (errors are still printed)",
    )  # fmt: skip
    p = sub.add_parser(
        "run", parents=[quiet], help="simulate a scenario: tables, summary.json, CSVs, figures"
    )
    p.add_argument("scenario", nargs="?", default="paper", help="built-in name or TOML path")
    p.add_argument("--out", help="results folder (default results/<scenario>/)")
    p.add_argument(
        "--controllers",
        help="comma-separated subset of the scenario's controllers, and controllers of your "
        "own as module:attribute (docs/controllers.md)",
    )  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--report", action="store_true", help="also write report.html (docs/report.md)")
    p.set_defaults(func=_run)

    p = sub.add_parser(
        "compare", parents=[quiet], help="every controller on one scenario, side by side",
        description="Run controllers on one scenario under the same faults and write "
        "comparison.md, comparison.json and overlay figures (docs/comparison.md).",
    )  # fmt: skip
    p.add_argument("scenario", nargs="?", default="paper", help="built-in name or TOML path")
    p.add_argument(
        "--controllers",
        help="comma-separated: the scenario's own controllers or registered ones "
        "(`ftcarm controller list`), or your own as module:attribute; default: every "
        "registered controller",
    )  # fmt: skip
    p.add_argument("--out", help="results folder (default results/compare-<scenario>/)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_compare)

    p = sub.add_parser(
        "tune", parents=[quiet], help="tune a controller's gains with Optuna",
        description="Tune one controller's gains (one multiplier per gain field) with Optuna "
        "against a stated objective over fault draws independent of the evaluation sweep's "
        "(docs/comparison.md). Resumable: the study lives in the output folder.",
    )  # fmt: skip
    p.add_argument("scenario", nargs="?", default="paper", help="built-in name or TOML path")
    p.add_argument("--controller", required=True, help="the scenario's or a registered one")
    p.add_argument("--trials", type=int, default=40, help="trials in all (default 40)")
    p.add_argument("--draws", type=int, default=8, help="fault draws per trial (default 8)")
    p.add_argument(
        "--sweep",
        help="sweep spec whose distributions give the draws (default paper-robustness for "
        "the paper scenario; 'none': the scenario itself)",
    )  # fmt: skip
    p.add_argument(
        "--objective",
        help="weights by metric, e.g. rmse_deg=1,tv_rate=1e-4 (the default); docs/metrics.md",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--out", help="folder (default results/tune-<scenario>-<controller>/)")
    p.add_argument("--fresh", action="store_true", help="discard a study of other settings")
    p.set_defaults(func=_tune)

    p = sub.add_parser(
        "animate", parents=[quiet], help="the arm in 3D over a run, as a GIF or MP4",
        description="Animate a results folder of `ftcarm run`: the arm in 3D per controller, "
        "side by side, with the tool path and the reference tool path (docs/animate.md).",
    )  # fmt: skip
    p.add_argument("dir", help="results folder written by `ftcarm run`")
    p.add_argument("--controller", help="draw only this controller (default: all, side by side)")
    p.add_argument("--out", help="FILE.gif or FILE.mp4 (default DIR/arm.gif; .mp4 needs ffmpeg)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    p.add_argument(
        "--speed", type=float, default=2.0,
        help="simulated seconds per second of animation (default 2: 30 s play in about 15 s)",
    )  # fmt: skip
    p.set_defaults(func=_animate)

    for kind, what in (("controller", "controllers"), ("fault", "fault kinds")):
        comp = sub.add_parser(kind, help=f"list the {what} or show one's parameters")
        comp_sub = comp.add_subparsers(dest="sub_command", required=True)
        p = comp_sub.add_parser("list", help=f"every {kind}, with its equations' source")
        p.set_defaults(func=_components)
        p = comp_sub.add_parser("show", help=f"a {kind}'s parameters: TOML key, default, unit")
        p.add_argument("name")
        p.set_defaults(func=_components)

    sc = sub.add_parser("scenario", help="list or print scenarios").add_subparsers(
        dest="scenario_command", required=True
    )
    p = sc.add_parser("list", help="list the built-in scenarios")
    p.set_defaults(func=_scenario_list)
    p = sc.add_parser("show", help="print a scenario as TOML, ready to copy and edit")
    p.add_argument("name", help="built-in name or TOML path")
    p.set_defaults(func=_scenario_show)

    p = sub.add_parser(
        "sweep", parents=[quiet], help="Monte Carlo robustness sweep (docs/sweeps.md)"
    )
    p.add_argument("spec", help="built-in sweep name (paper-robustness) or TOML path")
    p.add_argument("--runs", type=int, help="number of runs (default: the spec's runs)")
    p.add_argument(
        "--controllers",
        help="comma-separated, replacing the spec's list (the first is the baseline): the "
        "scenario's controllers or registered ones, e.g. smc,smc_bl,sta",
    )  # fmt: skip
    p.add_argument("--out", help="results folder (default results/sweeps/<name>/)")
    p.add_argument("--workers", type=int, help="local worker processes (default: every core)")
    p.add_argument("--scheduler", help="run on a dask.distributed cluster: tcp://host:8786")
    p.add_argument("--fresh", action="store_true", help="discard results of an edited spec")
    p.add_argument("--report", action="store_true", help="also write report.html (docs/report.md)")
    p.set_defaults(func=_sweep)

    p = sub.add_parser(
        "report", help="write DIR/report.html: one interactive HTML file (docs/report.md)"
    )
    p.add_argument(
        "folder", metavar="DIR", help="a results folder of `ftcarm run` or `ftcarm sweep`"
    )
    p.set_defaults(func=_report)

    cache = sub.add_parser(
        "cache", help="the generated, compiled kernels (docs/arm.md)"
    ).add_subparsers(dest="cache_command", required=True)
    p = cache.add_parser(
        "info", help="where they are, how much space they take, what each was generated for"
    )
    p.set_defaults(func=_cache)
    p = cache.add_parser("clear", help="delete them (the next run generates them again)")
    p.set_defaults(func=_cache)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The ``ftcarm`` command: parse ``argv`` (default ``sys.argv[1:]``), run, return the
    exit status. A Ctrl-C at any moment inside, the imports of the command included,
    ends as ``ftcarm: interrupted`` and 130, never a traceback
    (:class:`ftcarm.interrupt.Sigint`)."""
    try:
        with Sigint():
            return _main(argv)
    except (KeyboardInterrupt, RuntimeError) as exc:  # a RuntimeError: is_interrupt
        if not is_interrupt(exc):
            raise
        return _interrupted()


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from ftcarm import feedback

    global _stdout_closed
    _stdout_closed = False
    quiet_before = feedback.quiet()
    feedback.set_quiet(args.quiet)
    try:
        with feedback.command():  # a command says some things once (the compile line)
            return _dispatch(args)
    finally:  # main() may be called again in the same process (tests, notebooks)
        feedback.set_quiet(quiet_before)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command; every error a user can cause ends as one line and an exit status."""
    try:
        status = int(args.func(args) or 0)
        # Flush here, not at interpreter exit: a reader that went away (`| head -1`) must be
        # a BrokenPipeError inside this handler, whether stdout is buffered or not.
        sys.stdout.flush()
        return EXIT_BROKEN_PIPE if _stdout_closed and status == 0 else status
    except (ConfigError, SimulationError) as exc:
        print(f"ftcarm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # The reader went away: say nothing more, and keep Python from complaining when it
        # flushes stdout at exit.
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        return _interrupted()
    except OSError as exc:  # the environment, not ftcarm: still one line, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"ftcarm: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _interrupted() -> int:
    """Ctrl-C: one line, exit status 130."""
    print("ftcarm: interrupted", file=sys.stderr, flush=True)
    if _kernel_still_running():  # a kernel still compiling: do not wait for it at exit
        sys.stdout.flush()
        os._exit(EXIT_INTERRUPTED)
    return EXIT_INTERRUPTED


def _kernel_still_running() -> bool:
    """Whether a compiled kernel's thread still runs. Without the simulator imported
    there is none, and it is not imported here: Ctrl-C may have stopped its import."""
    simulator = sys.modules.get("ftcarm.sim.simulator")
    if simulator is None or not hasattr(simulator, "KERNEL_THREAD"):
        return False
    name = simulator.KERNEL_THREAD
    return any(t.name == name and t.is_alive() for t in threading.enumerate())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
