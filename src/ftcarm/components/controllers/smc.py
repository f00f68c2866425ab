"""``smc``: the paper's passive FTC, sliding-mode control on the nominal arm.

Eqs. (10), (13)-(15) of the paper (docs/paper.md §3), with ``e = q - qd``::

    s   = ė + λ e
    τ   = M(q)(q̈d - λ ė) + C(q, q̇)(q̇d - λ e) + G(q) - k s - η sign(s) + D̂

``C`` is the Christoffel-form Coriolis matrix of the nominal arm; ``sign(0) = 0``. Plain
SMC has ``D̂ = 0``; :mod:`ftcarm.components.controllers.smc_rbf` adds the RBF estimate
``D̂ = Ŵᵀ H(q, qd)`` with the same compiled law (this module's :func:`step` with m > 0
neurons), and :mod:`ftcarm.components.controllers.smc_bl` replaces ``sign(s)`` by ``sat(s/φ)`` with
it too (a packed boundary layer φ > 0; smc and smc_rbf pack φ = 0, which is ``sign(s)``
exactly). Discrete: τ is computed at each sample from the measured state and held.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ftcarm.components import Context, ControllerSpec, Signal, param
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "smc"

# Table 1: λ = 6.5 diag(6.5, 6.5, 6, 6), η = 6.5 diag(6.5, 6.5, 6, 6), k = 3.5 diag(3, 3, 3, 2).
TABLE1_LAMBDA = (42.25, 42.25, 39.0, 39.0)
TABLE1_ETA = (42.25, 42.25, 39.0, 39.0)
TABLE1_K = (10.5, 10.5, 10.5, 7.0)

LAWS = {"consistent": 1.0, "printed": -1.0}
MIN_WIDTH = 1e-6  # rad: the smallest Gaussian width b (RBFParams.width)
CENTER_LAYOUTS = ("paper", "grid", "lhs")


@dataclass(frozen=True)
class RBFParams:
    """RBF network of eqs. (6)-(9); defaults are Table 1."""

    neurons: int = param(100, "hidden neurons m", integer=True, min=1, sweep=False)
    # Bounded below so that 1 / b² stays finite in the compiled law (b = 1e-300 made b²
    # underflow to 0 and the kernel raise ZeroDivisionError); at b = 1e-6 rad every neuron
    # already reads 0 a micro-radian away from its centre.
    width: float = param(10.0, "Gaussian width b", unit="rad", min=MIN_WIDTH)
    gain: float = param(0.4, "adaptation gain Δ", min=0.0)
    leakage: float = param(0.15, "leakage ρ", min=0.0)
    law: str = param("consistent", "adaptation law: 'consistent' (Lyapunov, docs/paper.md "
                     "§3.4) or 'printed' (eq. (9) as printed)", choices=tuple(LAWS))  # fmt: skip
    centers: str = param("paper", "centre layout: every centre at center_value ('paper'), or "
                         "spread over the reference's range", choices=CENTER_LAYOUTS)  # fmt: skip
    center_value: float = param(0.5, "value of every centre component, centers = 'paper'",
                                unit="rad")  # fmt: skip
    spread: float = param(0.3, "margin beyond the reference's joint range, 'grid' and 'lhs'",
                          unit="rad", min=0.0, tune=False)  # fmt: skip


@dataclass(frozen=True)
class SlidingSurface:
    """The sliding surface ``s = ė + λ e`` (smc, smc_rbf, smc_bl, sta: declared once)."""

    lam: tuple[float, ...] = param(TABLE1_LAMBDA, "sliding-surface slope λ", unit="1/s",
                                   key="lambda", per_joint=True, positive=True)  # fmt: skip


@dataclass(frozen=True)
class SlidingGains(SlidingSurface):
    """λ and the paper law's switching and reaching gains (smc, smc_rbf, smc_bl)."""

    eta: tuple[float, ...] = param(TABLE1_ETA, "switching gain η", unit="N·m",
                                   per_joint=True, min=0.0)  # fmt: skip
    k: tuple[float, ...] = param(TABLE1_K, "reaching gain k", unit="N·m·s/rad",
                                 per_joint=True, min=0.0)  # fmt: skip


