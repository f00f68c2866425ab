"""Simulation of one scenario (or a batch) under one controller.

``simulate(scenario, controller="smc_rbf") -> SimResult``. The loop itself is
compiled (:func:`ftcarm._loop.run_loop`); this module turns the scenario into
arrays before it and wraps the logs after it. Time is on axis 0 of every log.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from . import _codegen, _loop, limits
from .arm import Arm
from .controllers import arm_tuple, controller_arrays
from .faults import fault_arrays
from .feedback import Progress
from .metrics import Phase, rmse, rmse_table
from .reference import JointReference, joint_reference

Array = NDArray[np.float64]

STATUS_TEXT = {
    _loop.OK: "ok",
    _loop.DIVERGED: "diverged",
    _loop.NONFINITE: "non-finite state",
    _loop.INTERRUPTED: "interrupted",
}
KERNEL_THREAD = "ftcarm-kernel"


@dataclass
class SimResult:
    """Logs of one run at the controller samples; time on axis 0.

    ``q, dq, q_ref, tau, d, d_hat, s`` are (N, n): joint angles and rates,
    reference, commanded torque, lumped uncertainty d_t (eq. 2), its RBF
    estimate D̂, and the sliding variable. SI units, radians.
    """

    scenario: str
    controller: str
    t: Array
    q: Array
    dq: Array
    q_ref: Array
    dq_ref: Array
    tau: Array
    d: Array
    d_hat: Array
    s: Array
    W_final: Array
    success: bool
    message: str
    phases: tuple[Phase, ...] = field(default=())
    status: str = "ok"  # "ok", "diverged" or "non-finite state"

    @property
    def error(self) -> Array:
        """Tracking error ``e = q - q_ref`` (N, n), radians."""
        return self.q - self.q_ref

    @property
    def estimation_error(self) -> Array:
        """``d_t - D̂`` (N, n), N·m."""
        return self.d - self.d_hat

    def rmse(self, degrees: bool = True, t0: float | None = None, t1: float | None = None) -> Array:
        """RMSE per joint, eq. (31), over the samples in ``[t0, t1)`` (all by default).

        The last phase of a run includes its final sample, so the phases of the
        paper, ``[0,10), [10,20), [20,30]``, together cover every sample once.
        """
        return rmse(self.t, self.error, t0, t1, degrees=degrees)

    def summary(self) -> dict[str, Any]:
        return rmse_table(self.t, self.error, self.phases)

    def plot(self, **kw: Any) -> Any:
        """Figure of tracking, error, estimate and torques (see :mod:`ftcarm.plots`)."""
        from .plots import plot_result

        return plot_result(self, **kw)


@functools.lru_cache(maxsize=64)
def _reference_cached(
    arm: Arm, reference: Any, ts: float, n_samples: int
) -> tuple[JointReference, tuple[Array, Array]]:
    """The joint reference and its per-joint range (for spread RBF centres), computed once
    for the runs of a sweep that share them."""
    t = np.arange(n_samples) * ts
    ref = joint_reference(arm, reference, t)
    return ref, (ref.q.min(axis=0), ref.q.max(axis=0))


def sample_count(duration: float, ts: float) -> int:
    """Number of controller samples t = 0, Ts, ..., duration."""
    return round(duration / ts) + 1


def snap_to_samples(t_on: float, ts: float) -> float:
    """An onset within 1e-9 Ts of a sample instant is put exactly on it (k * Ts)."""
    if not np.isfinite(t_on):
        return t_on
    k = round(t_on / ts)
    return k * ts if abs(t_on / ts - k) < 1e-9 else t_on


@dataclass
class _Inputs:
    """One run's inputs for the compiled loop (everything but the output buffers)."""

    plant: tuple[Array, ...]
    nom: tuple[Array, ...]
    ref: JointReference
    ts: float
    n_samples: int
    substeps: int
    faults: tuple[float, Array, Array, Array, float, Array]
    ctrl: tuple[Any, ...]
    limits: tuple[float, float]
    integrator: str

    @property
    def size(self) -> limits.RunSize:
        """What the run's cost depends on (:mod:`ftcarm.limits`)."""
        return limits.RunSize(self.n_samples, self.ref.q.shape[1], self.substeps,
                              self.ctrl[3].shape[1])  # fmt: skip

    @property
    def structure(self) -> tuple[_codegen.Structure, _codegen.Structure]:
        """The plant's and the nominal arm's structures: which generated kernels run this."""
        return tuple(  # type: ignore[return-value]
            _codegen.structure_of(dh, mass, com, inertia, gvec)
            for dh, mass, com, inertia, _armature, gvec in (self.plant, self.nom)
        )


