"""``ctc``: computed-torque control (inverse dynamics plus a PD loop on the acceleration).

The classic feedback linearisation of a manipulator (Spong, Hutchinson & Vidyasagar,
*Robot Modeling and Control*, 2006, §8.3; Craig, *Introduction to Robotics*, §10.6), with
this controller's own error convention ``e = qd - q`` (the reference minus the measured
angle, as :mod:`ftcarm.components.controllers.pd_g`)::

    τ = M(q)(q̈d + Kd ė + Kp e) + C(q, q̇) q̇ + G(q),    e = qd - q,  ė = q̇d - q̇

``M``, ``C`` (Christoffel form, multiplying the measured q̇) and ``G`` are the nominal
arm's. On an exact model every joint's error obeys ``ë + Kd ė + Kp e = 0``, decoupled;
the gains are accelerations per unit error (Kp in 1/s², Kd in 1/s), so they do not scale
with the arm. It has no term against friction or an actuator loss: a lumped disturbance
d leaves ``ë + Kd ė + Kp e = M⁻¹ d``. Discrete: τ is computed at each sample from the
measured state and held over Ts; no state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numba import njit

from ftcarm.components import Context, ControllerSpec, param
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "ctc"

PAPER_OMEGA = 20.0  # rad/s: pd_g's bandwidth on the paper arm
PAPER_KP = (PAPER_OMEGA**2,) * 4
PAPER_KD = (2.0 * PAPER_OMEGA,) * 4


@dataclass(frozen=True)
class CTCParams:
    """The error dynamics' gains per joint, ``ë + Kd ė + Kp e = 0``; defaults for the paper arm.

    The defaults put every joint at ω = 20 rad/s (pd_g's bandwidth), critically damped:
    ``Kp = ω² = 400 1/s²``, ``Kd = 2 ω = 40 1/s``. Sampled and held, a joint's error loop
    on the exact model (``e_{k+1} = e_k + Ts ė_k + Ts²/2 a_k``, ``ė_{k+1} = ė_k + Ts a_k``)
    is stable for ``ω Ts < 1`` at these ratios; ω Ts = 0.2 here (spectral radius 0.85).
    """

    kp: tuple[float, ...] = param(PAPER_KP, "proportional gain Kp", unit="1/s²",
                                  per_joint=True, min=0.0)  # fmt: skip
    kd: tuple[float, ...] = param(PAPER_KD, "derivative gain Kd", unit="1/s",
                                  per_joint=True, min=0.0)  # fmt: skip
    kind = NAME


Params = CTCParams


RULE_KEYS = ("kp", "kd")
default_params = paper_defaults(NAME, Params, RULE_KEYS)


def gain_rule(scale: Any) -> CTCParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``Kp = ω²``, ``Kd = 2 ω``
    with the rule's ω, critically damped; the inertia is in M(q), so no ``m_i``."""
    w, n = scale.omega, len(scale.m)
    return CTCParams(kp=(w * w,) * n, kd=(2.0 * w,) * n)


LAYOUT = ControllerLayout(
    params=Layout("ctc_params", (Field("kp", ("n",), "Kp"), Field("kd", ("n",), "Kd"))),
    state=Layout("ctc_state", writable=True),
    work=Layout("ctc_work", (Field("a", ("n",), "the commanded acceleration"),), writable=True),
)
"""What :func:`step` reads and writes: the gains, no state, the scratch a."""


def pack(params: CTCParams, ctx: Context) -> dict[str, Any]:
    return {"kp": params.kp, "kd": params.kd}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """``τ = M(q) a + C(q, q̇) q̇ + G(q)``, ``a = q̈d + Kd (q̇d - q̇) + Kp (qd - q)``."""
    n = q.shape[0]
    a = w.a
    for i in range(n):
        a[i] = ddqd[i] + p.kd[i] * (dqd[i] - dq[i]) + p.kp[i] * (qd[i] - q[i])
    for i in range(n):
        acc = G[i]
        for j in range(n):
            acc += M[i, j] * a[j] + C[i, j] * dq[j]
        tau[i] = acc


SPEC = ControllerSpec(
    name=NAME,
    summary="computed torque, tau = M(q)(ddqd + Kd de + Kp e) + C(q, dq) dq + G(q), e = qd - q",
    equations="docs/controllers.md (ctc); Spong et al. 2006, §8.3",
    params=Params,
    default_params=default_params,
    terms="MCG",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=(),
    state="none",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
