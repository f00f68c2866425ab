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
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, components, limits
from ftcarm.codegen import compile_times, integrators
from ftcarm.components import faults
from ftcarm.components.reference import JointReference, joint_reference
from ftcarm.feedback import Progress
from ftcarm.model.kernel_data import (
    ControllerModel,
    FaultArrays,
    Outputs,
    PlantModel,
    Reference,
    Settings,
    outputs,
    stack_arms,
)
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import PythonController, arm_tuple
from ftcarm.sim.result import STATUS_TEXT, SimResult, sample_count, torque_limits
from ftcarm.sim.sampled_loop import PlantFailure, sampled_loop

Array = NDArray[np.float64]

KERNEL_THREAD = "ftcarm-kernel"


@functools.lru_cache(maxsize=64)
def _reference_cached(
    arm: ArmModel, reference: Any, ts: float, n_samples: int
) -> tuple[JointReference, tuple[Array, Array]]:
    """The joint reference and its per-joint range (for spread RBF centres), computed once
    for the runs of a sweep that share them."""
    t = np.arange(n_samples) * ts
    ref = joint_reference(arm, reference, t)
    return ref, (ref.q.min(axis=0), ref.q.max(axis=0))


def plant_arms(arm: ArmModel, fault_list: Any) -> list[tuple[Array, ...]]:
    """The plant's arm as the kernels take it, and with a payload fault also the loaded arm
    (:func:`ftcarm.components.faults.payload.with_payload`): the loop switches to it while it
    acts."""
    from ftcarm.components.faults.payload import loaded_arm

    loaded = loaded_arm(arm, fault_list)
    return [arm_tuple(arm)] + ([] if loaded is None else [arm_tuple(loaded)])


@dataclass
class _Inputs:
    """One run's inputs for the compiled loop, as one-run models (run axis of 1)."""

    plant: PlantModel
    ctrl: ControllerModel
    sim: Settings
    ref: JointReference
    component: Any  # the controller's module
    fault_kinds: tuple[str, ...]
    fault_names: tuple[str, ...]
    integrator: str
    limits: tuple[float, float]
    arm_name: str = ""  # what its kernel module is generated for (the cache's index)

    @property
    def ts(self) -> float:
        return float(self.sim.ts[0])

    @property
    def n_samples(self) -> int:
        return int(self.sim.n_samples[0])

    @property
    def substeps(self) -> int:
        return int(self.sim.substeps[0])

    @property
    def size(self) -> limits.RunSize:
        """What the run's cost depends on (:mod:`ftcarm.limits`)."""
        n = self.ref.q.shape[1]
        neurons = self.component.SPEC.layout.state.neurons(self.ctrl.state0.shape[1], n)
        return limits.RunSize(self.n_samples, n, self.substeps, neurons)

    @functools.cached_property
    def structure(self) -> tuple[Any, Any]:
        """The plant's and the nominal arm's structures: which generated kernels run this."""
        return (codegen.arm_structure(self.plant.arm), codegen.arm_structure(self.ctrl.nom))

    def parts(self, lanes: int = 1) -> codegen.Parts:
        """What the kernel module for this run is written from."""
        plant, nominal = self.structure
        return codegen.Parts(plant, nominal, codegen.law_module(self.component), self.fault_kinds,
                             self.integrator, lanes, made_for=self.arm_name)  # fmt: skip

    def group_key(self) -> tuple:
        """Runs with equal keys can share one kernel call (array shapes match)."""
        return (
            self.parts(),
            self.ctrl.params.shape[1],
            self.ctrl.state0.shape[1],
            tuple(f.onset.shape[1] for f in self.plant.faults),
            self.plant.events.shape[1],
        )


