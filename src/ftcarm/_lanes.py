"""The closed loop for many runs in lockstep, one run per SIMD lane.

Every plant array gains a trailing lane axis ``(..., L)`` and the innermost
loops run over lanes, so the long dependent chains of a step run side by side
and the simple loops can vectorize across runs (the Cholesky factorisations and
solves do; the dynamics' loop does not, docs/performance.md). Each function
mirrors its one-run twin in :mod:`ftcarm._dynamics` (or the generated one of
:mod:`ftcarm._codegen`) or :mod:`ftcarm._loop` operation for operation, so a lane's results equal
:func:`ftcarm._loop.run_loop`'s bit for bit (tests/test_lanes.py); keep them in
step when either changes.

Per-lane control flow becomes masks: friction on or off is a 0/1 factor, a hold
interval is integrated in up to three phases split at each lane's own onsets,
and a lane that stopped (diverged) is frozen. The controller runs per lane with
the scalar kernel (it is a few percent of the time).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._loop import (
    DIVERGED,
    INTERRUPTED,
    NONFINITE,
    OK,
    PROGRESS_EVERY,
    make_controller_workspace,
    smc_rbf_step_ws,
)

_CACHE = True
# No Numba-level inlining here (unlike the one-run kernels): a call is paid once
# for all lanes, and inlining would only cost compile time.


@njit(cache=_CACHE)
def _frames(dh, q, R, o, trig):
    """``trig`` (6, L) scratch: the lane's cosines and sines, so the lane loops hold no calls."""
    n = dh.shape[0]
    L = q.shape[1]
    for r in range(3):
        for c in range(3):
            for ln in range(L):
                R[0, r, c, ln] = 1.0 if r == c else 0.0
        for ln in range(L):
            o[0, r, ln] = 0.0
    for i in range(n):
        for ln in range(L):
            trig[0, ln] = np.cos(dh[i, 1, ln])
            trig[1, ln] = np.sin(dh[i, 1, ln])
            th = q[i, ln] + dh[i, 3, ln]
            trig[2, ln] = np.cos(th)
            trig[3, ln] = np.sin(th)
        for r in range(3):
            for ln in range(L):
                a = dh[i, 0, ln]
                ca = trig[0, ln]
                sa = trig[1, ln]
                d = dh[i, 2, ln]
                ct = trig[2, ln]
                st = trig[3, ln]
                L00, L01, L02 = ct, -st * ca, st * sa
                L10, L11, L12 = st, ct * ca, -ct * sa
                L20, L21, L22 = 0.0, sa, ca
                tx, ty, tz = a * ct, a * st, d
                P0, P1, P2 = R[i, r, 0, ln], R[i, r, 1, ln], R[i, r, 2, ln]
                R[i + 1, r, 0, ln] = P0 * L00 + P1 * L10 + P2 * L20
                R[i + 1, r, 1, ln] = P0 * L01 + P1 * L11 + P2 * L21
                R[i + 1, r, 2, ln] = P0 * L02 + P1 * L12 + P2 * L22
                o[i + 1, r, ln] = o[i, r, ln] + P0 * tx + P1 * ty + P2 * tz


@njit(cache=_CACHE)
def _link_state(dh, com, inertia, q, R, o, c, Iw, trig):
    n = dh.shape[0]
    L = q.shape[1]
    _frames(dh, q, R, o, trig)
    for i in range(n):
        for r in range(3):
            for ln in range(L):
                c[i, r, ln] = (
                    o[i + 1, r, ln]
                    + R[i + 1, r, 0, ln] * com[i, 0, ln]
                    + R[i + 1, r, 1, ln] * com[i, 1, ln]
                    + R[i + 1, r, 2, ln] * com[i, 2, ln]
                )
        for r in range(3):
            for ln in range(L):
                Rr0, Rr1, Rr2 = R[i + 1, r, 0, ln], R[i + 1, r, 1, ln], R[i + 1, r, 2, ln]
                In = inertia[i]
                t0 = Rr0 * In[0, 0, ln] + Rr1 * In[1, 0, ln] + Rr2 * In[2, 0, ln]
                t1 = Rr0 * In[0, 1, ln] + Rr1 * In[1, 1, ln] + Rr2 * In[2, 1, ln]
                t2 = Rr0 * In[0, 2, ln] + Rr1 * In[1, 2, ln] + Rr2 * In[2, 2, ln]
                for s in range(3):
                    Iw[i, r, s, ln] = (
                        t0 * R[i + 1, s, 0, ln] + t1 * R[i + 1, s, 1, ln] + t2 * R[i + 1, s, 2, ln]
                    )


