"""The closed loop, written once for a single run and for lanes of runs in lockstep.

Sampled-data semantics (docs/paper.md §3.6, docs/integrator.md §2), with ``t_k = k Ts``,
``k = 0..N``:

    y_k           = sensor faults(q(t_k), dq(t_k))          (what the controller measures)
    tau_k         = controller(t_k, y_k, ref_k, state_k)
    state_{k+1}   = the controller's state update
    u(t)          = sat(command faults(tau_k))  for t in [t_k, t_{k+1})   (zero-order hold)
    plant         M q'' + C q' + G + sum of fault forces(q, q') = actuator faults(u(t))

``sat`` clips each joint's commanded torque to its actuator limit (``PlantModel.tau_max``,
inf where there is none): the drive limits the command, and an actuator fault acts on
what the drive delivers.

A fault instance acts for ``onset <= t < end``; a hold interval that contains an onset
or an end is split there, so they need not fall on samples.

The plant is integrated over each hold interval with ``substeps`` steps of a
Rosenbrock W-method (:data:`ftcarm.codegen.integrators.TABLEAUS`: ROSW2 by default, Verwer et al.
1999, gamma = 1 + 1/√2; or ROS34PW2) whose W matrix carries only the stiff Jacobian of the
fault forces in q' (for friction ``D = diag(b + c/psi · sech²(dq/psi))``). ROSW2 is
second order for any W and L-stable for the exact one, so the stiff tanh friction
(slope up to 2000 N·m·s/rad) costs no step-size limit. docs/integrator.md has the
convergence study that picked the default (10 substeps, 1 ms; 40 for the tree scenarios).

**A template.** The functions below (:data:`PIECES`) are compiled in a generated kernel
module, not here: they call what that module defines for its run's parts, declared in
:mod:`ftcarm.codegen.provided` (imported here as placeholders):

- ``NJ`` joints, ``NL`` lanes, ``NS`` stages and the tableau ``TA, TC, TM, GAMMA``, as
  constants, so that every joint, lane and stage loop has a compile-time trip count;
- ``plant_dynamics(arm, runs, q, dq, M, h, ws)``: M and ``C dq + G`` of every lane
  (generated straight-line code, for a tree arm in a module of its own called lane by
  lane; without it the generic kernels of :mod:`ftcarm.dynamics.dh` or
  :mod:`ftcarm.dynamics.rnea`'s CRBA and RNEA, lane by lane);
- ``nominal_terms(nom, q, dq, M, C, G, ws)``: what the controller needs of its arm, and
  ``arm_values(arms, b)``: run b's arm as the tuple ``nominal_terms`` takes;
- ``controller_step`` and ``controller_workspace``: the controller component's compiled
  law on its flat parameters, state and scratch, unpacked into the named views its spec's
  ``layout`` declares, and the scratch size (:mod:`ftcarm.components.controllers`);
- ``fault_activity``, ``fault_force``, ``fault_actuator``, ``fault_command``,
  ``fault_sensor`` and ``fault_loaded``: the fault components present
  (:mod:`ftcarm.components.faults`), dispatched at generation, not per step; ``FAULT_STATE`` floats
  of memory per instance and joint.

Arrays are lane-major, the lane last: ``q[joint, lane]``. With ``NL = 1`` (a single run)
the lane loops vanish at compile time and the code is the scalar loop; with ``NL = 32``
the same lines run 32 runs side by side and the lane loops vectorize. A lane's results
equal the single run's bit for bit (tests/test_lanes.py): the operations per lane are the
same lines.

The four inputs of a run (:mod:`ftcarm.model.kernel_data`): ``PlantModel`` (the plant arm and the
fault instances, packed per kind), ``ControllerModel`` (the nominal arm, the packed
parameters and the initial state), ``Settings`` (sample time, samples, substeps, limits)
and ``Reference``; the kernel writes ``Outputs``. Every array has a leading run axis.
"""

from __future__ import annotations

import os
import types
from typing import Any

import numpy as np
from numba import njit

