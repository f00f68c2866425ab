"""``sta``: super-twisting sliding-mode control on the nominal arm.

Levant's super-twisting algorithm (Levant, *Int. J. Control* 58(6), 1993; gain conditions
and a Lyapunov proof: Moreno & Osorio, *IEEE TAC* 57(4), 2012) acting on the paper's
sliding variable, with the paper's ``e = q - qd`` (:mod:`ftcarm.components.controllers.smc`)::

    s   = ė + λ e
    w   = -k1 |s|^½ sign(s) + v                       (per joint, rad/s²)
    v̇   = -k2 sign(s)
    τ   = M(q)(q̈d - λ ė + w) + C(q, q̇)(q̇d - λ e) + G(q)

Torque scaling: the twisting terms are accelerations, multiplied by the nominal M(q)
together with the equivalent control's. On the plant ``M q̈ + C q̇ + G + d = τ`` this gives
per joint ``ṡ = w + ϱ``, ``ϱ = -M⁻¹(C s + d)``, the standard super-twisting form, decoupled
on the nominal arm; so k1 is in rad^½/s^{3/2}, k2 in rad/s³, and a bound ``|ϱ̇| ≤ L``
(rad/s³) gives Levant's classic gains ``k1 = 1.5 √L``, ``k2 = 1.1 L`` (:func:`levant_gains`).
In sliding v → -ϱ, so ``D̂ = M(q) v`` (N·m) estimates d (and C s, which vanishes on s = 0);
it is logged as ``d_hat``. ``sign(0) = 0``.

Discrete: τ is computed at each sample from the measured state and held over Ts; the
state v (n) integrates by forward Euler, ``v_{k+1} = v_k - Ts k2 sign(s_k)``, v(0) = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ftcarm.components import Context, ControllerSpec, Signal, param
from ftcarm.components.controllers.smc import SlidingSurface
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "sta"


def levant_gains(L: Any) -> tuple[np.ndarray, np.ndarray]:
    """Levant's gains for a bound ``L`` on the perturbation's rate (rad/s³):
    ``k1 = 1.5 √L``, ``k2 = 1.1 L``."""
    L = np.asarray(L, dtype=float)
    return 1.5 * np.sqrt(L), 1.1 * L


# The paper arm's bound L_i = (b + c/ψ_i) max|q̈d_i| / (α m_i) (docs/controllers.md, sta),
# rounded up: the friction of eq. (5) (b = 5, c = 50 N·m, ψ = 0.05, 0.05, 0.025, 0.35),
# the reference's largest acceleration, the efficiency α = 0.5 of eq. (30), and the least
# effective inertia along the reference.
PAPER_L = (1500.0, 1600.0, 6000.0, 750.0)
_K1, _K2 = levant_gains(PAPER_L)
PAPER_K1 = tuple(round(float(x), 3) for x in _K1)  # (58.095, 60.0, 116.19, 41.079)
PAPER_K2 = tuple(round(float(x), 3) for x in _K2)  # (1650, 1760, 6600, 825)


@dataclass(frozen=True)
class STAParams(SlidingSurface):
    """Sliding surface and super-twisting gains per joint; defaults for the paper arm.

    λ is Table 1's; k1, k2 are Levant's gains (:func:`levant_gains`, rounded to 0.001) for
    the paper arm's bound ``L = (1500, 1600, 6000, 750) rad/s³`` on the rate of the lumped
    disturbance in acceleration units (docs/controllers.md, sta).
    """

    k1: tuple[float, ...] = param(PAPER_K1, "gain of the |s|^1/2 term", unit="rad^½/s^(3/2)",
                                  per_joint=True, min=0.0)  # fmt: skip
    k2: tuple[float, ...] = param(PAPER_K2, "gain of the integral term v", unit="rad/s³",
                                  per_joint=True, min=0.0)  # fmt: skip
    kind = NAME


Params = STAParams


RULE_KEYS = ("lambda", "k1", "k2")
default_params = paper_defaults(NAME, Params, RULE_KEYS)
RULE_SWITCH = 0.5  # rad/s: smc's rule's largest change of s per sample (smc.SWITCH_STEP)


def gain_rule(scale: Any) -> STAParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``λ = ω`` and Levant's gains
    for ``L = 0.5 rad/s · ω / Ts`` on every joint: a disturbance of smc's rule's size (an
    acceleration of 0.5 rad/s per sample) changing at the loop's bandwidth ω."""
    n = len(scale.m)
    k1, k2 = levant_gains(np.full(n, RULE_SWITCH * scale.omega / scale.ts))
    return STAParams(lam=(float(scale.omega),) * n, k1=tuple(float(x) for x in k1),
                     k2=tuple(float(x) for x in k2))  # fmt: skip


LAYOUT = ControllerLayout(
    params=Layout("sta_params", (Field("lam", ("n",), "λ"), Field("k1", ("n",), "k1"),
                                 Field("k2", ("n",), "k2"))),
    state=Layout("sta_state", (Field("v", ("n",), "the integral term"),), writable=True),
    work=Layout("sta_work", (Field("a", ("n",), "the commanded acceleration"),
                             Field("b", ("n",), "the velocity term")), writable=True),
)  # fmt: skip
"""What :func:`step` reads and writes: gains, the integral term v (zero at the start), scratch."""


def pack(params: STAParams, ctx: Context) -> dict[str, Any]:
    return {"lam": params.lam, "k1": params.k1, "k2": params.k2}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """One sample of super-twisting SMC.

    ``τ = M(q) a + C(q, dq) b + G(q)`` with ``a = ddqd - lam de - k1 |s|^½ sign(s) + v``,
    ``b = dqd - lam e``, ``e = q - qd``, ``s = de + lam e``; ``v_next = v - ts k2 sign(s)``.
    Signals: ``signals[0]`` = D̂ = M(q) v, ``signals[1]`` = s.
    """
    n = q.shape[0]
    lam, k1, k2 = p.lam, p.k1, p.k2
    v, v_next = x.v, x_next.v
    a, b = w.a, w.b
    d_hat = signals[0]
    s = signals[1]
    for i in range(n):
        e = q[i] - qd[i]
        de = dq[i] - dqd[i]
        s[i] = de + lam[i] * e
        sg = 0.0
        if s[i] > 0.0:
            sg = 1.0
        elif s[i] < 0.0:
            sg = -1.0
        a[i] = ddqd[i] - lam[i] * de - k1[i] * np.sqrt(abs(s[i])) * sg + v[i]
        b[i] = dqd[i] - lam[i] * e
        v_next[i] = v[i] - ts * k2[i] * sg
    for i in range(n):
        acc = G[i]
        est = 0.0
        for j in range(n):
            acc += M[i, j] * a[j] + C[i, j] * b[j]
            est += M[i, j] * v[j]
        tau[i] = acc
        d_hat[i] = est


SPEC = ControllerSpec(
    name=NAME,
    summary="super-twisting SMC, w = -k1 |s|^1/2 sign(s) + v, v' = -k2 sign(s), scaled by M(q)",
    equations="docs/controllers.md (sta); Levant 1993; Moreno & Osorio 2012",
    params=Params,
    default_params=default_params,
    terms="MCG",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=(
        Signal("d_hat", "Nm", "the integral term as a torque, D̂ = M(q) v", role="estimate"),
        Signal("s", "rad_s", "the sliding variable s = ė + λ e", role="sliding"),
    ),
    state="the integral term v (n)",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