@njit(cache=_CACHE)
def _link_jacobians(R, o, c, Jv):
    n = c.shape[0]
    L = c.shape[2]
    for i in range(n):
        for j in range(n):
            if j <= i:
                for ln in range(L):
                    z0, z1, z2 = R[j, 0, 2, ln], R[j, 1, 2, ln], R[j, 2, 2, ln]
                    v0 = c[i, 0, ln] - o[j, 0, ln]
                    v1 = c[i, 1, ln] - o[j, 1, ln]
                    v2 = c[i, 2, ln] - o[j, 2, ln]
                    Jv[i, 0, j, ln] = z1 * v2 - z2 * v1
                    Jv[i, 1, j, ln] = z2 * v0 - z0 * v2
                    Jv[i, 2, j, ln] = z0 * v1 - z1 * v0
            else:
                for ln in range(L):
                    Jv[i, 0, j, ln] = 0.0
                    Jv[i, 1, j, ln] = 0.0
                    Jv[i, 2, j, ln] = 0.0


@njit(cache=_CACHE)
def _assemble_mass(R, mass, Iw, armature, Jv, M):
    n = mass.shape[0]
    L = mass.shape[1]
    for a in range(n):
        for b in range(n):
            for ln in range(L):
                M[a, b, ln] = 0.0
    for i in range(n):
        for a in range(i + 1):
            for b in range(a, i + 1):
                for ln in range(L):
                    m = mass[i, ln]
                    za0, za1, za2 = R[a, 0, 2, ln], R[a, 1, 2, ln], R[a, 2, 2, ln]
                    Iza0 = Iw[i, 0, 0, ln] * za0 + Iw[i, 0, 1, ln] * za1 + Iw[i, 0, 2, ln] * za2
                    Iza1 = Iw[i, 1, 0, ln] * za0 + Iw[i, 1, 1, ln] * za1 + Iw[i, 1, 2, ln] * za2
                    Iza2 = Iw[i, 2, 0, ln] * za0 + Iw[i, 2, 1, ln] * za1 + Iw[i, 2, 2, ln] * za2
                    val = m * (
                        Jv[i, 0, a, ln] * Jv[i, 0, b, ln]
                        + Jv[i, 1, a, ln] * Jv[i, 1, b, ln]
                        + Jv[i, 2, a, ln] * Jv[i, 2, b, ln]
                    )
                    val += R[b, 0, 2, ln] * Iza0 + R[b, 1, 2, ln] * Iza1 + R[b, 2, 2, ln] * Iza2
                    M[a, b, ln] += val
    for a in range(n):
        for ln in range(L):
            M[a, a, ln] += armature[a, ln]
        for b in range(a + 1, n):
            for ln in range(L):
                M[b, a, ln] = M[a, b, ln]