@dataclass(frozen=True)
class SMCParams(SlidingGains):
    """Sliding-mode gains (diagonals); defaults are Table 1. ``rbf=None`` is plain SMC."""

    rbf: RBFParams | None = param(None, "RBF network (smc_rbf only)")

    @property
    def kind(self) -> str:
        return "smc" if self.rbf is None else "smc_rbf"


RULE_KEYS = ("lambda", "eta", "k")
default_params = paper_defaults(NAME, SMCParams, RULE_KEYS)
SWITCH_STEP = 0.5  # rad/s: the largest change of s per sample from the switching term


def gain_rule(scale: Any) -> SMCParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``λ = ω``, ``k = 2 ω m_i``,
    ``η = 0.5 rad/s · m_i / Ts``."""
    w, m = scale.omega, scale.m
    return SMCParams(lam=(w,) * len(m), eta=tuple(SWITCH_STEP * m / scale.ts),
                     k=tuple(2.0 * w * m))  # fmt: skip


def rbf_centers(rbf: RBFParams, n: int, q_range: tuple | None, seed: int) -> np.ndarray:
    """Centres ``(m, 2n)``: columns ``[:n]`` are μ1 (for q), ``[n:]`` μ2 (for qd).

    ``paper``: every centre equal (Table 1), so the m neurons act as one adaptive
    term. ``grid``: m points spread evenly along the diagonal of the reference's
    joint range (widened by ``spread``). ``lhs``: a Latin hypercube over that box
    (``scipy.stats.qmc``), seeded.
    """
    m = rbf.neurons
    if rbf.centers == "paper" or q_range is None:
        return np.full((m, 2 * n), rbf.center_value)
    lo = np.asarray(q_range[0]) - rbf.spread
    hi = np.asarray(q_range[1]) + rbf.spread
    if rbf.centers == "grid":
        u = np.linspace(0.0, 1.0, m)[:, None] * np.ones(n)
    else:
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=n, seed=seed).random(m)
    mu = lo + u * (hi - lo)
    return np.hstack([mu, mu])


LAYOUT = ControllerLayout(
    params=Layout("smc_params", (
        Field("lam", ("n",), "sliding-surface slope λ"),
        Field("k", ("n",), "reaching gain k"),
        Field("eta", ("n",), "switching gain η"),
        Field("phi", ("n",), "boundary layer φ (0: sign(s))"),
        Field("width", (), "Gaussian width b"),
        Field("gain", (), "adaptation gain Δ"),
        Field("leak", (), "leakage ρ"),
        Field("law_sign", (), "+1 the consistent law, -1 the printed one"),
        Field("mu1", ("n", "m"), "centres for q, one column per neuron"),
        Field("mu2", ("n", "m"), "centres for qd, one column per neuron"),
    )),
    state=Layout("smc_state", (Field("W", ("m", "n"), "the RBF weights Ŵ"),), writable=True),
    work=Layout("smc_work", (Field("H", ("m",), "hidden layer"), Field("a", ("n",)),
                             Field("v", ("n",))), writable=True),
)  # fmt: skip
"""What :func:`step` reads and writes, declared once
(:class:`ftcarm.components.specs.ControllerLayout`)."""


def pack(params: SMCParams, ctx: Context) -> dict[str, Any]:
    """:data:`LAYOUT`'s parameters (:func:`pack_law`), with the boundary layer φ = 0:
    ``sign(s)``."""
    return pack_law(params.lam, params.k, params.eta, np.zeros(ctx.n), params.rbf, ctx)


def pack_law(lam: Any, k: Any, eta: Any, phi: Any, rbf: RBFParams | None,
             ctx: Context) -> dict[str, Any]:  # fmt: skip
    """The parameters :func:`step` reads: gains and boundary layer φ (n each; φ_i = 0 is
    ``sign(s_i)``), then the network's (no neurons for ``rbf=None``)."""
    n = ctx.n
    if rbf is None:
        head = (1.0, 0.0, 0.0, 1.0)
        mu = np.zeros((0, 2 * n))
    else:
        head = (rbf.width, rbf.gain, rbf.leakage, LAWS[rbf.law])
        mu = rbf_centers(rbf, n, ctx.q_range, ctx.seed)
    return dict(lam=lam, k=k, eta=eta, phi=phi, **dict(zip(("width", "gain", "leak", "law_sign"),
                head, strict=True)), mu1=mu[:, :n].T, mu2=mu[:, n:].T)  # fmt: skip