from ftcarm.codegen import lanes, provided, rosenbrock
from ftcarm.codegen.integrators import DIVERGED, INTERRUPTED, NONFINITE, OK, PROGRESS_EVERY
from ftcarm.codegen.lanes import (
    lanes_apply,
    lanes_begin,
    lanes_control,
    lanes_finish,
    lanes_hold,
    lanes_observe,
    loop_data,
)
from ftcarm.codegen.provided import (
    FAULT_STATE,
    NJ,
    NL,
    controller_step,
    controller_workspace,
    fault_activity,
    fault_actuator,
    fault_instances,
    fault_loaded,
    make_nominal_workspace,
    nominal_terms,
)
from ftcarm.codegen.rosenbrock import make_step_workspace, rosenbrock_step
from ftcarm.errors import SimulationError
from ftcarm.model.kernel_data import LoopData

# fmt: off


def run_chunk(plant, ctrl, sim, ref, out, stop, done, b0, nl):
    """Runs ``b0 .. b0 + nl - 1`` (``nl <= NL``; they share Ts, samples and substeps) in
    lockstep, one per lane; lanes past ``nl`` copy run ``b0`` and are never written.

    Writes every sample of ``out`` for these runs (NaN after a failure), each run's final
    controller state, status, failing sample and joint. ``stop`` is shared with the
    caller: a non-zero ``stop[0]`` ends the runs at the next sample with status
    :data:`INTERRUPTED`; ``done[b]`` counts run b's finished samples (every
    :data:`PROGRESS_EVERY`).
    """
    run_lanes(plant, ctrl, sim, ref, out, stop, done, b0, nl, loop_data(ctrl, out, b0))


def run_lanes(plant, ctrl, sim, ref, out, stop, done, b0, nl, ws):
    """:func:`run_chunk`'s loop, on the :class:`~ftcarm.model.kernel_data.LoopData` ``ws`` it
    allocated: at each sample :func:`lanes_observe`, :func:`lanes_control`,
    :func:`lanes_apply`, then :func:`lanes_hold` to the next (the pieces a
    :class:`ftcarm.sim.stepping.Simulation` calls one sample at a time).

    Compiled without Numba's reference counting (``_nrt=False``): every array here is
    owned by the caller for the whole call, and nothing is allocated, so the counts
    would only add atomic increments and decrements around each view and tuple the
    inlined pieces bind, dozens per plant step; they took ~40 % of a paper run
    (perf: ``NRT_incref`` / ``NRT_decref``), and each is a full memory barrier that
    also stalls the arithmetic around it. A function called from here and not inlined
    inherits the flag when first compiled here, so none may allocate or return an array:
    the dynamics' ``*_ws`` kernels, ``gravity_ws`` and the controllers' steps, each
    compiled with ``_nrt=False`` itself.
    """
    n_samples = sim.n_samples[b0]
    lanes_begin(plant, ctrl, sim, ref, out, b0, nl, ws)
    for k in range(n_samples):
        if stop[0] != 0:
            for ln in range(nl):
                if ws.alive[ln]:
                    out.status[b0 + ln] = INTERRUPTED
                    out.fail_k[b0 + ln] = k
                    ws.alive[ln] = False
            break
        if k % PROGRESS_EVERY == 0:
            for ln in range(nl):
                done[b0 + ln] = k
        lanes_observe(plant, sim, ref, out, b0, nl, k, ws)
        lanes_control(ctrl, sim, ref, out, b0, nl, k, ws)
        lanes_apply(plant, sim, out, b0, nl, k, ws)
        if k == n_samples - 1:
            break
        lanes_hold(plant, sim, out, b0, nl, k, ws)
    lanes_finish(sim, out, b0, nl, ws)
    for ln in range(nl):
        if out.status[b0 + ln] == OK:
            done[b0 + ln] = n_samples