def _inputs(scenario: Any, controller: str) -> _Inputs:
    sc = scenario
    if controller not in sc.controllers:
        known = ", ".join(sc.controllers)
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r} (it has {known})")
    sim = sc.simulation
    ts = sim.sample_time
    n_samples = sample_count(sim.duration, ts)
    nominal: Arm = sc.arm
    ref, q_range = _reference_cached(nominal, sc.reference, ts, n_samples)
    n = nominal.n
    fa = fault_arrays(sc.faults, n)
    ca = controller_arrays(sc.controllers[controller], n, q_range, sc.seed)
    return _Inputs(
        plant=arm_tuple(sc.plant_arm), nom=arm_tuple(nominal), ref=ref, ts=ts,
        n_samples=n_samples, substeps=sim.substeps,
        faults=(snap_to_samples(fa.fric_onset, ts), fa.b, fa.c, fa.psi,
                snap_to_samples(fa.eff_onset, ts), fa.alpha),
        ctrl=(ca.lam, ca.k, ca.eta, np.ascontiguousarray(ca.mu1.T),
              np.ascontiguousarray(ca.mu2.T), ca.width, ca.gain, ca.leak, ca.law_sign, ca.W0),
        limits=(sim.max_speed, sim.max_error), integrator=sim.integrator,
    )  # fmt: skip


def _message(controller: str, status: int, k_fail: int, joint: int, inp: _Inputs) -> str:
    if status == _loop.OK:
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


def simulate(scenario: Any, controller: str = "smc_rbf", progress: bool = False) -> SimResult:
    """Run ``scenario`` (a :class:`~ftcarm.scenario.Scenario`) under one of its controllers.

    ``progress``: show progress on stderr (:mod:`ftcarm.feedback`). Ctrl-C stops
    the compiled run within a sample and raises KeyboardInterrupt.
    """
    inp = _inputs(scenario, controller)
    n = inp.ref.q.shape[1]
    logs = {k: np.empty((inp.n_samples, n)) for k in LOGS}
    *ctrl, W0 = inp.ctrl
    W = W0.copy()
    mod = _codegen.kernels(*inp.structure)
    _codegen.announce_compile(mod, "run_loop")
    args = (
        inp.plant, inp.nom, inp.ts, inp.n_samples, inp.substeps,
        inp.ref.q, inp.ref.dq, inp.ref.ddq, inp.ref.q[0].copy(), np.zeros(n),
        *inp.faults, *ctrl, *inp.limits, *_loop.TABLEAUS[inp.integrator],
        *(logs[k] for k in LOGS), W,
    )  # fmt: skip
    with Progress(inp.n_samples, f"{scenario.name} {controller}", enabled=progress) as bar:
        short = inp.size.seconds() < INLINE_SECONDS and mod.run_loop.signatures
        status, k_fail, joint = run_kernel(mod.run_loop, args, 1, on_done=bar.set, inline=short)
    return SimResult(
        scenario=scenario.name, controller=controller, t=inp.ref.t, q_ref=inp.ref.q,
        dq_ref=inp.ref.dq, W_final=W, success=status == _loop.OK,
        message=_message(controller, status, k_fail, joint, inp), phases=scenario.phases(),
        status=STATUS_TEXT[int(status)], **logs,
    )  # fmt: skip


