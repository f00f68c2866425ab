"""One sample of the compiled loop, in the pieces that the whole run and a stepped run
share: :func:`lanes_observe` (the state checked, the faults acting, what the controller
measures), :func:`lanes_control` (the controller's law), :func:`lanes_apply` (the
command faults, the drive's limit, the logs) and :func:`lanes_hold` (the plant held to the
next sample); :func:`lanes_begin` and :func:`lanes_finish` around a run.

The template's ``run_lanes`` calls them in that order at every sample
(:mod:`ftcarm.codegen.template`); ``stepper_reset`` and ``stepper_step`` call them one
sample at a time from Python (:class:`ftcarm.sim.stepping.Simulation`). Both are compiled
in each generated kernel module with these pieces inlined, so a stepped run executes the
same lines as a whole one and equals it bit for bit.
"""

from __future__ import annotations

import numpy as np

from ftcarm.codegen.integrators import DIVERGED, NONFINITE, OK
from ftcarm.codegen.provided import (
    FAULT_STATE,
    NJ,
    NL,
    arm_values,
    controller_step,
    controller_workspace,
    fault_activity,
    fault_actuator,
    fault_command,
    fault_force,
    fault_loaded,
    fault_sensor,
    make_nominal_workspace,
    nominal_terms,
)
from ftcarm.codegen.rosenbrock import make_step_workspace, rosenbrock_step
from ftcarm.model.kernel_data import LoopData

# fmt: off


def loop_data(ctrl, out, b0):
    """The loop's state and scratch for one chunk of lanes
    (:class:`~ftcarm.model.kernel_data.LoopData`), allocated once."""
    n_inst = out.faults.shape[2]
    X = ctrl.state0.shape[1]
    return LoopData(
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
        q_meas=np.zeros((NJ, NL)), dq_meas=np.zeros((NJ, NL)), tau_c=np.zeros((NJ, NL)),
    )


def lanes_begin(plant, ctrl, sim, ref, out, b0, nl, ws):
    """Every lane at the start of its run: at its initial state (``sim.q0``, ``sim.dq0``:
    at rest on the reference's first sample unless the scenario's ``[initial]`` says
    otherwise), the controller's initial state, no fault acting or remembered, status OK."""
    X = ctrl.state0.shape[1]
    n_samples = sim.n_samples[b0]
    for ln in range(NL):
        b = b0 + min(ln, nl - 1)
        ws.runs[ln] = b
        ws.arm_runs[ln] = b
        for i in range(NJ):
            ws.q[i, ln] = sim.q0[b, i]
            ws.dq[i, ln] = sim.dq0[b, i]
        for j in range(X):
            ws.x[ln, j] = ctrl.state0[b, j]
    ws.fst[:] = 0.0
    ws.act[:] = False
    for ln in range(NL):
        ws.alive[ln] = False
    for ln in range(nl):
        b = b0 + ln
        ws.alive[ln] = True
        out.status[b] = OK
        out.fail_k[b] = n_samples - 1
        out.fail_joint[b] = -1


def lanes_observe(plant, sim, ref, out, b0, nl, k, ws):
    """Sample ``k`` of every live lane: its true state checked (a non-finite or diverged
    one ends the run there), the fault instances acting at ``t_k``, and what the
    controller measures (the sensor faults) into ``ws.q_meas``, ``ws.dq_meas``."""
    t = k * sim.ts[b0]
    qs, dqs = ws.qs, ws.dqs
    for ln in range(nl):
        if not ws.alive[ln]:
            continue
        b = b0 + ln
        r = ref.index[b]
        for i in range(NJ):
            qs[i] = ws.q[i, ln]
            dqs[i] = ws.dq[i, ln]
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
            ws.alive[ln] = False
            continue
        fault_activity(plant, b, t, ws.act, ln)
        for i in range(NJ):  # what the controller measures (the true state if no sensor fault)
            qm, dqm = fault_sensor(plant.faults, b, ws.act, ln, i, t, qs[i], dqs[i], k, ws.fst)
            ws.q_meas[i, ln] = qm
            ws.dq_meas[i, ln] = dqm


def lanes_control(ctrl, sim, ref, out, b0, nl, k, ws):
    """The controller's sample ``k`` on every live lane: its torque into ``ws.tau_c``, its
    state updated, its signals logged."""
    ts = sim.ts[b0]
    t = k * ts
    X = ctrl.state0.shape[1]
    qm, dqm, tau, x, x_next = ws.qm, ws.dqm, ws.tau, ws.x, ws.x_next
    for ln in range(nl):
        if not ws.alive[ln]:
            continue
        b = b0 + ln
        r = ref.index[b]
        for i in range(NJ):
            qm[i] = ws.q_meas[i, ln]
            dqm[i] = ws.dq_meas[i, ln]
        nominal_terms(arm_values(ctrl.nom, b), qm, dqm, ws.M, ws.C, ws.G, ws.nws)
        controller_step(ctrl.params[b], x[ln], ts, t, qm, dqm, ref.q[r, k], ref.dq[r, k],
                        ref.ddq[r, k], ws.M, ws.C, ws.G, tau, x_next, out.signals[b, k], ws.cw)
        for j in range(X):
            x[ln, j] = x_next[j]
        for i in range(NJ):
            ws.tau_c[i, ln] = tau[i]