@njit(cache=_CACHE)
def _bias(R, o, c, Iw, mass, gvec, dq, h, f, tw, st):
    """``h = C dq + G``; ``st`` (9, L) holds w, al, a_o per lane (the scalar twin's locals)."""
    n = mass.shape[0]
    L = mass.shape[1]
    for r in range(9):
        for ln in range(L):
            st[r, ln] = 0.0
    for i in range(n):
        for ln in range(L):
            w0, w1, w2 = st[0, ln], st[1, ln], st[2, ln]
            l0, l1, l2 = st[3, ln], st[4, ln], st[5, ln]
            a0, a1, a2 = st[6, ln], st[7, ln], st[8, ln]
            z0, z1, z2 = R[i, 0, 2, ln], R[i, 1, 2, ln], R[i, 2, 2, ln]
            v = dq[i, ln]
            l0 += (w1 * z2 - w2 * z1) * v
            l1 += (w2 * z0 - w0 * z2) * v
            l2 += (w0 * z1 - w1 * z0) * v
            w0 += z0 * v
            w1 += z1 * v
            w2 += z2 * v
            r0 = c[i, 0, ln] - o[i, 0, ln]
            r1 = c[i, 1, ln] - o[i, 1, ln]
            r2 = c[i, 2, ln] - o[i, 2, ln]
            u0, u1, u2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
            m = mass[i, ln]
            f[i, 0, ln] = m * (a0 + (l1 * r2 - l2 * r1) + (w1 * u2 - w2 * u1) - gvec[0, ln])
            f[i, 1, ln] = m * (a1 + (l2 * r0 - l0 * r2) + (w2 * u0 - w0 * u2) - gvec[1, ln])
            f[i, 2, ln] = m * (a2 + (l0 * r1 - l1 * r0) + (w0 * u1 - w1 * u0) - gvec[2, ln])
            I00, I01, I02 = Iw[i, 0, 0, ln], Iw[i, 0, 1, ln], Iw[i, 0, 2, ln]
            I10, I11, I12 = Iw[i, 1, 0, ln], Iw[i, 1, 1, ln], Iw[i, 1, 2, ln]
            I20, I21, I22 = Iw[i, 2, 0, ln], Iw[i, 2, 1, ln], Iw[i, 2, 2, ln]
            y0 = I00 * w0 + I01 * w1 + I02 * w2
            y1 = I10 * w0 + I11 * w1 + I12 * w2
            y2 = I20 * w0 + I21 * w1 + I22 * w2
            tw[i, 0, ln] = I00 * l0 + I01 * l1 + I02 * l2 + (w1 * y2 - w2 * y1)
            tw[i, 1, ln] = I10 * l0 + I11 * l1 + I12 * l2 + (w2 * y0 - w0 * y2)
            tw[i, 2, ln] = I20 * l0 + I21 * l1 + I22 * l2 + (w0 * y1 - w1 * y0)
            r0 = o[i + 1, 0, ln] - o[i, 0, ln]
            r1 = o[i + 1, 1, ln] - o[i, 1, ln]
            r2 = o[i + 1, 2, ln] - o[i, 2, ln]
            u0, u1, u2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
            a0 += (l1 * r2 - l2 * r1) + (w1 * u2 - w2 * u1)
            a1 += (l2 * r0 - l0 * r2) + (w2 * u0 - w0 * u2)
            a2 += (l0 * r1 - l1 * r0) + (w0 * u1 - w1 * u0)
            st[0, ln], st[1, ln], st[2, ln] = w0, w1, w2
            st[3, ln], st[4, ln], st[5, ln] = l0, l1, l2
            st[6, ln], st[7, ln], st[8, ln] = a0, a1, a2
    for j in range(n):
        for ln in range(L):
            s0 = s1 = s2 = 0.0
            for i in range(j, n):
                r0 = c[i, 0, ln] - o[j, 0, ln]
                r1 = c[i, 1, ln] - o[j, 1, ln]
                r2 = c[i, 2, ln] - o[j, 2, ln]
                s0 += (r1 * f[i, 2, ln] - r2 * f[i, 1, ln]) + tw[i, 0, ln]
                s1 += (r2 * f[i, 0, ln] - r0 * f[i, 2, ln]) + tw[i, 1, ln]
                s2 += (r0 * f[i, 1, ln] - r1 * f[i, 0, ln]) + tw[i, 2, ln]
            h[j, ln] = R[j, 0, 2, ln] * s0 + R[j, 1, 2, ln] * s1 + R[j, 2, 2, ln] * s2