@njit(cache=True)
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


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """One sample of SMC (eqs. 10, 13-15) plus the RBF estimate (eqs. 6-9, 21).

    ``u = M(q)(ddqd - lam de) + C(q, dq)(dqd - lam e) - k s + G(q) - eta sw(s) + W^T H``
    with ``e = q - qd``, ``s = de + lam e``, ``sw(s_i) = sign(s_i)`` for a packed
    ``phi_i = 0`` (smc, smc_rbf) and ``sat(s_i / phi_i)`` for ``phi_i > 0`` (smc_bl).
    Plain SMC is this with zero neurons, so ``D̂ = 0``. Adaptation, forward Euler over ``ts``:
    ``W_next = W - ts gain (law_sign H s^T + leak |s| W)``; ``law_sign = +1`` is
    the Lyapunov-consistent law of docs/paper.md §3.4, ``-1`` the sign printed as eq. (9).
    Signals: ``signals[0]`` = D̂, ``signals[1]`` = s.
    """
    n = q.shape[0]
    m = x.W.shape[0]
    lam, kgain, eta, phi = p.lam, p.k, p.eta, p.phi
    width, gain, leak, law_sign = p.width, p.gain, p.leak, p.law_sign
    W, W_next = x.W, x_next.W
    H, a, v = w.H, w.a, w.v
    d_hat = signals[0]
    s = signals[1]
    for i in range(n):
        e = q[i] - qd[i]
        de = dq[i] - dqd[i]
        s[i] = de + lam[i] * e
        a[i] = ddqd[i] - lam[i] * de
        v[i] = dqd[i] - lam[i] * e
    rbf_hidden(q, qd, p.mu1, p.mu2, width, H)
    snorm = 0.0
    for i in range(n):
        snorm += s[i] * s[i]
    snorm = np.sqrt(snorm)
    for i in range(n):
        acc = G[i] - kgain[i] * s[i]
        for j in range(n):
            acc += M[i, j] * a[j] + C[i, j] * v[j]
        sg = 0.0
        if phi[i] > 0.0:  # boundary layer: sat(s / phi)
            sg = s[i] / phi[i]
            if sg > 1.0:
                sg = 1.0
            elif sg < -1.0:
                sg = -1.0
        elif s[i] > 0.0:  # phi = 0: sign(s), sign(0) = 0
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


SIGNAL_LIST = (
    Signal("d_hat", "Nm", "the RBF estimate D̂ = Ŵᵀ H (zero for plain SMC)", role="estimate"),
    Signal("s", "rad_s", "the sliding variable s = ė + λ e", role="sliding"),
)

SPEC = ControllerSpec(
    name=NAME,
    summary="sliding-mode control (the paper's passive FTC)",
    equations="docs/paper.md §3.2, eqs. (10), (13)-(15); Table 1 gains",
    params=SMCParams,
    default_params=default_params,
    terms="MCG",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=SIGNAL_LIST,
    state="Ŵ (m, n) flat, one row per neuron; empty for plain SMC",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
    size_key="rbf.neurons",
    label="SMC",
    colour="tab:blue",  # the paper (§4.3): black the reference, blue SMC, red SMC-RBFNN
    paper_rmse_deg=(5.1409, 5.2411, 5.5501, 3.4810),
)
Params = SMCParams
