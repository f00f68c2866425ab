"""Compiled closed loop: controller step, plant step, and the sampled-data run.

Sampled-data semantics (docs/paper.md §3.6, docs/integrator.md §2), with ``t_k = k Ts``,
``k = 0..N``:

    tau_k         = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)
    state_{k+1}   = controller state update (RBF weights, forward Euler over Ts)
    tau(t)        = tau_k            for t in [t_k, t_{k+1})   (zero-order hold)
    plant         M q'' + C q' + G + tau_fric(t, q') = alpha(t) tau(t)

A fault with onset ``t_on`` acts for ``t >= t_on``; a hold interval that
contains an onset is split there, so onsets need not fall on samples.

The plant is integrated over each hold interval with ``substeps`` steps of a
Rosenbrock W-method (:data:`TABLEAUS`: ROS2 by default, Verwer et al. 1999,
gamma = 1 + 1/√2; or ROS34PW2) whose W matrix carries only the stiff friction
Jacobian ``D = diag(b + c/psi · sech²(dq/psi))``. ROS2 is second order for any
W and L-stable for the exact one, so the stiff tanh friction (slope up to
2000 N·m·s/rad) costs no step-size limit. docs/integrator.md has the
convergence study that picked the default (10 substeps, 1 ms).

Every array is plain; the arm is a tuple ``(dh, mass, com, inertia, armature, gvec)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._dynamics import _INLINE, controller_terms_ws, make_workspace, mass_and_bias_ws

_CACHE = True
GAMMA = 1.0 + 1.0 / np.sqrt(2.0)

# Status codes of a run.
OK = 0
DIVERGED = 1
NONFINITE = 2
INTERRUPTED = 3  # the caller set ``stop[0]`` (Ctrl-C): the logs are incomplete

PROGRESS_EVERY = 64  # samples between two writes of ``done`` (each write is a shared cache line)


@njit(cache=_CACHE, inline=_INLINE)
def cholesky(A, L, inv):
    """Lower Cholesky factor of a small SPD matrix into ``L``, ``inv = 1 / diag(L)``;
    False if not positive definite.

    Hand-written because LAPACK via ``np.linalg`` costs more in call overhead
    than a 4x4 factorization, and this runs 10^5 times per run. The reciprocal
    diagonal turns the divisions of the factorization and of every solve into
    multiplications: a division's latency is about three multiplications', and
    these chains are what a plant step waits on.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:
                    return False
                d = np.sqrt(acc)
                L[i, i] = d
                inv[i] = 1.0 / d
            else:
                L[i, j] = acc * inv[j]
    return True


@njit(cache=_CACHE, inline=_INLINE)
def cho_solve(L, inv, b, x):
    """Solve ``L L^T x = b`` in place of ``x`` (``b`` and ``x`` may be the same array);
    ``inv`` is ``1 / diag(L)`` from :func:`cholesky`."""
    n = L.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc * inv[i]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc * inv[i]


# ---------------------------------------------------------------- controller


@njit(cache=_CACHE)
def rbf_hidden(q, qd, mu1, mu2, width, H):
    """Hidden layer, eq. (6): h_j = exp(-(|q - mu1_j|² + |qd - mu2_j|²) / b²).

    The centres come one column per neuron, ``mu1``, ``mu2`` (n, m), and the sums
    run joint by joint over all neurons at once (in ``H``): contiguous loops the
    compiler vectorizes, 1.55x faster than neuron by neuron at m = 100
    (benchmarks/experiments/rbf_layout.py), with each neuron's sum in the same order.
    """
    n, m = mu1.shape
    inv_b2 = 1.0 / (width * width)
    for j in range(m):
        H[j] = 0.0
    for i in range(n):
        qi = q[i]
        qdi = qd[i]
        for j in range(m):
            d1 = qi - mu1[i, j]
            d2 = qdi - mu2[i, j]
            H[j] += d1 * d1 + d2 * d2
    for j in range(m):
        H[j] = np.exp(-H[j] * inv_b2)