@njit(cache=_CACHE)
def lane_mass_and_bias(plant, q, dq, M, h, ws):
    """M(q) and ``h = C(q, dq) dq + G(q)`` per lane (ftcarm._codegen replaces this per arm)."""
    dh, mass, com, inertia, armature, gvec = plant
    R, o, c, Iw, Jv, f, tw, st, _M0, _Wf, _Mi, _U, _vec, _inv_h = ws
    _link_state(dh, com, inertia, q, R, o, c, Iw, st)
    _link_jacobians(R, o, c, Jv)
    _assemble_mass(R, mass, Iw, armature, Jv, M)
    _bias(R, o, c, Iw, mass, gvec, dq, h, f, tw, st)


@njit(cache=_CACHE)
def make_lane_workspace(n, stages, L):
    """Scratch for :func:`_step`, lane-major."""
    return (
        np.empty((n + 1, 3, 3, L)),  # R
        np.empty((n + 1, 3, L)),  # o
        np.empty((n, 3, L)),  # c
        np.empty((n, 3, 3, L)),  # Iw
        np.empty((n, 3, n, L)),  # Jv
        np.empty((n, 3, L)),  # f
        np.empty((n, 3, L)),  # tw
        np.empty((9, L)),  # bias recursion state; rows 0-5 double as the trig scratch
        np.empty((n, n, L)),  # M0
        np.empty((n, n, L)),  # Wf
        np.empty((n, n, L)),  # Mi
        np.empty((2 * stages, n, L)),  # U
        np.empty((8, n, L)),  # F, D, qi, dqi, fv, rhs, 1/diag of W's and M's factors
        np.empty((2, L)),  # per lane 1 / (h gamma) and 1 / h
    )


@njit(cache=_CACHE)
def _cholesky(A, Lf, inv, ok, acc):
    """In-place-able lower Cholesky per lane, ``inv = 1 / diag``; ``ok[ln]`` cleared where
    not positive definite."""
    n = A.shape[0]
    nl = A.shape[2]
    for i in range(n):
        for j in range(i + 1):
            for ln in range(nl):
                acc[ln] = A[i, j, ln]
            for k in range(j):
                for ln in range(nl):
                    acc[ln] -= Lf[i, k, ln] * Lf[j, k, ln]
            if i == j:
                for ln in range(nl):
                    if not acc[ln] > 0.0:
                        ok[ln] = False
                    d = np.sqrt(acc[ln])
                    Lf[i, i, ln] = d
                    inv[i, ln] = 1.0 / d
            else:
                for ln in range(nl):
                    Lf[i, j, ln] = acc[ln] * inv[j, ln]


@njit(cache=_CACHE)
def _cho_solve(Lf, inv, b, x, acc):
    n = Lf.shape[0]
    nl = Lf.shape[2]
    for i in range(n):
        for ln in range(nl):
            acc[ln] = b[i, ln]
        for k in range(i):
            for ln in range(nl):
                acc[ln] -= Lf[i, k, ln] * x[k, ln]
        for ln in range(nl):
            x[i, ln] = acc[ln] * inv[i, ln]
    for i in range(n - 1, -1, -1):
        for ln in range(nl):
            acc[ln] = x[i, ln]
        for k in range(i + 1, n):
            for ln in range(nl):
                acc[ln] -= Lf[k, i, ln] * x[k, ln]
        for ln in range(nl):
            x[i, ln] = acc[ln] * inv[i, ln]


