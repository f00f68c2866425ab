"""Compiled closed loop: controller step, plant step, and the sampled-data run.

Sampled-data semantics (design §5), with ``t_k = k Ts``, ``k = 0..N``:

    tau_k         = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)
    state_{k+1}   = controller state update (RBF weights, forward Euler over Ts)
    tau(t)        = tau_k            for t in [t_k, t_{k+1})   (zero-order hold)
    plant         M q'' + C q' + G + tau_fric(t, q') = alpha(t) tau(t)

A fault with onset ``t_on`` acts for ``t >= t_on``; a hold interval that
contains an onset is split there, so onsets need not fall on samples.

The plant is integrated over each hold interval with ``substeps`` steps of
the two-stage Rosenbrock W-method ROS2 (Verwer et al. 1999, gamma = 1 + 1/√2),
whose W matrix carries only the stiff friction Jacobian
``D = diag(b + c/psi · sech²(dq/psi))``. ROS2 is second order for any W and
L-stable for the exact one, so the stiff tanh friction (slope up to
2000 N·m·s/rad) costs no step-size limit. docs/integrator.md has the
convergence study that picked the default.

Every array is plain; the arm is a tuple ``(dh, mass, com, inertia, armature, gvec)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._dynamics import controller_terms_ws, make_workspace, mass_and_bias_ws

_CACHE = True
GAMMA = 1.0 + 1.0 / np.sqrt(2.0)

# Status codes of a run.
OK = 0
DIVERGED = 1
NONFINITE = 2


@njit(cache=_CACHE)
def cholesky(A, L):
    """Lower Cholesky factor of a small SPD matrix into ``L``; False if not positive definite.

    Hand-written because LAPACK via ``np.linalg`` costs more in call overhead
    than a 4x4 factorization, and this runs 10^5 times per run.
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
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return True


@njit(cache=_CACHE)
def cho_solve(L, b, x):
    """Solve ``L L^T x = b`` in place of ``x`` (``b`` and ``x`` may be the same array)."""
    n = L.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@njit(cache=_CACHE)
def chol_solve(A, b, x):
    """Solve A x = b for a small SPD matrix A (A is not modified); False if not SPD."""
    L = np.empty_like(A)
    if not cholesky(A, L):
        return False
    cho_solve(L, b, x)
    return True


# ---------------------------------------------------------------- controller


@njit(cache=_CACHE)
def rbf_hidden(q, qd, mu1, mu2, width, H):
    """Hidden layer, eq. (6): h_j = exp(-(|q - mu1_j|² + |qd - mu2_j|²) / b²)."""
    m = mu1.shape[0]
    n = q.shape[0]
    inv_b2 = 1.0 / (width * width)
    for j in range(m):
        acc = 0.0
        for i in range(n):
            d1 = q[i] - mu1[j, i]
            d2 = qd[i] - mu2[j, i]
            acc += d1 * d1 + d2 * d2
        H[j] = np.exp(-acc * inv_b2)


@njit(cache=_CACHE)
def make_controller_workspace(n, m):
    """Scratch for :func:`smc_rbf_step_ws`: dynamics workspace, M, C, G, H, a, v."""
    return (make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty(m),
            np.empty(n), np.empty(n))  # fmt: skip


@njit(cache=_CACHE)
def smc_rbf_step(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                 q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next):  # fmt: skip
    """:func:`smc_rbf_step_ws` with its own scratch (for calls from Python)."""
    cws = make_controller_workspace(q.shape[0], mu1.shape[0])
    smc_rbf_step_ws(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                    q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next, cws)  # fmt: skip


@njit(cache=_CACHE)
def smc_rbf_step_ws(nom, lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, ts,
                    q, dq, qd, dqd, ddqd, W, tau, d_hat, s, W_next, cws):  # fmt: skip
    """One sample of SMC (eqs. 10, 13-15) plus the RBF estimate (eqs. 6-9, 21).

    ``u = M(q)(ddqd - lam de) + C(q, dq)(dqd - lam e) - k s + G(q) - eta sign(s) + W^T H``
    with ``e = q - qd``, ``s = de + lam e``. Plain SMC is this with zero
    neurons (``mu1.shape[0] == 0``), so ``D̂ = 0``.

    Adaptation, forward Euler over ``ts``:
    ``W_next = W - ts gain (law_sign H s^T + leak |s| W)``; ``law_sign = +1`` is
    the Lyapunov-consistent law of design §4, ``-1`` the sign printed as eq. (9).
    ``C`` is the full Christoffel-form Coriolis matrix of the nominal arm.
    """
    n = q.shape[0]
    m = mu1.shape[0]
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


