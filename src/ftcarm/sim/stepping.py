"""A plant you can step: the compiled closed loop one sample at a time, from Python.

``sim = Simulation(scenario, batch=B)`` holds ``B`` runs of a scenario (or of ``B``
scenarios that share one kernel module) side by side, as :func:`ftcarm.simulate_batch`'s
lanes do. Each sample is one compiled call, with the scenario's plant, faults, torque
limits and integrator inside it::

    obs = sim.reset()                 # every run at rest on the reference's first sample
    while not sim.done:
        tau = my_policy(obs)          # (B, n) N·m, from what the controllers measure
        obs = sim.step(tau)           # apply at t_k, hold to t_k+1, observe t_k+1
    result = sim.result(0)            # run 0's SimResult, as simulate() logs it

What a controller may see and what it may not are apart: :meth:`Simulation.observe` is
what the controller measures (sensor faults applied) and the reference sample;
:meth:`Simulation.truth` is the ground truth (the true state, which fault instances act,
the lumped uncertainty ``d`` of eq. (2)), for evaluation and rewards only.

``base="smc_rbf"`` (any controller of the scenario): the compiled controller runs inside
the step too, and ``tau`` is added to its torque (a residual). With a zero ``tau`` every
sample, run b equals ``simulate(scenario_b, base)`` bit for bit (tests/test_stepping.py);
without a base, driving it with :class:`ftcarm.sim.controller.Controller`'s step gives
``simulate``'s states bit for bit too. The semantics are the compiled loop's
(:mod:`ftcarm.codegen.template`: ``lanes_observe``, ``lanes_control``, ``lanes_apply``,
``lanes_hold``, the same inlined code ``run_lanes`` runs).

Calling a compiled function from Python costs its arguments' type dispatch, which for
the loop's named tuples of arrays is several times the call itself; a Simulation goes
through the dispatcher once, on its first step, and then calls the compiled entry point
of that signature directly (:class:`_Fast`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, limits
from ftcarm.codegen import compile_times, integrators
from ftcarm.errors import ConfigError
from ftcarm.feedback import Progress
from ftcarm.model.kernel_data import LoopData
from ftcarm.sim import run_inputs
from ftcarm.sim.controller import OwnController, PythonController
from ftcarm.sim.result import STATUS_TEXT, SimResult
from ftcarm.sim.sampled_loop import PROGRESS_EVERY, final_state

Array = NDArray[np.float64]

MAX_LANES = 32
"""The most lanes one compiled call steps (:data:`ftcarm.sim.simulator.DEFAULT_LANES`);
a larger batch is stepped in chunks of this many."""

MAX_BATCH = 1 << 16
"""The most runs one Simulation holds (its logs are also held to the memory budget)."""


class Observation(NamedTuple):
    """What the controllers measure at sample ``k`` (time ``t``), per run: ``q``, ``dq``
    (B, n) with the sensor faults applied, and the reference sample ``qd``, ``dqd``,
    ``ddqd`` (B, n). ``alive`` (B,): the runs still going (a finished or failed run's
    rows are its last values)."""

    t: float
    k: int
    q: Array
    dq: Array
    qd: Array
    dqd: Array
    ddqd: Array
    alive: NDArray[np.bool_]


class Truth(NamedTuple):
    """The ground truth at sample ``k``, per run, kept apart from :class:`Observation`:
    the true ``q``, ``dq`` (B, n); ``fault_active`` (B, I): which fault instances act at
    ``t_k`` (named by :attr:`Simulation.fault_names`); ``d`` (B, n): the lumped uncertainty
    of eq. (2) of the last sample applied, at ``t_(k-1)+`` (NaN before the first step);
    ``status`` (B,): ``"ok"``, ``"diverged"``, ``"non-finite state"``."""

    k: int
    q: Array
    dq: Array
    fault_active: NDArray[np.bool_]
    d: Array
    status: tuple[str, ...]


def _lanes(batch: int) -> int:
    """Lanes of the module a batch runs on: one for one run, else the power of two at or
    above it, at most :data:`MAX_LANES` (few modules for any batch, few idle lanes)."""
    if batch == 1:
        return 1
    return min(MAX_LANES, 1 << (batch - 1).bit_length())


class _Fast:
    """A Numba dispatcher called through its compiled entry point once its argument types
    are known: the first call goes through the dispatcher (compiling or loading the
    cache), later ones skip its type dispatch. Every later call must pass arguments of
    the first call's types (a Simulation's do: its arrays never change type)."""

    def __init__(self, dispatcher: Any) -> None:
        self.dispatcher = dispatcher
        self.entry: Any = None

    def __call__(self, *args: Any) -> Any:
        if self.entry is not None:
            return self.entry(*args)
        out = self.dispatcher(*args)
        if len(self.dispatcher.overloads) == 1:
            self.entry = next(iter(self.dispatcher.overloads.values())).entry_point
        return out


class Simulation:
    """``batch`` runs of ``scenario`` (or the runs of a list of scenarios, ``batch``
    then their number), stepped one sample at a time; see the module's docstring.

    ``base``: a controller of the scenario compiled into the step (its torque plus the
    step's ``tau``); None: ``tau`` is the whole command. ``lanes``: runs per compiled
    call (a kernel module each; default the power of two at or above ``batch``, at most
    :data:`MAX_LANES`). The scenarios must share what
    one kernel call needs (arm structure, fault kinds, integrator, sample time, duration,
    substeps, array sizes); a MuJoCo scenario cannot be stepped here.
    """

    def __init__(
        self, scenario: Any, batch: int | None = None, base: str | None = None,
        lanes: int | None = None,
    ) -> None:  # fmt: skip
        scenarios = list(scenario) if isinstance(scenario, Sequence) else [scenario]
        if not scenarios:
            raise ValueError("Simulation: no scenario given")
        if batch is None:
            batch = len(scenarios)
        if not isinstance(batch, (int, np.integer)) or not 1 <= batch <= MAX_BATCH:
            raise ValueError(f"Simulation: batch must be an integer in [1, {MAX_BATCH}], "
                             f"got {batch!r}")  # fmt: skip
        if len(scenarios) == 1:
            scenarios = scenarios * int(batch)
        elif len(scenarios) != batch:
            raise ValueError(f"Simulation: {len(scenarios)} scenarios for a batch of {batch}")
        if lanes is not None and not (isinstance(lanes, (int, np.integer))
                                      and 1 <= lanes <= MAX_LANES):  # fmt: skip
            raise ValueError(f"Simulation: lanes must be an integer in [1, {MAX_LANES}], "
                             f"got {lanes!r}")  # fmt: skip
        self.batch = int(batch)
        self.base = base
        self.lanes = _lanes(self.batch) if lanes is None else int(lanes)
        self._scenarios = scenarios
        self._load(scenarios)

    # --- building
    def _controller_name(self, sc: Any) -> str:
        if self.base is not None:
            if self.base not in sc.controllers:
                known = ", ".join(sc.controllers)
                why = f"no controller {self.base!r} to step (it has {known})"
                raise ConfigError(sc.source, f"controllers.{self.base}", why)
            return self.base
        return next(iter(sc.controllers))  # its kernel module; its law is not run

    def _load(self, scenarios: list[Any]) -> None:
        for sc in scenarios:
            if getattr(sc, "engine", "builtin") != "builtin":
                why = f"{sc.engine!r}: only the built-in engine can be stepped"
                raise ConfigError(sc.source, "plant.engine", why)
        inputs = [run_inputs.run_inputs(sc, self._controller_name(sc)) for sc in scenarios]
        first = inputs[0]
        key = first.group_key(lanes=True)
        for sc, inp in zip(scenarios, inputs, strict=True):
            if inp.group_key(lanes=True) != key:
                raise ConfigError(sc.source, "", f"scenario {sc.name!r} cannot be stepped "
                                  f"beside {scenarios[0].name!r}: one kernel call needs the same "
                                  "arm structure, fault kinds and counts, controller, integrator, "
                                  "sample time, duration and substeps")  # fmt: skip
        limits.check_run(scenarios[0].source, "batch", self.batch, first.size,
                         runs_held=self.batch, run="Simulation")  # fmt: skip
        B, N, n = self.batch, first.n_samples, first.ref.q.shape[1]
        self.n, self.n_samples, self.sample_time = n, N, first.ts
        self._inputs = inputs
        self._plant, self._ctrl, self._sim = run_inputs.stack_models(inputs)
        self._ref = run_inputs.references(inputs)
        self._out = run_inputs.output_buffers(inputs, self._plant, self._ctrl)
        self.fault_names: tuple[str, ...] = first.fault_names
        nl = self.lanes
        self._chunks = [(b0, min(nl, B - b0)) for b0 in range(0, B, nl)]
        parts = first.parts(nl)
        if getattr(self, "_parts", None) != parts:
            label = self.base or "a controller of your own"
            compile_times.announce_compile([(parts, [label])], scenarios[0].arm.name)
            mod = codegen.kernels(parts)
            self._parts = parts
            self._reset_k, self._step_k = _Fast(mod.stepper_reset), _Fast(mod.stepper_step)
            self._data_k = mod.stepper_data
        self._ws: list[LoopData] = [self._data_k(self._ctrl, self._out, b0)
                                    for b0, _ in self._chunks]  # fmt: skip
        self._alive = [0] * len(self._chunks)
        self._models = (self._plant, self._ctrl, self._sim, self._ref, self._out)
        self._k = -1
        self._zero = np.zeros((B, n))
        # (B, n) views of the lanes' (n, L) fields, for observe() and truth()
        self._views = {name: [getattr(ws, name)[:, :nl].T for (_, nl), ws in
                              zip(self._chunks, self._ws, strict=True)]
                       for name in ("q_meas", "dq_meas", "q", "dq")}  # fmt: skip
        index = self._ref.index
        self._one_ref = bool(np.all(index == index[0]))  # every run on one reference

    # --- stepping
    def reset(self, seed: int | None = None, scenarios: Sequence[Any] | None = None) -> Observation:
        """Start every run again at rest on its reference's first sample (faults' memory
        cleared) and return the first observation. ``scenarios``: new scenarios for the
        runs (as many as the batch, sharing one kernel module with the first ones: a
        draw of new faults and parameters). ``seed`` is accepted for Gymnasium's sake:
        the plant itself is deterministic (a random draw is the caller's, given as
        ``scenarios``)."""
        del seed
        if scenarios is not None:
            scs = list(scenarios)
            if len(scs) != self.batch:
                raise ValueError(f"reset: {len(scs)} scenarios for a batch of {self.batch}")
            self._scenarios = scs
            self._load(scs)  # (other kernel parts: their module is loaded, only slower)
        for c, ((b0, nl), ws) in enumerate(zip(self._chunks, self._ws, strict=True)):
            self._alive[c] = self._reset_k(self._plant, self._ctrl, self._sim, self._ref,
                                           self._out, b0, nl, ws)  # fmt: skip
        self._k = 0
        return self.observe()

    def step(self, tau: Any = None) -> Observation:
        """Apply ``tau`` (B, n) N·m (or (n,) for every run; None: zero) at ``t_k`` to every
        live run, hold it to ``t_k+1`` and return the observation there. With a base
        controller ``tau`` is added to its torque. At the last sample the runs end and
        the observation stays that sample's (:attr:`done` turns True)."""
        if self._k < 0:
            raise RuntimeError("Simulation.step before reset()")
        if self.done:
            raise RuntimeError("Simulation.step after the last sample: reset() first")
        if tau is None:
            u = self._zero
        else:
            u = np.asarray(tau, dtype=np.float64)
            if u.shape == (self.n,) and self.batch == 1:
                u = u.reshape(1, self.n)
            elif u.shape == (self.n,):
                u = np.broadcast_to(u, (self.batch, self.n))
            if u.shape != (self.batch, self.n):
                raise ValueError(f"Simulation.step: tau of shape {u.shape}, expected "
                                 f"({self.batch}, {self.n})")  # fmt: skip
            if not (u.flags.c_contiguous and u.flags.writeable):
                u = np.array(u)  # C-ordered and writable: the types the kernel was called with
        self._advance(u)
        return self.observe()

    def _advance(self, u: Array) -> None:
        """:meth:`step` on a checked (B, n) C-ordered, writable float array."""
        k = self._k
        step, alive, base = self._step_k, self._alive, self.base is not None
        if len(alive) == 1:  # one chunk: the whole batch
            alive[0] = step(*self._models, 0, self.batch, k, u, base, self._ws[0])
        else:
            for c, (b0, nl) in enumerate(self._chunks):
                if alive[c]:
                    alive[c] = step(*self._models, b0, nl, k, u[b0 : b0 + nl], base, self._ws[c])
        if k < self.n_samples - 1:
            self._k = k + 1
        else:
            self._k = self.n_samples  # done

    @property
    def done(self) -> bool:
        """Whether every run has finished (its last sample applied) or failed."""
        return self._k >= self.n_samples or not any(self._alive)

    @property
    def k(self) -> int:
        """The current sample (``n_samples`` once the last one is applied)."""
        return self._k

    def _rows(self, name: str) -> Array:
        """A (B, n) copy of a lane field (n, L) over the runs."""
        views = self._views[name]
        return views[0].copy() if len(views) == 1 else np.concatenate(views)

    def _lane_rows(self, name: str) -> NDArray[Any]:
        """A lane-first LoopData field (L, ...) over the runs: (B, ...)."""
        return np.concatenate([getattr(ws, name)[:nl] for (_, nl), ws in
                               zip(self._chunks, self._ws, strict=True)])  # fmt: skip

    def alive(self) -> NDArray[np.bool_]:
        """(B,): the runs still going."""
        if self._k >= self.n_samples:
            return np.zeros(self.batch, dtype=bool)
        return self._lane_rows("alive")

    def reference(self, k: int | None = None) -> tuple[Array, Array, Array]:
        """The reference sample ``k`` (default: the current one) of every run, (B, n) each."""
        k = min(max(self._k, 0), self.n_samples - 1) if k is None else k
        ref = self._ref
        if self._one_ref:
            r = int(ref.index[0])
            B = self.batch
            return (ref.q[r, k : k + 1].repeat(B, 0), ref.dq[r, k : k + 1].repeat(B, 0),
                    ref.ddq[r, k : k + 1].repeat(B, 0))  # fmt: skip
        return ref.q[ref.index, k], ref.dq[ref.index, k], ref.ddq[ref.index, k]

    def observe(self) -> Observation:
        """What the controllers measure at the current sample, and the reference there."""
        k = min(max(self._k, 0), self.n_samples - 1)
        qd, dqd, ddqd = self.reference(k)
        return Observation(t=k * self.sample_time, k=k, q=self._rows("q_meas"),
                           dq=self._rows("dq_meas"), qd=qd, dqd=dqd, ddqd=ddqd,
                           alive=self.alive())  # fmt: skip

    def truth(self) -> Truth:
        """The ground truth at the current sample (:class:`Truth`); never what a
        controller is given."""
        k = min(max(self._k, 0), self.n_samples - 1)
        last = min(self._k, self.n_samples) - 1  # the last sample applied (-1: none yet)
        d = self._out.d[:, last].copy() if last >= 0 else np.full((self.batch, self.n), np.nan)
        return Truth(k=k, q=self._rows("q"), dq=self._rows("dq"),
                     fault_active=self._lane_rows("act").astype(bool), d=d,
                     status=self.status())  # fmt: skip

    def ok(self) -> NDArray[np.bool_]:
        """(B,): the runs whose status is ``"ok"`` (running or completed)."""
        return self._out.status == integrators.OK

    def status(self) -> tuple[str, ...]:
        """Each run's status: ``"ok"`` while it runs and when it completed."""
        return tuple(STATUS_TEXT[int(s)] for s in self._out.status)

    def result(self, b: int = 0, controller: str | None = None) -> SimResult:
        """Run ``b``'s logs as a :class:`SimResult`, as :func:`ftcarm.simulate` gives it
        (after the last sample; before, the samples not yet reached are NaN).
        ``controller``: its name in the result (default: the base's, else "own")."""
        if not 0 <= b < self.batch:
            raise IndexError(f"run {b} of a batch of {self.batch}")
        label = controller or self.base or "own"
        out = self._out
        if self._k < self.n_samples:  # a run still going: what is logged so far
            out = out._replace(q=out.q.copy(), dq=out.dq.copy(), tau=out.tau.copy(),
                               d=out.d.copy(), status=out.status.copy(),
                               fail_k=out.fail_k.copy())  # fmt: skip
            if out.status[b] == integrators.OK:
                upto = max(self._k, 0)
                for arr in (out.q, out.dq, out.tau, out.d):
                    arr[b, upto:] = np.nan
        sc = self._scenarios[b]
        inp = self._inputs[b]
        if self.base is None:
            inp = dataclasses.replace(inp, component=_NO_SIGNALS)
        return run_inputs.result_of(sc, label, inp, out, b)


