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

import types
from typing import Any

import numpy as np
from numba import njit

from ftcarm.codegen import provided
from ftcarm.codegen.integrators import DIVERGED, INTERRUPTED, NONFINITE, OK, PROGRESS_EVERY
from ftcarm.codegen.provided import (
    FAULT_STATE,
    GAMMA,
    NJ,
    NL,
    NS,
    TA,
    TC,
    TM,
    arm_values,
    controller_step,
    controller_workspace,
    fault_activity,
    fault_actuator,
    fault_command,
    fault_force,
    fault_instances,
    fault_loaded,
    fault_sensor,
    make_dynamics_workspace,
    make_nominal_workspace,
    nominal_terms,
    plant_dynamics,
)
from ftcarm.errors import SimulationError
from ftcarm.model.kernel_data import LoopData

# fmt: off


def cholesky(A, Lf, inv, ok):
    """Lower Cholesky factor per lane into ``Lf`` (may be ``A``), ``inv = 1 / diag``;
    ``ok[ln]`` cleared where not positive definite.

    Hand-written because LAPACK via ``np.linalg`` costs more in call overhead than a
    4x4 factorization, and this runs 10^5 times per run. The reciprocal diagonal turns
    the divisions of the factorization and of every solve into multiplications: a
    division's latency is about three multiplications', and these chains are what a
    plant step waits on.
    """
    for i in range(NJ):
        for j in range(i + 1):
            for ln in range(NL):
                acc = A[i, j, ln]
                for k in range(j):
                    acc -= Lf[i, k, ln] * Lf[j, k, ln]
                if i == j:
                    if not acc > 0.0:
                        ok[ln] = False
                        acc = 1.0  # any positive value: the lane's step is discarded
                    d = np.sqrt(acc)
                    Lf[i, i, ln] = d
                    inv[i, ln] = 1.0 / d
                else:
                    Lf[i, j, ln] = acc * inv[j, ln]


def cho_solve(Lf, inv, b, x):
    """Solve ``Lf Lf^T x = b`` per lane (``b`` and ``x`` may be the same array)."""
    for i in range(NJ):
        for ln in range(NL):
            acc = b[i, ln]
            for k in range(i):
                acc -= Lf[i, k, ln] * x[k, ln]
            x[i, ln] = acc * inv[i, ln]
    for i in range(NJ - 1, -1, -1):
        for ln in range(NL):
            acc = x[i, ln]
            for k in range(i + 1, NJ):
                acc -= Lf[k, i, ln] * x[k, ln]
            x[i, ln] = acc * inv[i, ln]


def make_step_workspace():
    """Scratch of :func:`rosenbrock_step`: M0, W, M(q_i), the stages, vectors, 1/h."""
    return (np.empty((NJ, NJ, NL)), np.empty((NJ, NJ, NL)), np.empty((NJ, NJ, NL)),
            np.empty((2 * NS, NJ, NL)), np.empty((8, NJ, NL)), np.empty((2, NL)),
            make_dynamics_workspace())