@njit(cache=_CACHE)
def _step(plant, q, dq, tau_eff, fb, fc, fpsi, fric, h, q_out, dq_out, ws, ta, tc, tm, gamma, ok):
    """One Rosenbrock-W step per lane (each lane its own ``h``); mirrors rosenbrock_step_ws."""
    _R, _o, _c, _Iw, _Jv, _f, _tw, st, M0, Wf, Mi, U, vec, inv_h = ws
    n = q.shape[0]
    L = q.shape[1]
    s = tm.shape[0]
    F = vec[0]
    D = vec[1]
    qi = vec[2]
    dqi = vec[3]
    fv = vec[4]
    rhs = vec[5]
    inv_w = vec[6]
    inv_m = vec[7]
    # Once per step, as the one-run twin's inv_hg and inv_h (the same values).
    for ln in range(L):
        inv_h[0, ln] = 1.0 / (h[ln] * gamma)
        inv_h[1, ln] = 1.0 / h[ln]
    for i in range(s):
        for r in range(n):
            for ln in range(L):
                acc_q = q[r, ln]
                acc_v = dq[r, ln]
                for j in range(i):
                    acc_q += ta[i, j] * U[j, r, ln]
                    acc_v += ta[i, j] * U[s + j, r, ln]
                qi[r, ln] = acc_q
                dqi[r, ln] = acc_v
        # plant force: M, F = alpha tau - C dq - G - fric * tau_fric, D = fric * slope
        lane_mass_and_bias(plant, qi, dqi, Mi, F, ws)
        for r in range(n):
            for ln in range(L):
                Fr = tau_eff[r, ln] - F[r, ln]
                if fric[ln]:
                    th = np.tanh(dqi[r, ln] / fpsi[r, ln])
                    Fr -= fb[r, ln] * dqi[r, ln] + fc[r, ln] * th
                    D[r, ln] = fb[r, ln] + fc[r, ln] / fpsi[r, ln] * (1.0 - th * th)
                else:
                    D[r, ln] = 0.0
                F[r, ln] = Fr
        if i == 0:
            for r in range(n):
                for cc in range(n):
                    for ln in range(L):
                        M0[r, cc, ln] = Mi[r, cc, ln]
                        Wf[r, cc, ln] = Mi[r, cc, ln] * inv_h[0, ln]
                for ln in range(L):
                    Wf[r, r, ln] += D[r, ln]
            _cholesky(Wf, Wf, inv_w, ok, st[8])
            for r in range(n):
                for ln in range(L):
                    rhs[r, ln] = F[r, ln]
        else:
            _cholesky(Mi, Mi, inv_m, ok, st[8])
            _cho_solve(Mi, inv_m, F, fv, st[8])
            for r in range(n):
                for ln in range(L):
                    acc = fv[r, ln]
                    for j in range(i):
                        acc += tc[i, j] * inv_h[1, ln] * U[s + j, r, ln]
                    fv[r, ln] = acc
            for r in range(n):
                for ln in range(L):
                    acc = 0.0
                    for cc in range(n):
                        acc += M0[r, cc, ln] * fv[cc, ln]
                    rhs[r, ln] = acc
        _cho_solve(Wf, inv_w, rhs, rhs, st[8])
        for r in range(n):
            for ln in range(L):
                rq = dqi[r, ln]
                for j in range(i):
                    rq += tc[i, j] * inv_h[1, ln] * U[j, r, ln]
                U[s + i, r, ln] = rhs[r, ln]
                U[i, r, ln] = (h[ln] * gamma) * (rq + rhs[r, ln])
    for r in range(n):
        for ln in range(L):
            acc_q = q[r, ln]
            acc_v = dq[r, ln]
            for i in range(s):
                acc_q += tm[i] * U[i, r, ln]
                acc_v += tm[i] * U[s + i, r, ln]
            q_out[r, ln] = acc_q
            dq_out[r, ln] = acc_v


@njit(cache=_CACHE)
def _to_lanes(x, b0, nl):
    """(B, ...) -> (..., nl): runs b0 .. b0 + nl - 1 with the lane axis last."""
    out = np.empty((*x.shape[1:], nl))
    flat_in = x.reshape(x.shape[0], -1)
    flat_out = out.reshape(-1, nl)
    for ln in range(nl):
        for j in range(flat_in.shape[1]):
            flat_out[j, ln] = flat_in[b0 + ln, j]
    return out