def controller_sample(nom, params, x, ts, t, q, dq, qd, dqd, ddqd, tau, x_next, signals):
    """One controller sample from Python (:meth:`ftcarm.sim.controller.Controller.step`):
    the nominal terms and the law, exactly as :func:`run_chunk` calls them. Returns 0, or,
    computing nothing, 1 + the index of the first of ``t, q, dq, qd, dqd, ddqd, x`` that
    holds a NaN or an infinity (checked here: ~20 ns, where NumPy needed ~2.5 µs)."""
    if not np.isfinite(t):
        return 1
    if not np.all(np.isfinite(q)):  # each array on its own: their types may differ
        return 2
    if not np.all(np.isfinite(dq)):
        return 3
    if not np.all(np.isfinite(qd)):
        return 4
    if not np.all(np.isfinite(dqd)):
        return 5
    if not np.all(np.isfinite(ddqd)):
        return 6
    if not np.all(np.isfinite(x)):
        return 7
    M = np.empty((NJ, NJ))
    C = np.empty((NJ, NJ))
    G = np.empty(NJ)
    nominal_terms(nom, q, dq, M, C, G, make_nominal_workspace())
    cw = np.empty(controller_workspace(params, x.shape[0]))
    controller_step(params, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, cw)
    return 0


def plant_sample(plant, q, dq, tau, t, h, q_out, dq_out):
    """One plant step of one run from Python (tests, benchmarks): the faults active at
    ``t`` act on ``tau`` (clipped to the limits) held over ``h``; False where a matrix was
    not positive definite."""
    return plant_hold(plant, q, dq, tau, t, h, 1, q_out, dq_out)


def plant_hold(plant, q, dq, tau, t, h, steps, q_out, dq_out):
    """``steps`` plant steps of ``h`` of one run from Python, in one call (the Python
    sampled loop's :class:`ftcarm.sim.simulator.CompiledPlant`): the faults active at
    ``t`` act on ``tau`` (clipped to the limits) held over all of them, as ``steps`` calls
    of :func:`plant_sample` would; False where a matrix was not positive definite (the
    state then the last step's)."""
    n_inst = fault_instances(plant.faults)
    act = np.zeros((NL, n_inst), dtype=np.bool_)
    fault_activity(plant, 0, t, act, 0)
    fst = np.zeros((NL, max(n_inst, 1), NJ, FAULT_STATE))
    qq = np.empty((NJ, NL))
    dd = np.empty((NJ, NL))
    ta = np.empty((NJ, NL))
    for i in range(NJ):
        for ln in range(NL):
            qq[i, ln] = q[i]
            dd[i, ln] = dq[i]
            lim = plant.tau_max[0, i]
            u = min(max(tau[i], -lim), lim)
            ta[i, ln] = fault_actuator(plant.faults, 0, act, 0, i, t, u, fst)
    hh = np.full(NL, h)
    ok = np.ones(NL, dtype=np.bool_)
    qn = np.empty((NJ, NL))
    dqn = np.empty((NJ, NL))
    runs = np.zeros(NL, dtype=np.int64)
    arm_runs = np.full(NL, 1 if fault_loaded(plant.faults, act, 0) else 0, dtype=np.int64)
    ws = make_step_workspace()
    for _ in range(steps):
        rosenbrock_step(plant, runs, arm_runs, qq, dd, ta, act, hh, qn, dqn, ok, ws)
        qq, qn = qn, qq  # the step's result is the next one's start
        dd, dqn = dqn, dd
        if not ok[0]:
            break
    for i in range(NJ):
        q_out[i] = qq[i, 0]
        dq_out[i] = dd[i, 0]
    return ok[0]


# fmt: on

PIECES = (
    ("cholesky", "inline"),
    ("cho_solve", "inline"),
    ("make_step_workspace", "inline"),
    ("rosenbrock_step", "inline"),
    ("loop_data", "inline"),
    ("lanes_begin", "inline"),
    ("lanes_observe", "inline"),
    ("lanes_control", "inline"),
    ("lanes_apply", "inline"),
    ("lanes_hold", "inline"),
    ("lanes_finish", "inline"),
    ("lanes_alive", "inline"),
    ("run_chunk", "nogil"),
    ("run_lanes", "nonrt"),
    ("stepper_data", ""),
    ("stepper_reset", "nonrt"),
    ("stepper_step", "nonrt"),
    ("controller_sample", ""),
    ("plant_hold", ""),
    ("plant_sample", ""),
)
"""The template's pieces, each with how it is compiled: ``inline`` (Numba-level, into its
one caller), ``nogil`` (the entry point, run in threads of the caller's:
:func:`ftcarm.sim.simulator.run_chunks`) or ``nonrt`` (also without Numba's reference
counting: it must not allocate)."""

