"""Robustness sweeps: Monte Carlo over faults and parameters, locally or on a Dask cluster.

``load_sweep("paper-robustness" | path) -> SweepSpec`` reads and validates a
sweep spec (TOML, docs/sweeps.md); ``run_sweep(spec, out_dir) -> pyarrow.Table``
runs what ``out_dir`` does not hold yet and returns one row per
``(run, controller)``.

- A run is identified by ``(spec hash, run index)``. Its parameters come from
  :func:`run_parameters`: a random parameter is drawn from its own stream
  ``numpy.random.default_rng([seed, index, crc32(name)])``; grid parameters
  take combination ``index mod (grid size)`` of their Cartesian product. So a
  run's result depends neither on the worker count nor on the order in which
  runs finish, and growing ``runs`` keeps the runs already done.
- Work goes out in chunks of runs; a chunk runs every controller through
  :func:`ftcarm.sim.simulator.simulate_batch` (numba threads set to 1, so that
  workers x threads = cores) and comes back as a table that the calling
  process writes as one part file, atomically (temporary name, then
  ``os.replace``). Running again completes only the missing runs.
- The spec hash covers everything that changes a result (the base scenario
  as loaded, controllers, seed, parameters, the ftcarm version) and nothing
  that does not (``name``, ``description``, ``runs``, ``chunk``). Part files
  carry it in their names, ``manifest.json`` records it, and a folder that
  holds another hash's results is refused (``fresh=True`` discards them).

This module runs a sweep (the chunks, locally or on a cluster, and the folder they go
into); the rest lives in :mod:`ftcarm.analysis.sweep_spec` (the spec and its runs),
:mod:`ftcarm.analysis.sweep_load` (reading it), :mod:`ftcarm.analysis.sweep_runs` (a chunk of runs
into a table) and :mod:`ftcarm.analysis.sweep_store` (the results folder). The names of ``__all__``
are importable from here.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ftcarm import feedback, limits, outdir
from ftcarm.analysis.resolved import sweep_files
from ftcarm.analysis.sweep_load import list_sweeps, load_sweep
from ftcarm.analysis.sweep_report import write_summary
from ftcarm.analysis.sweep_runs import KERNEL_LOCK, columns, run_chunk
from ftcarm.analysis.sweep_spec import (
    Fixed,
    Grid,
    LogUniform,
    SweepSpec,
    Uniform,
    named_controllers,
    phase_edges,
    run_parameters,
    run_scenario,
    windows,
)
from ftcarm.analysis.sweep_store import Store, write_table
from ftcarm.errors import ConfigError, SimulationError
from ftcarm.feedback import Progress
from ftcarm.sim.simulator import DEFAULT_LANES, announce_kernels, simulate_batch
from ftcarm.sweep_folder import RESULTS

# --------------------------------------------------------------------------- execution


def chunks(runs: Sequence[int], size: int) -> list[list[int]]:
    """Consecutive groups of ``size`` runs (the last may be shorter)."""
    runs = list(runs)
    return [runs[i : i + size] for i in range(0, len(runs), size)]


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _chunk_size(spec: SweepSpec, n_missing: int, parallel: int) -> int:
    if spec.chunk:
        return spec.chunk
    # About four chunks per worker (load balance), at most 25 runs (progress, resume granularity).
    return max(1, min(25, math.ceil(n_missing / (4 * max(parallel, 1)))))


def _init_worker() -> None:  # pragma: no cover - runs in the worker processes
    """One numba thread per worker process; end the process when its parent is gone.

    A pool worker blocks on a queue whose write end it holds itself, so a parent
    killed with SIGKILL would leave it waiting forever: a watchdog thread ends it
    once it is re-parented (within a second, or when the chunk in hand returns).
    """
    import signal

    import numba

    # Ctrl-C reaches the whole process group; the parent alone handles it and ends the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    feedback.set_quiet(True)  # the parent says what compiles, once (_run_local)
    numba.set_num_threads(1)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="ftcarm-parent-watch", daemon=True).start()


Done = Callable[[list[int], Any], None]

REIMPORT_EXIT = 3
"""Exit status of a worker process whose start-up import of the calling script reached
:func:`run_sweep` (a script without ``if __name__ == "__main__":``): the parent, which
watches its workers, turns it into one :class:`ConfigError`."""

WATCH_S = 0.2
"""s: how often the calling process checks that its worker processes are alive."""


def _importing_main_in_child() -> bool:
    """Whether this process is a ``spawn`` child still importing its parent's main script
    as ``__mp_main__``: a :func:`run_sweep` reached then is the script's unguarded call,
    run again. The flag is the one :mod:`multiprocessing` itself checks to refuse starting
    processes in that state; were it gone, that refusal (a traceback in the child) and
    :func:`_check_workers` in the parent would still end the sweep at once."""
    import multiprocessing

    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


def _main_script() -> str:
    main = sys.modules.get("__main__")
    return str(getattr(main, "__file__", None) or "run_sweep")


def _check_workers(workers: Sequence[Any]) -> None:
    """Raise if one of the pool's first worker processes has ended: a pool worker does not
    end while there is work, and :class:`multiprocessing.pool.Pool` would replace it and
    wait for ever for the chunk it held (or, for a worker that could not start, start one
    after another)."""
    for p in workers:
        code = p.exitcode
        if code is None:
            continue
        if code == REIMPORT_EXIT:
            raise ConfigError(
                _main_script(), "",
                "run_sweep with workers > 1 starts worker processes that import this script "
                "again, and this script calls run_sweep when imported: put the call under "
                '`if __name__ == "__main__":` (docs/sweeps.md), or pass workers=1',
            )  # fmt: skip
        how = f"killed by signal {-code}" if code < 0 else f"exit status {code}"
        raise SimulationError(
            f"a sweep worker process ended ({how}; out of memory?) with a chunk of runs in "
            "hand; the finished parts are kept: the same command runs the rest"
        )


def _run_local(spec: SweepSpec, work: list[list[int]], workers: int, done: Done) -> None:
    """Run the chunks in this process (1 worker) or in a pool of ``workers`` processes,
    checking every :data:`WATCH_S` that none of them has died."""
    if workers == 1:
        import numba

        before = numba.get_num_threads()
        try:
            for runs in work:
                done(runs, run_chunk(spec, runs, threads=1))
        finally:
            numba.set_num_threads(before)
        return
    import multiprocessing

    # The workers compile quietly, at once: one line, for the modules of the first chunk.
    first = work[0]
    announce_kernels(run_scenario(spec, first[0]), list(named_controllers(spec)),
                     DEFAULT_LANES if len(first) > 1 else 1)  # fmt: skip
    # spawn, not fork: a forked child of a process whose OpenMP/TBB threads are running can hang.
    # A Pool, not a ProcessPoolExecutor: terminate() ends the workers at once on Ctrl-C.
    ctx = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    pool = ctx.Pool(processes=workers, initializer=_init_worker)
    try:
        started = [p for p in multiprocessing.active_children() if p not in before]
        tasks = pool.imap_unordered(_chunk_task, [(spec, runs) for runs in work])
        for _ in work:
            while (got := _next_result(tasks)) is None:
                _check_workers(started)
            done(*got)
        pool.close()
    except BaseException:
        pool.terminate()  # SIGTERM: a worker inside a compiled kernel ends too
        raise
    finally:
        pool.join()


def _next_result(tasks: Any) -> tuple[list[int], Any] | None:
    """The next finished chunk of ``tasks`` (a pool's ``imap_unordered``), or None if none
    finished within :data:`WATCH_S`."""
    import multiprocessing

    try:
        return tasks.next(timeout=WATCH_S)
    except multiprocessing.TimeoutError:
        return None


def _chunk_task(job: tuple[SweepSpec, list[int]]) -> tuple[list[int], Any]:
    spec, runs = job
    return runs, run_chunk(spec, runs, 1)


SCHEDULER_PATTERN = re.compile(r"(tcp|tls|ucx|ws|wss|inproc)://[^\s/:]+(:\d{1,5})?/?")


def check_scheduler(address: str) -> None:
    """A scheduler address must look like ``tcp://host:8786``: refused at once otherwise,
    instead of dask's connect timeout and its noise at exit."""
    if not SCHEDULER_PATTERN.fullmatch(address):
        raise ConfigError(
            "--scheduler", "", f"{address!r} is not a scheduler address such as tcp://host:8786"
        )


def _connect(scheduler: str) -> Any:
    """A dask.distributed client of ``scheduler``, or one line saying why not (before the
    results folder is touched)."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--scheduler", scheduler, "needs dask.distributed: pip install 'ftcarm[cluster]'"
        ) from None
    check_scheduler(scheduler)
    try:
        # The connect timeout is dask's (distributed.comm.timeouts.connect, 30 s by default).
        return Client(scheduler, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError("--scheduler", scheduler, f"cannot connect: {exc}") from None


def _run_dask(spec: SweepSpec, work: list[list[int]], client: Any, done: Done) -> None:
    """Run the chunks on an existing dask.distributed cluster; this process writes the parts."""
    from distributed import as_completed

    futures = []
    try:
        [spec_f] = client.scatter([spec], broadcast=True, hash=False)
        for runs in work:
            key = f"ftcarm-sweep-{spec.hash}-{runs[0]}-{runs[-1]}"
            futures.append(client.submit(run_chunk, spec_f, runs, 1, key=key, pure=False))
        runs_of = {f.key: runs for f, runs in zip(futures, work, strict=True)}
        for fut in as_completed(futures, loop=client.loop):
            done(runs_of[fut.key], fut.result())
            fut.release()
    finally:
        if futures:
            client.cancel(futures)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    fresh: bool = False,
    summary: bool = True,
) -> Any:
    """Run the runs ``0..runs-1`` of ``spec`` that ``out_dir`` lacks; return all as a table.

    ``workers``: processes on this machine (default: every core); ``scheduler``:
    the address of a dask.distributed scheduler (``tcp://host:8786``) to run on
    instead. ``progress``: a tqdm bar on stderr (shown only when stderr is a
    terminal). ``fresh``: discard the results of another spec in ``out_dir``
    instead of refusing. ``summary``: write summary.md and the box plots.
    Returns a :class:`pyarrow.Table`, one row per (run, controller), sorted;
    also written to ``out_dir/results.parquet``.

    In a script, call it under ``if __name__ == "__main__":``: with ``workers > 1`` the
    worker processes import the script again, and a worker whose import reaches this
    function ends at once while the caller's call raises :class:`ConfigError` saying so.
    """
    if _importing_main_in_child():  # the unguarded call of a script, in a starting worker
        raise SystemExit(REIMPORT_EXIT)  # quietly: the parent reports it (_check_workers)
    n_runs = spec.runs if runs is None else runs
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ConfigError("--runs", "", f"must be a whole number >= 1, got {n_runs!r}")
    limits.check_rows("--runs", "", n_runs, len(spec.controllers))
    if scheduler is not None and workers is not None:
        msg = "is for this machine; with --scheduler the cluster decides"
        raise ConfigError("--workers", "", msg)
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError("--workers", "", f"must be >= 1, got {workers!r}")
    cores = default_workers()
    if workers is not None and workers > cores:
        feedback.note(f"--workers {workers} is more than the {cores} cores here: using {cores}")
        workers = cores
    client = _connect(scheduler) if scheduler is not None else None
    try:
        return _sweep_into(spec, Path(out_dir), n_runs, workers or cores, client, scheduler,
                           progress, fresh, summary)  # fmt: skip
    finally:
        if client is not None:
            client.close()


def calibrated(spec: SweepSpec, progress: bool = False) -> SweepSpec:
    """``spec`` with the diagnosis thresholds of each controller, calibrated on the
    ``[draw]``'s fault-free calibration runs (:mod:`ftcarm.analysis.fault_draw`)."""
    from ftcarm.analysis.diagnosis import calibrate
    from ftcarm.analysis.fault_draw import CALIBRATION_OFFSET

    d = spec.draw
    cal = spec.replace(seed=spec.seed + CALIBRATION_OFFSET,
                       draw=dataclasses.replace(d, fault_free=1.0))  # fmt: skip
    scenarios = [run_scenario(cal, i) for i in range(d.calibration_runs)]
    if progress:
        feedback.note(f"sweep {spec.name!r}: calibrating the diagnosis on {len(scenarios)} "
                      f"fault-free runs at {d.false_alarms_per_hour:g} false alarm/h")  # fmt: skip
    thresholds = {}
    with KERNEL_LOCK:
        for c in spec.controllers:
            results = simulate_batch(scenarios, c)
            bad = [r for r in results if not r.success]
            if bad:
                raise ConfigError(spec.source, "draw", f"a fault-free calibration run of {c!r} "
                                  f"failed: {bad[0].message}")  # fmt: skip
            thresholds[c] = calibrate(results, spec.base.arm, d.false_alarms_per_hour)
    return spec.replace(thresholds=thresholds)


def _sweep_into(
    spec: SweepSpec, out_dir: Path, n_runs: int, parallel: int, client: Any,
    scheduler: str | None, progress: bool, fresh: bool, summary: bool,
) -> Any:  # fmt: skip
    """:func:`run_sweep` once its arguments are checked (and the cluster reached)."""
    store = Store(spec, out_dir)
    store.open(fresh)
    if spec.draw is not None and spec.draw.diagnose and spec.thresholds is None:
        spec = calibrated(spec, progress)
    try:
        for name, text in sweep_files(spec).items():  # the spec as run, re-runnable as is
            outdir.write_atomically(store.dir / name, text)
    except OSError as exc:
        raise outdir.os_error(store.dir, exc) from None
    have = store.done_runs()
    missing = [i for i in range(n_runs) if i not in have]
    work = chunks(missing, _chunk_size(spec, len(missing), parallel))
    if progress:
        where = f"on {scheduler}" if scheduler else f"{min(parallel, max(len(work), 1))} workers"
        already = f", {n_runs - len(missing)} already done" if have and missing else ""
        feedback.note(
            f"sweep {spec.name!r}: {n_runs} runs x {len(spec.controllers)} controllers "
            f"({', '.join(spec.controllers)}){already}; {len(missing)} to run, {where}, "
            f"into {store.dir}"
        )
    if progress and spec.grid_size > n_runs:
        feedback.note(
            f"the grids have {spec.grid_size} combinations and {n_runs} runs take only the "
            "first of them (raise runs to cover them all)"
        )
    if work:
        with Progress(n_runs, f"sweep {spec.name}", unit="run", enabled=progress) as bar:
            bar.set(n_runs - len(missing))

            def done(chunk_runs: list[int], table: Any) -> None:
                store.write_part(table, chunk_runs)
                bar.update(len(chunk_runs))

            if client is not None:
                _run_dask(spec, work, client, done)
            else:
                _run_local(spec, work, min(parallel, len(work)), done)
    table = store.read(n_runs)
    try:
        write_table(table, store.dir / RESULTS)
        if summary:
            write_summary(spec, table, store.dir)
    except OSError as exc:
        raise outdir.os_error(store.dir, exc) from None
    return table


__all__ = [
    "Fixed",
    "Grid",
    "LogUniform",
    "SweepSpec",
    "Uniform",
    "columns",
    "list_sweeps",
    "load_sweep",
    "phase_edges",
    "run_chunk",
    "run_parameters",
    "run_scenario",
    "run_sweep",
    "windows",
]