@njit(cache=_CACHE, parallel=True, nogil=True)
def run_batch_lanes(
    plant, nom, ts, n_samples, substeps, qd, dqd, ddqd, ref,
    fric_onset, fb, fc, fpsi, eff_onset, alpha,
    lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, max_speed, max_error,
    ta, tc, tm, gamma,
    out_q, out_dq, out_tau, out_d, out_dhat, out_s, W, status, fail_k, fail_joint, stop, done,
    lanes,
):  # fmt: skip
    """:func:`ftcarm._loop.run_batch` with ``lanes`` runs per SIMD group; same arguments.

    Every run of one call shares ``ts``, ``n_samples`` and ``substeps`` (the
    caller groups runs so); the rest may differ run by run.
    """
    B = ts.shape[0]
    n = qd.shape[2]
    n_chunks = (B + lanes - 1) // lanes
    for chunk in prange(n_chunks):
        b0 = chunk * lanes
        nl = min(lanes, B - b0)
        _run_chunk(
            plant, nom, ts, n_samples, substeps, qd, dqd, ddqd, ref,
            fric_onset, fb, fc, fpsi, eff_onset, alpha,
            lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, max_speed, max_error,
            ta, tc, tm, gamma,
            out_q, out_dq, out_tau, out_d, out_dhat, out_s, W, status, fail_k, fail_joint,
            stop, done, b0, nl, n,
        )  # fmt: skip