SOURCES: dict[str, Any] = {
    name: fn
    for mod in (rosenbrock, lanes)
    for name, fn in vars(mod).items()
    if isinstance(fn, types.FunctionType) and fn.__module__ == mod.__name__
}
"""Every piece's plain-Python source by name: those of the plant step
(:mod:`ftcarm.codegen.rosenbrock`) and of one sample (:mod:`ftcarm.codegen.lanes`), then
the template's own (added below)."""

SEPARATE_STEP = "FTCARM_SEPARATE_PLANT_STEP"
"""Set to ``1``, the plant step (``rosenbrock_step``) is compiled as a function of its own
instead of inline into each sample: the same arithmetic, so the same results bit for bit
(IEEE semantics either way, no fast-math), less compile time, more run time.
``python benchmarks/bench_compile.py`` on the 2-core AMD EPYC VM, 2026-12-22, one module's
first run from an empty kernel cache, inline -> separate: paper SMC-RBFNN 27.8 -> 18.9 s
at -O1, 27.5 -> 18.8 s at -O3, run 7.7 -> 8.6 µs per sample at -O3; panda-faults 30.7 ->
28.8 s at -O1, 34.7 -> 22.9 s at -O3, run 84 -> 100 µs per sample. (Inlining makes Numba
copy the step's IR, with its scope, into each caller: ~8 of a paper module's 25 s.) Users
keep the inlined step; the test suite, which compiles ~30 modules and runs each briefly,
sets it (tests/conftest.py)."""

_COMPILED: dict[str, dict[str, Any]] = {
    "inline": {"inline": "always"},
    "nogil": {"nogil": True},
    "nonrt": {"nogil": True, "_nrt": False},
    "": {},
}

_OWN = {"np": np, "LoopData": LoopData, "OK": OK, "DIVERGED": DIVERGED, "NONFINITE": NONFINITE,
        "INTERRUPTED": INTERRUPTED, "PROGRESS_EVERY": PROGRESS_EVERY}  # fmt: skip
"""The names the pieces read that the template brings itself (added to a kernel module)."""


SOURCES.update((name, globals()[name]) for name, _ in PIECES if name in globals())


class KernelModuleError(SimulationError):
    """A kernel module that does not provide what the template needs (a generated file
    edited, or written by another version under the same name)."""


def instantiate(namespace: dict[str, Any], jit: Any = njit) -> None:
    """Compile the template's :data:`PIECES` with ``jit`` (Numba's ``njit``; the module's own,
    which a benchmark replaces to run the module as Python) in a generated kernel module,
    whose globals are ``namespace`` (it ends with ``instantiate(globals(), njit)``).

    The module is first held to :mod:`ftcarm.codegen.provided` (a clear error if it lacks
    a name or a function takes other arguments). Each piece then becomes a Numba function
    of the module: the template's code, run with the module's names (Numba resolves a
    function's globals when it compiles it, so the pieces call the module's definitions
    and inline them as if written there), and filed under the module's file, so that
    Numba caches it beside the module, one cache per kernel module. Numba's messages
    about a piece therefore name the module's file at the template's line numbers.
    """
    where = namespace.get("__file__", "a kernel module")
    problems = provided.missing(namespace)
    for name, value in _OWN.items():
        if namespace.setdefault(name, value) is not value:
            problems.append(f"{name} is not the template's")
    if problems:
        raise KernelModuleError(
            f"{where}: {'; '.join(problems)} (not what the loop template needs: "
            "`ftcarm cache clear` removes stale kernel modules)"
        )
    separate = os.environ.get(SEPARATE_STEP, "") == "1"
    for name, how in PIECES:
        if separate and name == "rosenbrock_step":
            how = ""
        fn = SOURCES[name]
        code = fn.__code__.replace(co_filename=where)
        piece = types.FunctionType(code, namespace, name, fn.__defaults__)
        piece.__doc__ = fn.__doc__
        namespace[name] = jit(cache=True, **_COMPILED[how])(piece)
