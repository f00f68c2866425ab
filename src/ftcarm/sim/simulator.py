"""Simulation of one scenario (or a batch) under one controller.

``simulate(scenario, controller="smc_rbf") -> SimResult``. The loop itself is
compiled (:func:`ftcarm.codegen.template.run_chunk`); this module turns the scenario into
arrays before it and wraps the logs after it. Time is on axis 0 of every log.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, components
from ftcarm.codegen import compile_times, integrators
from ftcarm.components import faults
from ftcarm.feedback import Progress
from ftcarm.model.kernel_data import (
    Outputs,
    PlantModel,
    stack_arms,
)
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import PythonController, is_own, load_own
from ftcarm.sim.result import SimResult
from ftcarm.sim.run_inputs import (
    RunInputs,
    output_buffers,
    plant_arms,
    references,
    result_of,
    run_inputs,
    stack_models,
)
from ftcarm.sim.sampled_loop import PlantFailure
from ftcarm.sim.stepping import simulate_own

Array = NDArray[np.float64]

KERNEL_THREAD = "ftcarm-kernel"


LOGS = ("q", "dq", "tau", "d", "d_hat", "s")
DEFAULT_LANES = 32  # runs per SIMD group in simulate_batch (docs/performance.md)


INLINE_SECONDS = 0.2
"""Runs estimated shorter than this (:meth:`ftcarm.limits.RunSize.seconds`, a pessimistic
model) are called in the calling thread: starting a thread costs ~0.6 ms (2 % of a paper
run), and Ctrl-C then takes effect when the run returns, well within a second."""


def run_kernel(
    kernel: Any,
    args: tuple,
    runs: int,
    extra: tuple = (),
    on_done: Callable[[int], Any] | None = None,
    inline: bool = False,
) -> Any:
    """``kernel(*args, stop, done, *extra)`` in a thread of its own, so that Ctrl-C works.

    A compiled kernel holds the interpreter until it returns, so a
    KeyboardInterrupt could not be raised before. The kernels are ``nogil``:
    this thread waits for it in short slices, passes the samples finished so
    far (``done``: one count per run, ``runs`` of them) to ``on_done``, and on
    KeyboardInterrupt sets ``stop``, which ends the kernel at its next sample,
    and re-raises. A kernel still compiling then is left to finish in its
    daemon thread (the CLI then exits without waiting for it). ``inline``:
    call it in this thread instead (a short run, :data:`INLINE_SECONDS`).
    """
    stop = np.zeros(1, dtype=np.int64)
    done = np.zeros(runs, dtype=np.int64)
    if inline:
        out = kernel(*args, stop, done, *extra)
        if on_done is not None:
            on_done(int(done.sum()))
        return out
    box: dict[str, Any] = {}
    threads = numba.get_num_threads()  # thread-local in Numba: carried into the new thread

    def target() -> None:
        try:
            numba.set_num_threads(threads)
            box["out"] = kernel(*args, stop, done, *extra)
        except BaseException as exc:  # handed to the waiting thread
            box["exc"] = exc

    worker = threading.Thread(target=target, name=KERNEL_THREAD, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.05)
            if on_done is not None:
                on_done(int(done.sum()))
    except BaseException:
        stop[0] = 1
        worker.join(1.0)
        raise
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def simulate(
    scenario: Any, controller: str | PythonController = "smc_rbf", progress: bool = False
) -> SimResult:
    """Run ``scenario`` (a :class:`~ftcarm.config.scenario.Scenario`) under one of its
    controllers (by name), or under a controller of your own: an object with
    ``step(t, q, dq, ref, state) -> (tau, state)``
    (:class:`ftcarm.sim.controller.PythonController`), called each sample between two
    compiled steps of the plant (:func:`ftcarm.sim.stepping.simulate_own`).

    ``progress``: show progress on stderr (:mod:`ftcarm.feedback`). Ctrl-C stops
    the compiled run within a sample and raises KeyboardInterrupt. A scenario with
    ``[plant] engine = "mujoco"`` runs on MuJoCo (:func:`ftcarm.sim.mujoco_plant.simulate_mujoco`).
    """
    if getattr(scenario, "engine", "builtin") == "mujoco":
        from ftcarm.sim.mujoco_plant import simulate_mujoco

        return simulate_mujoco(scenario, controller, progress=progress)
    if isinstance(controller, str) and controller in getattr(scenario, "own_controllers", {}):
        path = scenario.own_controllers[controller]  # [controllers.NAME] object = "mod:attr"
        obj = load_own(path, scenario, f"{scenario.source}: controllers.{controller}.object")[1]
        return simulate_own(scenario, obj, progress=progress, label=controller)
    if isinstance(controller, str) and is_own(controller):  # module:attribute
        controller = load_own(controller, scenario, "controller")[1]
    if not isinstance(controller, str):
        return simulate_own(scenario, controller, progress=progress)
    return _run([run_inputs(scenario, controller)], [scenario], controller, 0, progress,
                f"{scenario.name} {controller}")[0]  # fmt: skip


def simulate_batch(
    scenarios: Any, controller: str = "smc_rbf", lanes: int = DEFAULT_LANES, progress: bool = False
) -> list[SimResult]:
    """Run many scenarios under one controller name in one compiled, parallel call.

    The scenarios may differ in any parameter (faults, friction, gains, Ts,
    mass scale); runs are grouped by what must match inside one kernel call
    (arm structure, controller and fault kinds, array sizes, integrator; with lanes
    also Ts, duration and substeps). With ``lanes > 0`` each group runs ``lanes``
    scenarios in lockstep, one per SIMD lane; ``lanes=0`` runs them one by one, in
    parallel over the cores. Either way the same template (:mod:`ftcarm.codegen.template`) runs,
    the results come back in input order and equal :func:`simulate`'s, bit for bit.
    ``progress`` and Ctrl-C: as in :func:`simulate`.
    """
    if lanes < 0:
        raise ValueError(f"lanes must be >= 0, got {lanes}")
    scenarios = list(scenarios)
    # a controller of your own: made for each scenario, stepped one by one
    own = is_own(controller) or any(controller in getattr(sc, "own_controllers", {})
                                    for sc in scenarios)  # fmt: skip
    if own or any(getattr(sc, "engine", "builtin") == "mujoco" for sc in scenarios):
        return [simulate(sc, controller, progress) for sc in scenarios]  # one by one
    inputs = [run_inputs(sc, controller) for sc in scenarios]
    return _run(inputs, scenarios, controller, lanes, progress,
                f"batch of {len(inputs)} {controller}")  # fmt: skip


def kernel_groups(
    scenario: Any, controllers: list[str], lanes: int = 1
) -> dict[codegen.Parts, list[str]]:
    """The controllers by the kernel module (its parts, at ``lanes`` lanes) their runs of
    ``scenario`` run on, in first-use order: smc and smc_rbf share one."""
    groups: dict[codegen.Parts, list[str]] = {}
    for name in controllers:
        groups.setdefault(run_inputs(scenario, name).parts(lanes), []).append(name)
    return groups


def announce_kernels(
    scenario: Any, controllers: list[str], lanes: int = 1, processes: int = 1
) -> bool:
    """Say in one line which kernel modules the runs of ``controllers`` on ``scenario``
    are about to compile, if any (:func:`ftcarm.codegen.compile_times.announce_compile`): a command
    calls it before its first run, so that its runs say nothing more."""
    groups = kernel_groups(scenario, controllers, lanes)
    return compile_times.announce_compile(list(groups.items()), scenario.arm.name, processes)


def _lanes(runs: int, lanes: int) -> int:
    """The lane count of the module a group of ``runs`` runs on (``lanes = 0``: one each)."""
    return 1 if runs == 1 or lanes == 0 else lanes


def _run(
    inputs: list[RunInputs], scenarios: list[Any], controller: str, lanes: int, progress: bool,
    label: str,
) -> list[SimResult]:  # fmt: skip
    results: list[SimResult | None] = [None] * len(inputs)
    groups: dict[tuple, list[int]] = {}
    for i, inp in enumerate(inputs):
        groups.setdefault(inp.group_key(lanes=bool(lanes)), []).append(i)
    modules = {inputs[idx[0]].parts(_lanes(len(idx), lanes)): [controller]
               for idx in groups.values()}  # fmt: skip
    if modules:  # (an empty batch has none)
        compile_times.announce_compile(list(modules.items()), scenarios[0].arm.name)
    total = sum(inp.n_samples for inp in inputs)
    # the clock starts when a compiled loop does: compiling is not the run's time
    with Progress(total, label, enabled=progress, started=False) as bar:
        for idx in groups.values():
            batch = [inputs[i] for i in idx]
            before = bar.count
            out = _run_group(batch, lanes, bar)
            bar.set(before + sum(b.n_samples for b in batch))
            for j, i in enumerate(idx):
                results[i] = result_of(scenarios[i], controller, batch[j], out, j)
    return [r for r in results if r is not None]


def _run_group(batch: list[RunInputs], lanes: int = 0, progress: Progress | None = None) -> Outputs:
    """One compiled kernel over runs of one group: the one-lane module's ``run_chunk`` for
    a single run or ``lanes = 0`` (each run its own chunk), or the ``lanes``-lane module's
    (runs must then share Ts, duration and substeps); chunks run in threads
    (:func:`run_chunks`)."""
    B = len(batch)
    first = batch[0]
    plant, ctrl, sim = stack_models(batch)
    ref = references(batch)
    out = output_buffers(batch, plant, ctrl)
    nl = _lanes(B, lanes)
    parts = first.parts(nl)
    asked = time.perf_counter()
    cold = not codegen.is_compiled(parts)  # generated (SymPy) and compiled below
    mod = codegen.kernels(parts)
    on_done = _LoopStart(mod.run_chunk, parts if cold else None, asked, progress)
    args = (plant, ctrl, sim, ref, out)
    if B == 1:
        short = first.size.seconds() < INLINE_SECONDS and mod.run_chunk.signatures
        run_kernel(mod.run_chunk, args, 1, (0, 1), on_done, inline=bool(short))
    else:
        run_kernel(functools.partial(run_chunks, mod.run_chunk, nl), args, B, (), on_done)
    return out


class _LoopStart:
    """``on_done`` of :func:`run_kernel` for one group: waits for the kernel to be
    compiled (or loaded from Numba's cache: its dispatcher then has a signature), then
    starts the progress clock (:meth:`ftcarm.feedback.Progress.start`) and reports the
    samples done; the compile time of a module that was not compiled (``parts``) is
    recorded for the next estimate (:func:`ftcarm.codegen.compile_times.record_compile`), from the
    moment it was asked for (``asked``, ``time.perf_counter``), generation included."""

    def __init__(self, kernel: Any, parts: codegen.Parts | None, asked: float,
                 progress: Progress | None) -> None:  # fmt: skip
        self.kernel = kernel
        self.parts = parts
        self.asked = asked
        self.progress = progress
        self.base = 0 if progress is None else progress.count  # the groups before this one
        self.running = bool(kernel.signatures)  # compiled in this process already
        if progress is not None and self.running:
            progress.start()
        elif progress is not None:
            progress.pause()  # until this group's loop runs

    def __call__(self, count: int) -> None:
        if not self.running:
            if not self.kernel.signatures:
                return  # still compiling (or loading its cache)
            self.running = True
            if self.parts is not None:
                compile_times.record_compile(self.parts, time.perf_counter() - self.asked)
            if self.progress is not None:
                self.progress.start()
        if self.progress is not None:
            self.progress.set(self.base + count)


def run_chunks(kernel: Any, nl: int, *args: Any) -> None:
    """``kernel(*models, stop, done, b0, nl)`` over every chunk of ``nl`` runs, in
    ``numba.get_num_threads()`` threads (the kernels are ``nogil``).

    Threads of our own rather than a Numba ``prange``: Numba's parallel loops cannot take
    the named-tuple models, each chunk is long (tens of ms per run), and a kernel without
    ``parallel=True`` compiles faster. ``stop`` (in ``args``) ends every chunk, running or
    not yet started, at its next sample.
    """
    from concurrent.futures import ThreadPoolExecutor

    B = args[2].ts.shape[0]
    starts = range(0, B, nl)
    threads = max(1, min(numba.get_num_threads(), len(starts)))
    if threads == 1:
        for b0 in starts:
            kernel(*args, b0, min(nl, B - b0))
        return
    with ThreadPoolExecutor(threads, thread_name_prefix=KERNEL_THREAD) as pool:
        for f in [pool.submit(kernel, *args, b0, min(nl, B - b0)) for b0 in starts]:
            f.result()


def plant_stepper(arm: ArmModel, fault_list: Any = (), integrator: str = "rosw2") -> Callable:
    """One plant step from Python, as the loop takes it (tests, benchmarks):
    ``step(q, dq, tau, t, h, steps=1) -> (q_next, dq_next, ok)`` with the faults acting at
    ``t`` on ``tau``, held over ``steps`` Rosenbrock-W steps of length ``h`` in one call
    (``integrator``: a name in :data:`ftcarm.codegen.integrators.TABLEAUS`; an old name
    reads as its new one, noted)."""
    integrator = integrators.integrator_name(
        integrator, f'plant_stepper(integrator="{integrator}")'
    )
    kinds = faults.kinds_present(fault_list)
    fa, events = faults.pack(fault_list, arm.n, 1.0, kinds)
    plant = PlantModel(stack_arms(plant_arms(arm, fault_list)), fa, events,
                       np.full((1, arm.n), np.inf))  # fmt: skip
    st = codegen.model_structure(arm)
    parts = codegen.Parts(
        st, st, "ftcarm.components.controllers.smc", kinds, integrator, 1, made_for=arm.name
    )
    kernel = codegen.kernels(parts).plant_hold

    def step(
        q: Any, dq: Any, tau: Any, t: float, h: float, steps: int = 1
    ) -> tuple[Array, Array, bool]:
        qn, dqn = np.empty(arm.n), np.empty(arm.n)
        ok = kernel(plant, np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
                    np.asarray(tau, dtype=float), float(t), float(h), int(steps), qn,
                    dqn)  # fmt: skip
        return qn, dqn, bool(ok)

    return step


class CompiledPlant:
    """The compiled engine's plant as a plant of the Python sampled loop
    (:class:`ftcarm.sim.sampled_loop.Plant`): over each piece of a hold interval, the
    scenario's ``substeps`` steps of its integrator (:func:`plant_stepper`), the force
    faults inside the kernel, the loaded arm's own step while a payload acts. Under one of
    the scenario's controllers, :func:`~ftcarm.sim.sampled_loop.sampled_loop` with this
    plant equals :func:`simulate` bit for bit (tests/test_sampled_loop.py)."""

    def __init__(self, scenario: Any) -> None:
        from ftcarm.components.faults.payload import loaded_arm

        sc = scenario
        forces = [f for f in sc.faults if components.fault_spec(f.kind).effect == "force"]
        heavy = loaded_arm(sc.plant_arm, sc.faults)
        integ = sc.simulation.integrator
        self.name = f"compiled {integ.upper()} step"
        light = plant_stepper(sc.plant_arm, forces, integ)
        self.steps = [light, light if heavy is None else plant_stepper(heavy, forces, integ)]
        self.substeps = sc.simulation.substeps
        self.q = self.dq = np.zeros(sc.arm.n)
        self.faults: Any = None

    def reset(self, q0: Array, dq0: Array, faults: Any) -> None:
        self.q, self.dq, self.faults = q0.copy(), dq0.copy(), faults

    def advance(self, u: Array, t0: float, t1: float) -> None:
        step = self.steps[self.faults.loaded(self.faults.active(t0))]
        h = (t1 - t0) / self.substeps
        # the substeps in one compiled call; the kernel's faults act at the piece's middle
        self.q, self.dq, ok = step(self.q, self.dq, u, 0.5 * (t0 + t1), h, self.substeps)
        if not ok:
            raise PlantFailure("a matrix was not positive definite")

    def state(self) -> tuple[Array, Array]:
        return self.q.copy(), self.dq.copy()