@njit(cache=_CACHE)
def make_controller_workspace(n, m):
    """Scratch for :func:`smc_rbf_step_ws`: dynamics workspace, M, C, G, H, a, v."""
    return (make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty(m),
            np.empty(n), np.empty(n))  # fmt: skip


@njit(cache=_CACHE)
def smc_rbf_step(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                 q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next):  # fmt: skip
    """:func:`smc_rbf_step_ws` with its own scratch (for calls from Python)."""
    cws = make_controller_workspace(q.shape[0], mu1.shape[1])
    smc_rbf_step_ws(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                    q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next, cws)  # fmt: skip


@njit(cache=_CACHE)
def smc_rbf_step_ws(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                    q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next, cws):  # fmt: skip
    """One sample of SMC (eqs. 10, 13-15) plus the RBF estimate (eqs. 6-9, 21).

    ``u = M(q)(ddqd - lam de) + C(q, dq)(dqd - lam e) - k s + G(q) - eta sign(s) + W^T H``
    with ``e = q - qd``, ``s = de + lam e``. Plain SMC is this with zero
    neurons (``mu1.shape[1] == 0``), so ``D̂ = 0``. The centres ``mu1``, ``mu2`` are
    (n, m), one column per neuron.

    Adaptation, forward Euler over ``ts``:
    ``W_next = W - ts gain (law_sign H s^T + leak |s| W)``; ``law_sign = +1`` is
    the Lyapunov-consistent law of docs/paper.md §3.4, ``-1`` the sign printed as eq. (9).
    ``C`` is the full Christoffel-form Coriolis matrix of the nominal arm.
    """
    n = q.shape[0]
    m = mu1.shape[1]
    dh, mass, com, inertia, armature, gvec = nom
    ws, M, C, G, H, a, v = cws
    controller_terms_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, C, G, ws)
    for i in range(n):
        e = q[i] - qd[i]
        de = dq[i] - dqd[i]
        s[i] = de + lam[i] * e
        a[i] = ddqd[i] - lam[i] * de
        v[i] = dqd[i] - lam[i] * e
    rbf_hidden(q, qd, mu1, mu2, width, H)
    snorm = 0.0
    for i in range(n):
        snorm += s[i] * s[i]
    snorm = np.sqrt(snorm)
    for i in range(n):
        acc = G[i] - kgain[i] * s[i]
        for j in range(n):
            acc += M[i, j] * a[j] + C[i, j] * v[j]
        sg = 0.0
        if s[i] > 0.0:
            sg = 1.0
        elif s[i] < 0.0:
            sg = -1.0
        acc -= eta[i] * sg
        est = 0.0
        for j in range(m):
            est += W[j, i] * H[j]
        d_hat[i] = est
        tau[i] = acc + est
    for j in range(m):
        for i in range(n):
            W_next[j, i] = W[j, i] - ts * gain * (law_sign * H[j] * s[i] + leak * snorm * W[j, i])


# ---------------------------------------------------------------- plant


@njit(cache=_CACHE, inline=_INLINE)
def plant_force(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, M, F, D, ws):
    """M(q), the force ``F = alpha tau - C dq - G - tau_fric`` and the friction slope ``D``."""
    dh, mass, com, inertia, armature, gvec = plant
    mass_and_bias_ws(dh, mass, com, inertia, armature, gvec, q, dq, M, F, ws)
    n = q.shape[0]
    for i in range(n):
        F[i] = tau_eff[i] - F[i]
        if friction_on:
            th = np.tanh(dq[i] / fpsi[i])
            F[i] -= fb[i] * dq[i] + fc[i] * th
            D[i] = fb[i] + fc[i] / fpsi[i] * (1.0 - th * th)
        else:
            D[i] = 0.0


# ---------------------------------------------------------------- Rosenbrock-W family
#
# Transformed form (Hairer & Wanner, Solving ODEs II, IV.7 (7.25)): with
# W = I/(h gamma) - J,
#     W u_i = f(x + sum_{j<i} a_ij u_j) + sum_{j<i} (c_ij / h) u_j,   x' = x + sum_i m_i u_i.
# J carries only the friction slope, so the velocity block of W u = r reads
#     (M0/(h gamma) + D0) u_v = M0 r_v,   u_q = h gamma (r_q + u_v),
# and f_v = M(q_i)^{-1} F_i at each stage.


