"""The plant step of the compiled loop: one Rosenbrock-W step per lane
(:func:`rosenbrock_step`) and the small dense linear algebra it needs.

A piece of the loop template (:mod:`ftcarm.codegen.template`): compiled inline in each
generated kernel module, with that module's names for what :mod:`ftcarm.codegen.provided`
declares. docs/integrator.md has the method (ROSW2 by default; its W matrix carries only
the stiff Jacobian of the fault forces in q').
"""

from __future__ import annotations

import numpy as np

from ftcarm.codegen.provided import (
    GAMMA,
    NJ,
    NL,
    NS,
    TA,
    TC,
    TM,
    fault_force,
    make_dynamics_workspace,
    plant_dynamics,
)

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


# fmt: on