def _inputs(scenario: Any, controller: str) -> _Inputs:
    sc = scenario
    params = sc.controller_params(controller)
    sim = sc.simulation
    ts = sim.sample_time
    n_samples = sample_count(sim.duration, ts)
    nominal: ArmModel = sc.arm
    ref, q_range = _reference_cached(nominal, sc.reference, ts, n_samples)
    n = nominal.n
    kinds = faults.kinds_present(sc.faults)
    fault_arrays, events = faults.pack(sc.faults, n, ts, kinds)
    comp = components.controller_of(params)
    ctx = components.Context(n, q_range, sc.seed, ts)
    names = faults.instance_names(sc.faults)
    return _Inputs(
        plant=PlantModel(stack_arms(plant_arms(sc.plant_arm, sc.faults)), fault_arrays, events,
                         torque_limits(sc)[None, :]),
        ctrl=ControllerModel(stack_arms([arm_tuple(nominal)]),
                             comp.SPEC.packed(params, ctx)[None, :],
                             comp.SPEC.initial_state(params, ctx)[None, :]),
        sim=Settings(np.array([ts]), np.array([n_samples]), np.array([sim.substeps]),
                     np.array([sim.max_speed]), np.array([sim.max_error])),
        ref=ref, component=comp, fault_kinds=kinds, fault_names=names,
        integrator=sim.integrator, limits=(sim.max_speed, sim.max_error), arm_name=nominal.name,
    )  # fmt: skip


def run_size(scenario: Any, controller: str) -> limits.RunSize:
    """The sizes that a run of ``controller`` on ``scenario`` costs by (:mod:`ftcarm.limits`)."""
    return _inputs(scenario, controller).size