def rosenbrock_step(plant, runs, arm_runs, q, dq, tau_app, act, h, q_out, dq_out, ok, sws):
    """One Rosenbrock-W step per lane, each lane with its own ``h``; ``ok[ln]`` cleared
    where a matrix was not positive definite. Lane ``ln`` is run ``runs[ln]``, its plant
    arm row ``arm_runs[ln]`` (``runs[ln]``, or ``+ B`` with a payload acting)."""
    M0, Wf, Mi, U, vec, inv_h, dws = sws
    F = vec[0]
    D = vec[1]
    qi = vec[2]
    dqi = vec[3]
    fv = vec[4]
    rhs = vec[5]
    inv_w = vec[6]  # 1 / diag of W's factor
    inv_m = vec[7]  # 1 / diag of M(q_i)'s factor
    for ln in range(NL):
        inv_h[0, ln] = 1.0 / (h[ln] * GAMMA)
        inv_h[1, ln] = 1.0 / h[ln]
    for i in range(NS):
        for r in range(NJ):
            for ln in range(NL):
                acc_q = q[r, ln]
                acc_v = dq[r, ln]
                for j in range(i):
                    acc_q += TA[i, j] * U[j, r, ln]
                    acc_v += TA[i, j] * U[NS + j, r, ln]
                qi[r, ln] = acc_q
                dqi[r, ln] = acc_v
        # F = faulty actuators' torque - C dq - G - fault forces; D = the forces' slope
        plant_dynamics(plant.arm, arm_runs, qi, dqi, Mi, F, dws)
        for r in range(NJ):
            for ln in range(NL):
                f, slope = fault_force(plant.faults, runs[ln], act, ln, r, qi[r, ln], dqi[r, ln])
                F[r, ln] = (tau_app[r, ln] - F[r, ln]) - f
                D[r, ln] = slope
        if i == 0:
            for r in range(NJ):
                for c in range(NJ):
                    for ln in range(NL):
                        M0[r, c, ln] = Mi[r, c, ln]
                        Wf[r, c, ln] = Mi[r, c, ln] * inv_h[0, ln]
                for ln in range(NL):
                    Wf[r, r, ln] += D[r, ln]
            cholesky(Wf, Wf, inv_w, ok)
            for r in range(NJ):
                for ln in range(NL):
                    rhs[r, ln] = F[r, ln]  # M0 f_v = F0
        else:
            cholesky(Mi, Mi, inv_m, ok)
            cho_solve(Mi, inv_m, F, fv)
            for r in range(NJ):
                for ln in range(NL):
                    acc = fv[r, ln]
                    for j in range(i):
                        acc += TC[i, j] * inv_h[1, ln] * U[NS + j, r, ln]
                    fv[r, ln] = acc
            for r in range(NJ):
                for ln in range(NL):
                    acc = 0.0
                    for c in range(NJ):
                        acc += M0[r, c, ln] * fv[c, ln]
                    rhs[r, ln] = acc
        cho_solve(Wf, inv_w, rhs, rhs)  # u_v
        for r in range(NJ):
            for ln in range(NL):
                rq = dqi[r, ln]
                for j in range(i):
                    rq += TC[i, j] * inv_h[1, ln] * U[j, r, ln]
                U[NS + i, r, ln] = rhs[r, ln]
                U[i, r, ln] = (h[ln] * GAMMA) * (rq + rhs[r, ln])
    for r in range(NJ):
        for ln in range(NL):
            acc_q = q[r, ln]
            acc_v = dq[r, ln]
            for i in range(NS):
                acc_q += TM[i] * U[i, r, ln]
                acc_v += TM[i] * U[NS + i, r, ln]
            q_out[r, ln] = acc_q
            dq_out[r, ln] = acc_v


def run_chunk(plant, ctrl, sim, ref, out, stop, done, b0, nl):
    """Runs ``b0 .. b0 + nl - 1`` (``nl <= NL``; they share Ts, samples and substeps) in
    lockstep, one per lane; lanes past ``nl`` copy run ``b0`` and are never written.

    Writes every sample of ``out`` for these runs (NaN after a failure), each run's final
    controller state, status, failing sample and joint. ``stop`` is shared with the
    caller: a non-zero ``stop[0]`` ends the runs at the next sample with status
    :data:`INTERRUPTED`; ``done[b]`` counts run b's finished samples (every
    :data:`PROGRESS_EVERY`).
    """
    n_inst = out.faults.shape[2]
    X = ctrl.state0.shape[1]
    ws = LoopData(
        sws=make_step_workspace(), nws=make_nominal_workspace(),
        cw=np.empty(controller_workspace(ctrl.params[b0], X)),
        q=np.empty((NJ, NL)), dq=np.zeros((NJ, NL)), qn=np.empty((NJ, NL)),
        dqn=np.empty((NJ, NL)), tau_l=np.empty((NJ, NL)), tau_app=np.empty((NJ, NL)),
        h=np.ones(NL), act=np.zeros((NL, n_inst), dtype=np.bool_),
        moving=np.zeros(NL, dtype=np.bool_), ok=np.ones(NL, dtype=np.bool_),
        alive=np.zeros(NL, dtype=np.bool_), seg_start=np.empty(NL), seg_end=np.empty(NL),
        fst=np.zeros((NL, max(n_inst, 1), NJ, FAULT_STATE)),
        qs=np.empty(NJ), dqs=np.empty(NJ), qm=np.empty(NJ), dqm=np.empty(NJ), tau=np.empty(NJ),
        M=np.empty((NJ, NJ)), C=np.empty((NJ, NJ)), G=np.empty(NJ),
        x=np.empty((NL, X)), x_next=np.empty(X),
        runs=np.empty(NL, dtype=np.int64), arm_runs=np.empty(NL, dtype=np.int64),
    )
    run_lanes(plant, ctrl, sim, ref, out, stop, done, b0, nl, ws)