def simulate_batch(
    scenarios: Any, controller: str = "smc_rbf", lanes: int = DEFAULT_LANES, progress: bool = False
) -> list[SimResult]:
    """Run many scenarios under one controller name in one compiled, parallel call.

    The scenarios may differ in any parameter (faults, friction, gains, Ts,
    mass scale); runs are grouped by what must match inside one kernel call
    (arm size, neuron count, integrator; with lanes also Ts, duration and
    substeps) and padded to the longest run. With ``lanes > 0`` each group runs
    ``lanes`` scenarios in lockstep, one per SIMD lane (:mod:`ftcarm._lanes`);
    ``lanes=0`` runs them one by one, in parallel over the cores. Either way
    the results come back in input order and equal :func:`simulate`'s, bit
    for bit. ``progress`` and Ctrl-C: as in :func:`simulate`.
    """
    if lanes < 0:
        raise ValueError(f"lanes must be >= 0, got {lanes}")
    scenarios = list(scenarios)
    inputs = [_inputs(sc, controller) for sc in scenarios]
    results: list[SimResult | None] = [None] * len(scenarios)
    groups: dict[tuple, list[int]] = {}
    for i, inp in enumerate(inputs):
        key: tuple = (inp.structure, inp.ctrl[3].shape[1], inp.integrator)
        if lanes:
            key += (inp.ts, inp.n_samples, inp.substeps)
        groups.setdefault(key, []).append(i)
    total = sum(inp.n_samples for inp in inputs)
    bar = Progress(total, f"batch of {len(inputs)} {controller}", enabled=progress)
    with bar:
        for key, idx in groups.items():
            batch = [inputs[i] for i in idx]
            before = bar.count
            status, fail_k, fail_joint, W, logs = _run_group(batch, key[0], key[2], lanes, bar)
            bar.set(before + sum(b.n_samples for b in batch))
            for j, i in enumerate(idx):
                inp, k = batch[j], batch[j].n_samples
                results[i] = SimResult(
                    scenario=scenarios[i].name, controller=controller, t=inp.ref.t,
                    q_ref=inp.ref.q, dq_ref=inp.ref.dq, W_final=W[j],
                    success=status[j] == _loop.OK,
                    message=_message(controller, status[j], fail_k[j], fail_joint[j], inp),
                    phases=scenarios[i].phases(), status=STATUS_TEXT[int(status[j])],
                    **{name: logs[name][j, :k] for name in LOGS},
                )  # fmt: skip
    return [r for r in results if r is not None]


def _stack(batch: list[_Inputs], get: Any) -> Array:
    return np.ascontiguousarray(np.stack([get(b) for b in batch]))


def _references(batch: list[_Inputs]) -> tuple[Array, Array, Array, Array]:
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
    return out[0], out[1], out[2], ref


def _run_group(
    batch: list[_Inputs],
    structure: tuple[_codegen.Structure, ...],
    integrator: str,
    lanes: int = 0,
    progress: Progress | None = None,
) -> tuple[Any, ...]:
    """One compiled call over runs of one plant structure: :func:`ftcarm._loop.run_batch`,
    or with ``lanes > 0`` :func:`ftcarm._lanes.run_batch_lanes` (runs must then share
    Ts, duration and substeps), from that structure's kernels (:mod:`ftcarm._codegen`)."""
    B = len(batch)
    N = max(b.n_samples for b in batch)
    n = batch[0].ref.q.shape[1]
    plant = tuple(_stack(batch, lambda b, k=k: b.plant[k]) for k in range(6))
    nom = tuple(_stack(batch, lambda b, k=k: b.nom[k]) for k in range(6))
    faults = [_stack(batch, lambda b, k=k: b.faults[k]) for k in range(6)]
    ctrl = [_stack(batch, lambda b, k=k: b.ctrl[k]) for k in range(10)]
    W = ctrl.pop()
    # Not NaN-filled: the kernels write every sample of a run (NaN after a failure), and
    # only a run's own samples are read back.
    logs = {k: np.empty((B, N, n)) for k in LOGS}
    status = np.zeros(B, dtype=np.int64)
    fail_k = np.zeros(B, dtype=np.int64)
    fail_joint = np.zeros(B, dtype=np.int64)
    mod = _codegen.kernels(*structure)
    name, extra = ("run_batch_lanes", (lanes,)) if lanes > 0 else ("run_batch", ())
    _codegen.announce_compile(mod, name)
    args = (
        plant, nom, _stack(batch, lambda b: b.ts), _stack(batch, lambda b: b.n_samples),
        _stack(batch, lambda b: b.substeps), *_references(batch), *faults, *ctrl,
        _stack(batch, lambda b: b.limits[0]), _stack(batch, lambda b: b.limits[1]),
        *_loop.TABLEAUS[integrator], *(logs[k] for k in LOGS), W, status, fail_k, fail_joint,
    )  # fmt: skip
    on_done = None
    if progress is not None:
        base = progress.count  # this group's samples count on top of the groups before it

        def on_done(count: int) -> None:
            progress.set(base + count)

    run_kernel(getattr(mod, name), args, B, extra, on_done)
    return status, fail_k, fail_joint, W, logs