def _transformed(alpha, Gamma, b):
    """(a, c, m, gamma) of the transformed form from a method's (alpha, Gamma, b)."""
    alpha, Gamma, b = (np.asarray(x, dtype=float) for x in (alpha, Gamma, b))
    Gi = np.linalg.inv(Gamma)
    a = np.tril(alpha @ Gi, -1)
    c = np.tril(np.diag(1.0 / np.diag(Gamma)) - Gi, -1)
    return a, c, b @ Gi, float(Gamma[0, 0])


_G34 = 4.3586652150845900e-01
TABLEAUS = {
    # Verwer, Spee, Blom & Hundsdorfer (1999): 2 stages, order 2 for any W, L-stable.
    # Given directly in transformed form (u_i = h gamma k_i of its own stage equations).
    "ros2": (
        np.array([[0.0, 0.0], [1.0 / GAMMA, 0.0]]),
        np.array([[0.0, 0.0], [-2.0 / GAMMA, 0.0]]),
        np.array([1.5 / GAMMA, 0.5 / GAMMA]),
        GAMMA,
    ),
    # Rang & Angermann (2005), ROS34PW2: 4 stages, W-method of order 3, L-stable,
    # stiffly accurate.
    "ros34pw2": _transformed(
        [
            [0, 0, 0, 0],
            [8.7173304301691801e-01, 0, 0, 0],
            [8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0],
            [0, 0, 1, 0],
        ],
        [
            [_G34, 0, 0, 0],
            [-8.7173304301691801e-01, _G34, 0, 0],
            [-9.0338057013044082e-01, 5.4180672388095326e-02, _G34, 0],
            [2.4212380706095346e-01, -1.2232505839045147e00, 5.4526025533510214e-01, _G34],
        ],
        [2.4212380706095346e-01, -1.2232505839045147e00, 1.5452602553351020e00, _G34],
    ),
}
"""Plant integrators by name: the transformed tableau (a, c, m, gamma)."""


@njit(cache=_CACHE)
def make_rosenbrock_workspace(n, stages):
    """Scratch for :func:`rosenbrock_step_ws`."""
    return (make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n)),
            np.empty((2 * stages, n)), np.empty((8, n)))  # fmt: skip


@njit(cache=_CACHE)
def rosenbrock_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out,
                       rws, ta, tc, tm, gamma):  # fmt: skip
    """One step of a Rosenbrock-W method given by its transformed tableau; False on failure."""
    n = q.shape[0]
    s = tm.shape[0]
    ws, M0, Wf, Mi, U, vec = rws
    F = vec[0]
    D = vec[1]
    qi = vec[2]
    dqi = vec[3]
    fv = vec[4]
    rhs = vec[5]
    inv_w = vec[6]  # 1 / diag of W's factor
    inv_m = vec[7]  # 1 / diag of M(q_i)'s factor
    hg = h * gamma
    inv_hg = 1.0 / hg
    inv_h = 1.0 / h
    for i in range(s):
        for r in range(n):
            acc_q = q[r]
            acc_v = dq[r]
            for j in range(i):
                acc_q += ta[i, j] * U[j, r]
                acc_v += ta[i, j] * U[s + j, r]
            qi[r] = acc_q
            dqi[r] = acc_v
        # One call site, so the inlined dynamics are compiled once.
        plant_force(plant, qi, dqi, tau_eff, fb, fc, fpsi, friction_on, Mi, F, D, ws)
        if i == 0:
            for r in range(n):
                for c in range(n):
                    M0[r, c] = Mi[r, c]
                    Wf[r, c] = Mi[r, c] * inv_hg
                Wf[r, r] += D[r]
            if not cholesky(Wf, Wf, inv_w):
                return False
            for r in range(n):
                rhs[r] = F[r]  # M0 f_v = F0
        else:
            if not cholesky(Mi, Mi, inv_m):
                return False
            cho_solve(Mi, inv_m, F, fv)
            for r in range(n):
                acc = fv[r]
                for j in range(i):
                    acc += tc[i, j] * inv_h * U[s + j, r]
                fv[r] = acc
            for r in range(n):
                acc = 0.0
                for c in range(n):
                    acc += M0[r, c] * fv[c]
                rhs[r] = acc
        cho_solve(Wf, inv_w, rhs, rhs)  # u_v
        for r in range(n):
            rq = dqi[r]
            for j in range(i):
                rq += tc[i, j] * inv_h * U[j, r]
            U[s + i, r] = rhs[r]
            U[i, r] = hg * (rq + rhs[r])
    for r in range(n):
        acc_q = q[r]
        acc_v = dq[r]
        for i in range(s):
            acc_q += tm[i] * U[i, r]
            acc_v += tm[i] * U[s + i, r]
        q_out[r] = acc_q
        dq_out[r] = acc_v
    return True