def run_lanes(plant, ctrl, sim, ref, out, stop, done, b0, nl, ws):
    """:func:`run_chunk`'s loop, on the :class:`~ftcarm.model.kernel_data.LoopData` ``ws`` it
    allocated.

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
    ts = sim.ts[b0]
    n_samples = sim.n_samples[b0]
    substeps = sim.substeps[b0]
    n_inst = out.faults.shape[2]
    X = ctrl.state0.shape[1]
    sws, nws, cw = ws.sws, ws.nws, ws.cw  # what each array holds: ftcarm.model.kernel_data.LoopData
    q, dq, qn, dqn, tau_l, tau_app = ws.q, ws.dq, ws.qn, ws.dqn, ws.tau_l, ws.tau_app
    h, act, moving, ok, alive = ws.h, ws.act, ws.moving, ws.ok, ws.alive
    seg_start, seg_end, fst = ws.seg_start, ws.seg_end, ws.fst
    qs, dqs, qm, dqm, tau, M, C, G = ws.qs, ws.dqs, ws.qm, ws.dqm, ws.tau, ws.M, ws.C, ws.G
    x, x_next, runs, arm_runs = ws.x, ws.x_next, ws.runs, ws.arm_runs
    sensed = out.q_meas.shape[1] > 0  # sensor faults present: log what the controller saw
    B = plant.tau_max.shape[0]
    for ln in range(NL):
        b = b0 + min(ln, nl - 1)
        runs[ln] = b
        arm_runs[ln] = b
        for i in range(NJ):
            q[i, ln] = ref.q[ref.index[b], 0, i]
        for j in range(X):
            x[ln, j] = ctrl.state0[b, j]
    for ln in range(nl):
        b = b0 + ln
        alive[ln] = True
        out.status[b] = OK
        out.fail_k[b] = n_samples - 1
        out.fail_joint[b] = -1
    for k in range(n_samples):
        t = k * ts
        if stop[0] != 0:
            for ln in range(nl):
                if alive[ln]:
                    out.status[b0 + ln] = INTERRUPTED
                    out.fail_k[b0 + ln] = k
                    alive[ln] = False
            break
        if k % PROGRESS_EVERY == 0:
            for ln in range(nl):
                done[b0 + ln] = k
        # --- per lane: check the state, sample the controller, log
        for ln in range(nl):
            if not alive[ln]:
                continue
            b = b0 + ln
            r = ref.index[b]
            for i in range(NJ):
                qs[i] = q[i, ln]
                dqs[i] = dq[i, ln]
            for i in range(NJ):
                if not (np.isfinite(qs[i]) and np.isfinite(dqs[i])):
                    out.status[b] = NONFINITE
                    out.fail_joint[b] = i
                    break
                if abs(dqs[i]) > sim.max_speed[b] or abs(qs[i] - ref.q[r, k, i]) > sim.max_error[b]:
                    out.status[b] = DIVERGED
                    out.fail_joint[b] = i
                    break
            if out.status[b] != OK:
                out.fail_k[b] = k
                alive[ln] = False
                continue
            fault_activity(plant, b, t, act, ln)
            for i in range(NJ):  # what the controller measures (the true state if no sensor fault)
                qm[i], dqm[i] = fault_sensor(plant.faults, b, act, ln, i, t, qs[i], dqs[i], k, fst)
            nominal_terms(arm_values(ctrl.nom, b), qm, dqm, M, C, G, nws)
            controller_step(ctrl.params[b], x[ln], ts, t, qm, dqm, ref.q[r, k], ref.dq[r, k],
                            ref.ddq[r, k], M, C, G, tau, x_next, out.signals[b, k], cw)
            for j in range(X):
                x[ln, j] = x_next[j]
            for g in range(n_inst):
                out.faults[b, k, g] = 1 if act[ln, g] else 0
            for i in range(NJ):
                out.q[b, k, i] = qs[i]
                out.dq[b, k, i] = dqs[i]
                if sensed:
                    out.q_meas[b, k, i] = qm[i]
                    out.dq_meas[b, k, i] = dqm[i]
                out.tau[b, k, i] = tau[i]
                lim = plant.tau_max[b, i]
                u = fault_command(plant.faults, b, act, ln, i, t, tau[i], fst)
                u = min(max(u, -lim), lim)  # the drive's limit (u itself if inf)
                tau_l[i, ln] = u
                # lumped uncertainty, eq. (2): M q'' + C q' + G = tau - d, at t_k+
                f, _slope = fault_force(plant.faults, b, act, ln, i, qs[i], dqs[i])
                applied = fault_actuator(plant.faults, b, act, ln, i, t, u, fst)
                out.d[b, k, i] = f - (applied - tau[i])
        if k == n_samples - 1:
            break
        # --- hold tau over [t, t + ts), split at the fault onsets and ends inside it
        t_end = (k + 1) * ts
        for ln in range(NL):
            seg_start[ln] = t
        while True:
            any_moving = False
            for ln in range(NL):
                b = runs[ln]
                moving[ln] = alive[ln] and seg_start[ln] < t_end
                if not moving[ln]:
                    h[ln] = 1.0  # any finite step: the lane's results are discarded
                    continue
                any_moving = True
                s0 = seg_start[ln]
                e = t_end
                for j in range(plant.events.shape[1]):
                    ev = plant.events[b, j]
                    if s0 < ev < e:
                        e = ev
                seg_end[ln] = e
                fault_activity(plant, b, s0, act, ln)
                arm_runs[ln] = b + B if fault_loaded(plant.faults, act, ln) else b
                for i in range(NJ):
                    tau_app[i, ln] = fault_actuator(plant.faults, b, act, ln, i, s0, tau_l[i, ln],
                                                    fst)
                h[ln] = (e - s0) / substeps
            if not any_moving:
                break
            for _ in range(substeps):
                for ln in range(NL):
                    ok[ln] = True
                rosenbrock_step(plant, runs, arm_runs, q, dq, tau_app, act, h, qn, dqn, ok, sws)
                for ln in range(NL):
                    if not moving[ln]:
                        continue
                    if ok[ln]:
                        for i in range(NJ):
                            q[i, ln] = qn[i, ln]
                            dq[i, ln] = dqn[i, ln]
                    else:
                        b = b0 + ln
                        out.status[b] = NONFINITE
                        out.fail_k[b] = k + 1
                        out.fail_joint[b] = 0
                        alive[ln] = False
                        moving[ln] = False
            for ln in range(NL):
                if moving[ln]:
                    seg_start[ln] = seg_end[ln]
    for ln in range(nl):
        b = b0 + ln
        for j in range(X):
            out.state[b, j] = x[ln, j]
        if out.status[b] != OK:
            for kk in range(out.fail_k[b], n_samples):
                for i in range(NJ):
                    out.q[b, kk, i] = np.nan
                    out.dq[b, kk, i] = np.nan
                    out.tau[b, kk, i] = np.nan
                    out.d[b, kk, i] = np.nan
                for si in range(out.signals.shape[2]):
                    for i in range(NJ):
                        out.signals[b, kk, si, i] = np.nan
                if sensed:
                    for i in range(NJ):
                        out.q_meas[b, kk, i] = np.nan
                        out.dq_meas[b, kk, i] = np.nan
        else:
            done[b] = n_samples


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
    ("run_chunk", "nogil"),
    ("run_lanes", "nonrt"),
    ("controller_sample", ""),
    ("plant_hold", ""),
    ("plant_sample", ""),
)
"""The template's pieces, each with how it is compiled: ``inline`` (Numba-level, into its
one caller), ``nogil`` (the entry point, run in threads of the caller's:
:func:`ftcarm.sim.simulator.run_chunks`) or ``nonrt`` (also without Numba's reference
counting: it must not allocate)."""

_COMPILED: dict[str, dict[str, Any]] = {
    "inline": {"inline": "always"},
    "nogil": {"nogil": True},
    "nonrt": {"nogil": True, "_nrt": False},
    "": {},
}

_OWN = {"np": np, "LoopData": LoopData, "OK": OK, "DIVERGED": DIVERGED, "NONFINITE": NONFINITE,
        "INTERRUPTED": INTERRUPTED, "PROGRESS_EVERY": PROGRESS_EVERY}  # fmt: skip
"""The names the pieces read that the template brings itself (added to a kernel module)."""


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
    for name, how in PIECES:
        fn = globals()[name]
        code = fn.__code__.replace(co_filename=where)
        piece = types.FunctionType(code, namespace, name, fn.__defaults__)
        piece.__doc__ = fn.__doc__
        namespace[name] = jit(cache=True, **_COMPILED[how])(piece)