@njit(cache=_CACHE)
def make_plant_workspace(n):
    """Scratch for :func:`plant_step_ws`."""
    return (make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n)),
            np.empty((7, n)))  # fmt: skip


@njit(cache=_CACHE)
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


@njit(cache=_CACHE)
def plant_step(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out):
    """:func:`plant_step_ws` with its own scratch (for calls from Python)."""
    pws = make_plant_workspace(q.shape[0])
    return plant_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out, pws)


@njit(cache=_CACHE)
def plant_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, h, q_out, dq_out, pws):
    """One ROS2 step of length ``h`` with the torque held. Returns False on failure.

    Stage equations, with ``W = I - gamma h J`` and ``J = [[0, I], [0, -M0^{-1} D0]]``:
    ``W k1 = f(x)``, ``W k2 = f(x + h k1) - 2 k1``, ``x' = x + h (3 k1 + k2) / 2``.
    The velocity block of ``W k = r`` is ``(M0 + gamma h D0) k_v = M0 r_v``, and
    ``k_q = r_q + gamma h k_v``. With ``f_v = M^{-1} F`` stage 1 needs no solve
    with M0: ``(M0 + gamma h D0) k1_v = F0``.
    """
    n = q.shape[0]
    ws, M, Wm, L, vec = pws
    F = vec[0]
    D = vec[1]
    k1v = vec[2]
    q2 = vec[3]
    dq2 = vec[4]
    a2 = vec[5]
    rhs = vec[6]
    gh = GAMMA * h
    plant_force(plant, q, dq, tau_eff, fb, fc, fpsi, friction_on, Wm, F, D, ws)
    # Wm holds M0; keep M0 in M for stage 2's right-hand side, factor M0 + gh D0.
    for i in range(n):
        for j in range(n):
            M[i, j] = Wm[i, j]
        Wm[i, i] += gh * D[i]
    if not cholesky(Wm, L):
        return False
    cho_solve(L, F, k1v)
    # Stage 2 at x + h k1, with k1_q = dq + gh k1_v.
    for i in range(n):
        q2[i] = q[i] + h * (dq[i] + gh * k1v[i])
        dq2[i] = dq[i] + h * k1v[i]
    plant_force(plant, q2, dq2, tau_eff, fb, fc, fpsi, friction_on, Wm, F, D, ws)
    # a2 = M2^{-1} F2: Wm holds M2 now and is factored in place (lower triangle).
    if not cholesky(Wm, Wm):
        return False
    cho_solve(Wm, F, a2)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * (a2[j] - 2.0 * k1v[j])
        rhs[i] = acc
    cho_solve(L, rhs, rhs)  # k2_v
    for i in range(n):
        k1q = dq[i] + gh * k1v[i]
        k2q = dq2[i] - 2.0 * k1q + gh * rhs[i]
        q_out[i] = q[i] + h * (1.5 * k1q + 0.5 * k2q)
        dq_out[i] = dq[i] + h * (1.5 * k1v[i] + 0.5 * rhs[i])
    return True


# ---------------------------------------------------------------- the run


@njit(cache=_CACHE)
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
    out_q,
    out_dq,
    out_tau,
    out_d,
    out_dhat,
    out_s,
    W,
):
    """Run ``n_samples`` controller samples (t_0 .. t_{n_samples-1}); logs at each sample.

    ``W`` holds the initial RBF weights and is left holding the final ones.
    Returns ``(status, k, joint)``: the sample and joint where a run failed, or
    ``(OK, n_samples - 1, -1)``. Logs past a failure are NaN.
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
    cws = make_controller_workspace(n, mu1.shape[0])
    pws = make_plant_workspace(n)
    for k in range(n_samples):
        t = k * ts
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
                if not plant_step_ws(plant, q, dq, tau_eff, fb, fc, fpsi, fric_on, h, qn, dqn, pws):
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
    return status, fail_k, fail_joint