class _NoSignals:
    """A stand-in component whose controller logs no signals (a run driven from Python)."""

    class SPEC:
        signal_names: tuple[str, ...] = ()


_NO_SIGNALS: Any = _NoSignals


def simulate_own(
    scenario: Any, controller: PythonController, progress: bool = False, label: str | None = None
) -> SimResult:
    """``scenario`` under a controller of your own (:class:`ftcarm.sim.controller.PythonController`)
    on the compiled plant, one :class:`Simulation` step per sample: what
    :func:`ftcarm.simulate` runs for an object. Its run has no signals, is named ``label``
    (default the object's ``name``) and keeps its last state as floats where it is numbers."""
    own = OwnController(controller, scenario.arm.n)
    sim = Simulation(scenario)
    sim.reset()
    x = own.initial_state()
    q, dq = sim._views["q_meas"][0][0], sim._views["dq_meas"][0][0]
    ref = sim._ref
    r = int(ref.index[0])
    qd, dqd, ddqd = ref.q[r], ref.dq[r], ref.ddq[r]
    N, ts = sim.n_samples, sim.sample_time
    with Progress(N, f"{scenario.name} {own.name}", enabled=progress) as bar:
        for k in range(N):
            if sim.done:
                break
            # the controller's inputs are copies (OwnController copies q and dq)
            tau, x, _ = own.step(k * ts, q, dq, (qd[k].copy(), dqd[k].copy(), ddqd[k].copy()), x)
            sim._advance(tau.reshape(1, -1))
            if k % PROGRESS_EVERY == 0:
                bar.set(k)
        bar.set(N)
    result = sim.result(0, controller=label or own.name)
    return dataclasses.replace(result, state_final=final_state(x))
