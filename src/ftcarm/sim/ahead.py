"""Compile ahead: the kernel modules of a run's controllers, on two cores.

``ftcarm run`` and ``ftcarm compare`` simulate their controllers one after the other,
and on a cold cache each controller law compiles a kernel module of its own (10–20 s
each; smc and smc_rbf share one). With more than one module to compile and more than
one core, :func:`compiled_ahead` starts one helper process that compiles the later
modules (last first) while the caller compiles the first by running it; before each
controller the caller calls ``ready(name)``, which returns at once if the module is
compiled or the caller may compile it itself, and otherwise waits for the helper.

The helper compiles by simulating two samples of the scenario under a controller of
the module (the types of every argument are those of the full run, so Numba caches
the same compiled code), writes nothing but the kernel cache (and its compile time,
:func:`ftcarm.codegen.compile_times.record_compile`), which the caller then loads, and is stopped
when the caller leaves the ``with`` block, Ctrl-C included. A module whose compiled
code is already cached is not handed to the helper, so a warm run starts none. Set
``FTCARM_COMPILE_AHEAD=0`` to compile in the caller only. Either way the caller says in
one line what is about to compile and about how long it takes
(:func:`ftcarm.codegen.compile_times.announce_compile`); the helper says nothing.

Numba compiles while holding the interpreter lock, so threads would not help; a process
does (multiprocessing's ``spawn``: a fresh interpreter, no fork of a process that may
have started threads). Two processes writing the same cache entry (the tree dynamics
module both import) write whole files and rename them, as Numba does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from multiprocessing import resource_tracker
from typing import Any

from ftcarm import codegen
from ftcarm.codegen import compile_times
from ftcarm.sim.simulator import kernel_groups

TODO, CALLER, HELPER, DONE = 0, 1, 2, 3  # each module's state, shared with the helper
POLL_S = 0.05  # how often ``ready`` looks at a module the helper is compiling


def enabled() -> bool:
    """Compile ahead unless ``FTCARM_COMPILE_AHEAD=0`` or there is one core."""
    return os.environ.get("FTCARM_COMPILE_AHEAD", "1") != "0" and (os.cpu_count() or 1) > 1


def modules(scenario: Any, controllers: list[str]) -> list[list[str]]:
    """The controllers grouped by the kernel module they run on, in first-use order."""
    return list(kernel_groups(scenario, controllers).values())


def _is_compiled(parts: Any) -> bool:
    """Whether the kernel module of ``parts`` is already compiled and cached (a module
    not yet generated is not generated to find out)."""
    return codegen.is_compiled(parts)


def _helper(scenario: Any, groups: list[list[str]], state: Any, lock: Any) -> None:
    """The helper process: compile the modules not yet taken, last first."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller stops it (and says why)
    sys.stderr = open(os.devnull, "w")  # the caller's notes are the ones the user sees
    from ftcarm import feedback
    from ftcarm.sim.simulator import simulate

    feedback.set_quiet(True)
    sim = scenario.simulation
    # two samples (faults after them never act: no file's, so not Scenario.replace)
    short = dataclasses.replace(
        scenario, simulation=dataclasses.replace(sim, duration=2 * sim.sample_time)
    )
    parent = os.getppid()
    for g in range(len(groups) - 1, 0, -1):
        if os.getppid() != parent:  # the caller is gone
            return
        with lock:
            if state[g] != TODO:
                continue
            state[g] = HELPER
        try:
            simulate(short, groups[g][0])
        except Exception:  # the caller then compiles it itself, and reports any error
            pass
        finally:
            state[g] = DONE


def _start_without_sigint(process: Any) -> None:
    """Start ``process`` with SIGINT blocked from its first instruction: a Ctrl-C while it
    starts (the caller and its helper share the terminal's process group) would otherwise
    print a KeyboardInterrupt traceback from the helper's start-up. The signal mask is
    inherited across fork and exec, and the caller's is restored at once, so a Ctrl-C
    meanwhile reaches the caller just after. CPython starts multiprocessing's resource
    tracker the same way, and unblocks SIGINT when it has: it is started first, so that it
    does not do so in the middle. The caller stops the helper (SIGTERM)."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        process.start()
        return
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def compiled_ahead(scenario: Any, controllers: list[str]) -> Iterator[Callable[[str], None]]:
    """``with compiled_ahead(sc, names) as ready:`` then ``ready(name)`` before simulating
    each controller (module docstring)."""
    by_parts = kernel_groups(scenario, controllers)
    groups = list(by_parts.values())
    todo = [g for g, parts in enumerate(by_parts) if not _is_compiled(parts)]
    helped = enabled() and len(todo) > 1
    if getattr(scenario, "engine", "builtin") == "builtin":  # MuJoCo runs compile no loop
        # the command's one line on compiling (its runs then say nothing more)
        cold = [(p, names) for g, (p, names) in enumerate(by_parts.items()) if g in todo]
        compile_times.announce_compile(cold, scenario.arm.name, 2 if helped else 1)
    if not helped:
        yield lambda name: None
        return
    ctx = multiprocessing.get_context("spawn")
    state = ctx.Array("i", [TODO if g in todo else DONE for g in range(len(groups))])
    lock = ctx.Lock()
    group_of = {name: g for g, names in enumerate(groups) for name in names}
    helper = ctx.Process(target=_helper, args=(scenario, groups, state, lock), daemon=True,
                         name="ftcarm-compile-ahead")  # fmt: skip
    _start_without_sigint(helper)

    def ready(name: str) -> None:
        g = group_of[name]
        with lock:
            if state[g] == TODO:
                state[g] = CALLER  # compiled here, by the run that follows
                return
        while state[g] == HELPER and helper.is_alive():
            time.sleep(POLL_S)

    try:
        yield ready
    finally:
        if helper.is_alive():
            helper.terminate()
        helper.join(timeout=1.0)