@njit(cache=_CACHE)
def _run_chunk(
    plant, nom, ts_all, n_samples_all, substeps_all, qd, dqd, ddqd, ref,
    fric_onset, fb, fc, fpsi, eff_onset, alpha,
    lam, kgain, eta, mu1, mu2, width, gain, leak, law_sign, max_speed, max_error,
    ta, tc, tm, gamma,
    out_q, out_dq, out_tau, out_d, out_dhat, out_s, W, status, fail_k, fail_joint,
    stop, done, b0, nl, n,
):  # fmt: skip
    ts = ts_all[b0]
    n_samples = n_samples_all[b0]
    substeps = substeps_all[b0]
    plantL = (
        _to_lanes(plant[0], b0, nl), _to_lanes(plant[1], b0, nl), _to_lanes(plant[2], b0, nl),
        _to_lanes(plant[3], b0, nl), _to_lanes(plant[4], b0, nl), _to_lanes(plant[5], b0, nl),
    )  # fmt: skip
    fbL = _to_lanes(fb, b0, nl)
    fcL = _to_lanes(fc, b0, nl)
    fpsiL = _to_lanes(fpsi, b0, nl)
    ws = make_lane_workspace(n, tm.shape[0], nl)
    qL = np.empty((n, nl))
    dqL = np.zeros((n, nl))
    for ln in range(nl):
        for i in range(n):
            qL[i, ln] = qd[ref[b0 + ln], 0, i]
    qn = np.empty((n, nl))
    dqn = np.empty((n, nl))
    tauL = np.empty((n, nl))
    tau_effL = np.empty((n, nl))
    h = np.ones(nl)
    fric = np.zeros(nl, dtype=np.bool_)
    act = np.zeros(nl, dtype=np.bool_)
    ok = np.ones(nl, dtype=np.bool_)
    alive = np.ones(nl, dtype=np.bool_)
    seg_start = np.empty(nl)
    seg_end = np.empty(nl)
    qs = np.empty(n)
    dqs = np.empty(n)
    tau = np.empty(n)
    m = mu1.shape[2]
    W_next = np.empty((m, n))
    cws = make_controller_workspace(n, m)
    for ln in range(nl):
        b = b0 + ln
        status[b] = OK
        fail_k[b] = n_samples - 1
        fail_joint[b] = -1
    for k in range(n_samples):
        t = k * ts
        if stop[0] != 0:
            for ln in range(nl):
                if alive[ln]:
                    status[b0 + ln] = INTERRUPTED
                    fail_k[b0 + ln] = k
                    alive[ln] = False
            break
        if k % PROGRESS_EVERY == 0:
            for ln in range(nl):
                done[b0 + ln] = k
        for ln in range(nl):
            if not alive[ln]:
                continue
            b = b0 + ln
            r = ref[b]
            for i in range(n):
                qs[i] = qL[i, ln]
                dqs[i] = dqL[i, ln]
            for i in range(n):
                if not (np.isfinite(qs[i]) and np.isfinite(dqs[i])):
                    status[b] = NONFINITE
                    fail_joint[b] = i
                    break
                if abs(dqs[i]) > max_speed[b] or abs(qs[i] - qd[r, k, i]) > max_error[b]:
                    status[b] = DIVERGED
                    fail_joint[b] = i
                    break
            if status[b] != OK:
                fail_k[b] = k
                alive[ln] = False
                continue
            nb = (nom[0][b], nom[1][b], nom[2][b], nom[3][b], nom[4][b], nom[5][b])
            smc_rbf_step_ws(
                nb, lam[b], kgain[b], eta[b], mu1[b], mu2[b], width[b], gain[b], leak[b],
                law_sign[b], ts, qs, dqs, qd[r, k], dqd[r, k], ddqd[r, k], W[b], tau,
                out_dhat[b, k], out_s[b, k], W_next, cws,
            )  # fmt: skip
            W[b][:, :] = W_next
            fric_now = t >= fric_onset[b]
            eff_now = t >= eff_onset[b]
            for i in range(n):
                out_q[b, k, i] = qs[i]
                out_dq[b, k, i] = dqs[i]
                out_tau[b, k, i] = tau[i]
                d = 0.0
                if fric_now:
                    d += fb[b, i] * dqs[i] + fc[b, i] * np.tanh(dqs[i] / fpsi[b, i])
                if eff_now:
                    d -= (alpha[b, i] - 1.0) * tau[i]
                out_d[b, k, i] = d
                tauL[i, ln] = tau[i]
        if k == n_samples - 1:
            break
        t_end = (k + 1) * ts
        for ln in range(nl):
            seg_start[ln] = t
        while True:
            any_active = False
            for ln in range(nl):
                b = b0 + ln
                act[ln] = alive[ln] and seg_start[ln] < t_end
                if not act[ln]:
                    fric[ln] = False
                    h[ln] = 1.0  # any finite step: the lane's results are discarded
                    continue
                any_active = True
                s0 = seg_start[ln]
                e = t_end
                if s0 < fric_onset[b] < e:
                    e = fric_onset[b]
                if s0 < eff_onset[b] < e:
                    e = eff_onset[b]
                seg_end[ln] = e
                fric[ln] = s0 >= fric_onset[b]
                eff_on = s0 >= eff_onset[b]
                for i in range(n):
                    tau_effL[i, ln] = alpha[b, i] * tauL[i, ln] if eff_on else tauL[i, ln]
                h[ln] = (e - s0) / substeps
            if not any_active:
                break
            for _ in range(substeps):
                for ln in range(nl):
                    ok[ln] = True
                _step(plantL, qL, dqL, tau_effL, fbL, fcL, fpsiL, fric, h, qn, dqn, ws,
                      ta, tc, tm, gamma, ok)  # fmt: skip
                for ln in range(nl):
                    if not act[ln]:
                        continue
                    if ok[ln]:
                        for i in range(n):
                            qL[i, ln] = qn[i, ln]
                            dqL[i, ln] = dqn[i, ln]
                    else:
                        b = b0 + ln
                        status[b] = NONFINITE
                        fail_k[b] = k + 1
                        fail_joint[b] = 0
                        alive[ln] = False
                        act[ln] = False
            for ln in range(nl):
                if act[ln]:
                    seg_start[ln] = seg_end[ln]
    for ln in range(nl):
        b = b0 + ln
        if status[b] != OK:
            for kk in range(fail_k[b], n_samples):
                for i in range(n):
                    out_q[b, kk, i] = np.nan
                    out_dq[b, kk, i] = np.nan
                    out_tau[b, kk, i] = np.nan
                    out_d[b, kk, i] = np.nan
                    out_dhat[b, kk, i] = np.nan
                    out_s[b, kk, i] = np.nan
        else:
            done[b] = n_samples