_ROS2 = TABLEAUS["ros2"]


@njit(cache=_CACHE)
def plant_step(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out):
    """One ROS2 step with its own scratch (for calls from Python and tests)."""
    ta, tc, tm, gamma = _ROS2
    rws = make_rosenbrock_workspace(q.shape[0], tm.shape[0])
    return rosenbrock_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out,
                              rws, ta, tc, tm, gamma)  # fmt: skip


# ---------------------------------------------------------------- the run


@njit(cache=_CACHE, nogil=True)
def run_loop(
    plant,
    nom,
    ts,
    n_samples,
    substeps,
    qd,
    dqd,
    ddqd,
    q0,
    dq0,
    fric_onset,
    fb,
    fc,
    fpsi,
    eff_onset,
    alpha,
    lam,
    kgain,
    eta,
    mu1,
    mu2,
    width,
    gain,
    leak,
    law_sign,
    max_speed,
    max_error,
    ta,
    tc,
    tm,
    gamma,
    out_q,
    out_dq,
    out_tau,
    out_d,
    out_dhat,
    out_s,
    W,
    stop,
    done,
):
    """Run ``n_samples`` controller samples (t_0 .. t_{n_samples-1}); logs at each sample.

    ``W`` holds the initial RBF weights and is left holding the final ones.
    Returns ``(status, k, joint)``: the sample and joint where a run failed, or
    ``(OK, n_samples - 1, -1)``. Logs past a failure are NaN.

    ``stop`` and ``done`` are one-element int64 arrays shared with the caller,
    which runs this (``nogil``) in a thread of its own: a non-zero ``stop[0]``
    ends the run at the next sample with status :data:`INTERRUPTED`, and
    ``done[0]`` counts the samples finished (every :data:`PROGRESS_EVERY`).
    """
    n = q0.shape[0]
    q = q0.copy()
    dq = dq0.copy()
    W_next = W.copy()
    tau = np.empty(n)
    tau_eff = np.empty(n)
    qn = np.empty(n)
    dqn = np.empty(n)
    status = OK
    fail_k = n_samples - 1
    fail_joint = -1
    cws = make_controller_workspace(n, mu1.shape[1])
    rws = make_rosenbrock_workspace(n, tm.shape[0])
    for k in range(n_samples):
        t = k * ts
        if stop[0] != 0:
            status = INTERRUPTED
            fail_k = k
            break
        if k % PROGRESS_EVERY == 0:
            done[0] = k
        # --- check the state, then sample the controller
        for i in range(n):
            if not (np.isfinite(q[i]) and np.isfinite(dq[i])):
                status = NONFINITE
                fail_joint = i
                break
            if abs(dq[i]) > max_speed or abs(q[i] - qd[k, i]) > max_error:
                status = DIVERGED
                fail_joint = i
                break
        if status != OK:
            fail_k = k
            break
        smc_rbf_step_ws(
            nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
            q, dq, qd[k], dqd[k], ddqd[k], W, tau, out_dhat[k], out_s[k], W_next, cws,
        )  # fmt: skip
        W[:, :] = W_next
        fric_now = t >= fric_onset
        eff_now = t >= eff_onset
        for i in range(n):
            out_q[k, i] = q[i]
            out_dq[k, i] = dq[i]
            out_tau[k, i] = tau[i]
            # lumped uncertainty, eq. (2): d = tau_fric - (alpha - 1) tau, at t_k+
            d = 0.0
            if fric_now:
                d += fb[i] * dq[i] + fc[i] * np.tanh(dq[i] / fpsi[i])
            if eff_now:
                d -= (alpha[i] - 1.0) * tau[i]
            out_d[k, i] = d
        if k == n_samples - 1:
            break
        # --- hold tau over [t, t + ts), split at fault onsets inside it
        t_end = (k + 1) * ts
        seg_start = t
        while seg_start < t_end:
            seg_end = t_end
            if seg_start < fric_onset < seg_end:
                seg_end = fric_onset
            if seg_start < eff_onset < seg_end:
                seg_end = eff_onset
            fric_on = seg_start >= fric_onset
            eff_on = seg_start >= eff_onset
            for i in range(n):
                tau_eff[i] = alpha[i] * tau[i] if eff_on else tau[i]
            h = (seg_end - seg_start) / substeps
            for _ in range(substeps):
                if not rosenbrock_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, fric_on, h, qn, dqn,
                                          rws, ta, tc, tm, gamma):  # fmt: skip
                    status = NONFINITE
                    break
                q[:] = qn
                dq[:] = dqn
            if status != OK:
                break
            seg_start = seg_end
        if status != OK:
            fail_k = k + 1
            fail_joint = 0
            break
    if status != OK:
        for kk in range(fail_k, n_samples):
            for i in range(n):
                out_q[kk, i] = np.nan
                out_dq[kk, i] = np.nan
                out_tau[kk, i] = np.nan
                out_d[kk, i] = np.nan
                out_dhat[kk, i] = np.nan
                out_s[kk, i] = np.nan
    else:
        done[0] = n_samples
    return status, fail_k, fail_joint