def _message(controller: str, status: int, k_fail: int, joint: int, inp: _Inputs) -> str:
    if status == integrators.OK:
        return f"completed {inp.n_samples} samples"
    return (
        f"{controller}: {STATUS_TEXT[int(status)]} at t = {k_fail * inp.ts:.4g} s, "
        f"joint {joint + 1} (|dq| > {inp.limits[0]:g} rad/s or |q - q_ref| > "
        f"{inp.limits[1]:g} rad or a non-finite value)"
    )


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
    (:class:`ftcarm.sim.controller.PythonController`), which the Python sampled loop
    (:func:`ftcarm.sim.sampled_loop.sampled_loop`) calls each sample, with the compiled
    engine's own plant step (:class:`CompiledPlant`).

    ``progress``: show progress on stderr (:mod:`ftcarm.feedback`). Ctrl-C stops
    the compiled run within a sample and raises KeyboardInterrupt. A scenario with
    ``[plant] engine = "mujoco"`` runs on MuJoCo (:func:`ftcarm.sim.mujoco_plant.simulate_mujoco`).
    """
    if getattr(scenario, "engine", "builtin") == "mujoco":
        from ftcarm.sim.mujoco_plant import simulate_mujoco

        return simulate_mujoco(scenario, controller, progress=progress)
    if not isinstance(controller, str):
        return sampled_loop(scenario, controller, CompiledPlant(scenario), progress=progress)
    return _run([_inputs(scenario, controller)], [scenario], controller, 0, progress,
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
    if any(getattr(sc, "engine", "builtin") == "mujoco" for sc in scenarios):
        return [simulate(sc, controller, progress) for sc in scenarios]  # one by one
    inputs = [_inputs(sc, controller) for sc in scenarios]
    return _run(inputs, scenarios, controller, lanes, progress,
                f"batch of {len(inputs)} {controller}")  # fmt: skip


def kernel_groups(
    scenario: Any, controllers: list[str], lanes: int = 1
) -> dict[codegen.Parts, list[str]]:
    """The controllers by the kernel module (its parts, at ``lanes`` lanes) their runs of
    ``scenario`` run on, in first-use order: smc and smc_rbf share one."""
    groups: dict[codegen.Parts, list[str]] = {}
    for name in controllers:
        groups.setdefault(_inputs(scenario, name).parts(lanes), []).append(name)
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
    inputs: list[_Inputs], scenarios: list[Any], controller: str, lanes: int, progress: bool,
    label: str,
) -> list[SimResult]:  # fmt: skip
    results: list[SimResult | None] = [None] * len(inputs)
    groups: dict[tuple, list[int]] = {}
    for i, inp in enumerate(inputs):
        key = inp.group_key()
        if lanes:
            key += (inp.ts, inp.n_samples, inp.substeps)
        groups.setdefault(key, []).append(i)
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
                results[i] = _result(scenarios[i], controller, batch[j], out, j)
    return [r for r in results if r is not None]


def _result(sc: Any, controller: str, inp: _Inputs, out: Outputs, j: int) -> SimResult:
    k = inp.n_samples
    names = inp.component.SPEC.signal_names
    signals = {name: out.signals[j, :k, i] for i, name in enumerate(names)}
    st = int(out.status[j])
    return SimResult(
        scenario=sc.name, controller=controller, t=inp.ref.t, q=out.q[j, :k], dq=out.dq[j, :k],
        q_ref=inp.ref.q, dq_ref=inp.ref.dq, tau=out.tau[j, :k], d=out.d[j, :k],
        signals=signals, state_final=out.state[j], success=st == integrators.OK,
        message=_message(controller, st, int(out.fail_k[j]), int(out.fail_joint[j]), inp),
        phases=sc.phases(), status=STATUS_TEXT[st], fault_active=out.faults[j, :k],
        fault_names=inp.fault_names, torque_limit=_limit_or_none(inp.plant.tau_max[0]),
        q_meas=out.q_meas[j, :k] if out.q_meas.shape[1] else None,
        dq_meas=out.dq_meas[j, :k] if out.dq_meas.shape[1] else None,
    )  # fmt: skip


def _limit_or_none(tau_max: Array) -> Array | None:
    return None if np.all(np.isinf(tau_max)) else np.array(tau_max)


def _cat(arrays: list[Array]) -> Array:
    return np.ascontiguousarray(np.concatenate(arrays, axis=0))


def _references(batch: list[_Inputs]) -> Reference:
    """The distinct references of a batch, padded to the longest, and each run's index.

    Runs of one sweep usually share one (cached) reference: passing it once
    instead of once per run saves copying and memory (3 x 96 MB for 1000 paper runs).
    """
    index: dict[int, int] = {}
    refs: list[JointReference] = []
    ref = np.empty(len(batch), dtype=np.int64)
    for j, b in enumerate(batch):
        ref[j] = index.setdefault(id(b.ref), len(refs))
        if ref[j] == len(refs):
            refs.append(b.ref)
    N = max(b.n_samples for b in batch)
    out = []
    for name in ("q", "dq", "ddq"):
        arr = np.full((len(refs), N, refs[0].q.shape[1]), np.nan)
        for r, jr in enumerate(refs):
            x = getattr(jr, name)
            arr[r, : x.shape[0]] = x[:N]
        out.append(arr)
    return Reference(out[0], out[1], out[2], ref)


def _stack_models(batch: list[_Inputs]) -> tuple[PlantModel, ControllerModel, Settings]:
    """The one-run models of ``batch`` (same group) stacked along the run axis."""
    first = batch[0]
    cls = type(first.plant.arm)  # ArmArrays or TreeArmArrays: one kind per group
    rows = first.plant.arm[0].shape[0]  # 2 with a payload: row b empty, row B + b loaded
    arm = cls(*(_cat([b.plant.arm[k][r : r + 1] for r in range(rows) for b in batch])
                for k in range(len(cls._fields))))  # fmt: skip
    nom = cls(*(_cat([b.ctrl.nom[k] for b in batch]) for k in range(len(cls._fields))))
    fa = tuple(
        FaultArrays(*(_cat([b.plant.faults[c][k] for b in batch]) for k in range(4)))
        for c in range(len(first.plant.faults))
    )
    plant = PlantModel(
        arm, fa, _cat([b.plant.events for b in batch]), _cat([b.plant.tau_max for b in batch])
    )
    ctrl = ControllerModel(nom, _cat([b.ctrl.params for b in batch]),
                           _cat([b.ctrl.state0 for b in batch]))  # fmt: skip
    sim = Settings(*(_cat([b.sim[k] for b in batch]) for k in range(5)))
    return plant, ctrl, sim


def _run_group(batch: list[_Inputs], lanes: int = 0, progress: Progress | None = None) -> Outputs:
    """One compiled kernel over runs of one group: the one-lane module's ``run_chunk`` for
    a single run or ``lanes = 0`` (each run its own chunk), or the ``lanes``-lane module's
    (runs must then share Ts, duration and substeps); chunks run in threads
    (:func:`run_chunks`)."""
    B = len(batch)
    N = max(b.n_samples for b in batch)
    first = batch[0]
    n = first.ref.q.shape[1]
    plant, ctrl, sim = _stack_models(batch)
    ref = _references(batch)
    instances = sum(f.onset.shape[1] for f in plant.faults)
    sensed = any(components.fault_spec(k).effect == "sensor" for k in first.fault_kinds)
    out = outputs(B, N, n, len(first.component.SPEC.signal_names), instances, ctrl.state0.shape[1],
                  sensed)  # fmt: skip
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