def lanes_apply(plant, sim, out, b0, nl, k, ws):
    """Sample ``k``'s command ``ws.tau_c`` on every live lane: the command faults and the
    drive's limit (into ``ws.tau_l``, held to the next sample), the lumped uncertainty
    ``d`` of eq. (2) at ``t_k+``, and the sample's logs."""
    t = k * sim.ts[b0]
    n_inst = out.faults.shape[2]
    sensed = out.q_meas.shape[1] > 0  # sensor faults present: log what the controller saw
    act, fst = ws.act, ws.fst
    for ln in range(nl):
        if not ws.alive[ln]:
            continue
        b = b0 + ln
        for g in range(n_inst):
            out.faults[b, k, g] = 1 if act[ln, g] else 0
        for i in range(NJ):
            qi = ws.q[i, ln]
            dqi = ws.dq[i, ln]
            tau = ws.tau_c[i, ln]
            out.q[b, k, i] = qi
            out.dq[b, k, i] = dqi
            if sensed:
                out.q_meas[b, k, i] = ws.q_meas[i, ln]
                out.dq_meas[b, k, i] = ws.dq_meas[i, ln]
            out.tau[b, k, i] = tau
            lim = plant.tau_max[b, i]
            u = fault_command(plant.faults, b, act, ln, i, t, tau, fst)
            u = min(max(u, -lim), lim)  # the drive's limit (u itself if inf)
            ws.tau_l[i, ln] = u
            # lumped uncertainty, eq. (2): M q'' + C q' + G = tau - d, at t_k+
            f, _slope = fault_force(plant.faults, b, act, ln, i, qi, dqi)
            applied = fault_actuator(plant.faults, b, act, ln, i, t, u, fst)
            out.d[b, k, i] = f - (applied - tau)


def lanes_hold(plant, sim, out, b0, nl, k, ws):
    """Every live lane from ``t_k`` to ``t_k+1`` with ``ws.tau_l`` held, the interval split
    at the fault onsets and ends inside it, ``substeps`` plant steps per piece; a lane
    whose step fails ends with status NONFINITE at ``k + 1``."""
    ts = sim.ts[b0]
    substeps = sim.substeps[b0]
    t = k * ts
    t_end = (k + 1) * ts
    B = plant.tau_max.shape[0]
    q, dq, qn, dqn, tau_l, tau_app = ws.q, ws.dq, ws.qn, ws.dqn, ws.tau_l, ws.tau_app
    h, act, moving, ok, alive = ws.h, ws.act, ws.moving, ws.ok, ws.alive
    seg_start, seg_end, fst, runs, arm_runs = ws.seg_start, ws.seg_end, ws.fst, ws.runs, ws.arm_runs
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
            rosenbrock_step(plant, runs, arm_runs, q, dq, tau_app, act, h, qn, dqn, ok, ws.sws)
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


def lanes_finish(sim, out, b0, nl, ws):
    """Each run's final controller state, and its logs NaN from a failure on."""
    n_samples = sim.n_samples[b0]
    sensed = out.q_meas.shape[1] > 0
    for ln in range(nl):
        b = b0 + ln
        for j in range(ws.x.shape[1]):
            out.state[b, j] = ws.x[ln, j]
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


def stepper_data(ctrl, out, b0):
    """:func:`loop_data` from Python (:class:`ftcarm.sim.stepping.Simulation`)."""
    return loop_data(ctrl, out, b0)


def stepper_reset(plant, ctrl, sim, ref, out, b0, nl, ws):
    """Start runs ``b0 .. b0 + nl - 1`` and observe their first sample (from Python);
    returns how many run."""
    lanes_begin(plant, ctrl, sim, ref, out, b0, nl, ws)
    lanes_observe(plant, sim, ref, out, b0, nl, 0, ws)
    return lanes_alive(nl, ws)


def lanes_alive(nl, ws):
    """How many of the first ``nl`` lanes still run."""
    alive = 0
    for ln in range(nl):
        if ws.alive[ln]:
            alive += 1
    return alive


def stepper_step(plant, ctrl, sim, ref, out, b0, nl, k, tau, base, ws):
    """Sample ``k`` of runs ``b0 .. b0 + nl - 1`` from Python: the command ``tau[ln]``
    (added to the controller's own where ``base``), applied and logged, the plant held to
    ``t_k+1`` and its next sample observed; at the last sample, the runs finished.
    Returns how many of the runs still run."""
    n_samples = sim.n_samples[b0]
    if base:
        lanes_control(ctrl, sim, ref, out, b0, nl, k, ws)
        for ln in range(nl):
            for i in range(NJ):
                ws.tau_c[i, ln] += tau[ln, i]
    else:
        for ln in range(nl):
            for i in range(NJ):
                ws.tau_c[i, ln] = tau[ln, i]
    lanes_apply(plant, sim, out, b0, nl, k, ws)
    if k == n_samples - 1:
        lanes_finish(sim, out, b0, nl, ws)
        return 0
    lanes_hold(plant, sim, out, b0, nl, k, ws)
    lanes_observe(plant, sim, ref, out, b0, nl, k + 1, ws)
    for ln in range(nl):  # a run that ended here: its logs NaN from then on
        if not ws.alive[ln] and out.fail_k[b0 + ln] == k + 1:
            lanes_finish(sim, out, b0, nl, ws)
            break
    return lanes_alive(nl, ws)


# fmt: on