@njit(cache=_CACHE, parallel=True, nogil=True)
def run_batch(
    plant, nom, ts, n_samples, substeps, qd, dqd, ddqd, ref,
    fric_onset, fb, fc, fpsi, eff_onset, alpha,
    lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, max_speed, max_error,
    ta, tc, tm, gamma,
    out_q, out_dq, out_tau, out_d, out_dhat, out_s, W, status, fail_k, fail_joint, stop, done,
):  # fmt: skip
    """:func:`run_loop` over a batch, in parallel: every argument gains a leading axis B.

    ``plant`` and ``nom`` are tuples of stacked arm arrays; ``qd`` etc. are
    (R, N, n), the R distinct references with N the longest run, and run b follows
    ``qd[ref[b]]``, using its first ``n_samples[b]`` rows. ``stop`` is shared by
    every run, ``done`` is (B,): run b's finished samples.
    """
    for b in prange(ts.shape[0]):
        pb = (plant[0][b], plant[1][b], plant[2][b], plant[3][b], plant[4][b], plant[5][b])
        nb = (nom[0][b], nom[1][b], nom[2][b], nom[3][b], nom[4][b], nom[5][b])
        nk = n_samples[b]
        st, k, j = run_loop(
            pb, nb, ts[b], nk, substeps[b], qd[ref[b], :nk], dqd[ref[b], :nk],
            ddqd[ref[b], :nk], qd[ref[b], 0].copy(), np.zeros(qd.shape[2]),
            fric_onset[b], fb[b], fc[b], fpsi[b], eff_onset[b], alpha[b],
            lam[b], kgain[b], eta[b], mu1[b], mu2[b], width[b], gain[b], leak[b], law_sign[b],
            max_speed[b], max_error[b], ta, tc, tm, gamma,
            out_q[b, :nk], out_dq[b, :nk], out_tau[b, :nk], out_d[b, :nk], out_dhat[b, :nk],
            out_s[b, :nk], W[b], stop, done[b : b + 1],
        )  # fmt: skip
        status[b] = st
        fail_k[b] = k
        fail_joint[b] = j
