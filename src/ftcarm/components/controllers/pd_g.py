"""``pd_g``: PD control plus gravity compensation.

The classic joint-space law (Takegaki & Arimoto, 1981; Spong, Hutchinson & Vidyasagar,
*Robot Modeling and Control*, 2006, §8.4), with this controller's own error convention
``e = qd - q`` (the reference minus the measured angle, so positive gains push toward
the reference)::

    τ = Kp e + Kd ė + G(q),    e = qd - q,  ė = q̇d - q̇

``G`` is the gravity of the nominal arm; nothing else of the model is used. Without
faults and for a constant reference it is globally asymptotically stable for any
positive gains; it has no term against friction or an actuator loss, which is what a
comparison with the fault-tolerant controllers shows. Discrete: τ is computed at each
sample from the measured state and held over Ts; no state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numba import njit

from ftcarm.components import Context, ControllerSpec, param
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "pd_g"

PAPER_KP = (110.0, 155.0, 75.0, 40.0)
PAPER_KD = (11.0, 15.5, 7.5, 4.0)


@dataclass(frozen=True)
class PDGParams:
    """Proportional and derivative gains per joint; defaults for the paper arm.

    The defaults put each joint's loop at ω = 20 rad/s, critically damped, on the largest
    diagonal entry of the paper arm's M along its reference (0.273, 0.389, 0.185,
    0.104 kg·m²): ``Kp = ω² M_ii``, ``Kd = 2 ω M_ii``, rounded. Sampled at Ts = 0.01 s
    the derivative loop needs ``Kd Ts / M_ii < 2``; 400 N·m·s/rad-scale gains make the
    light fourth joint diverge within 0.1 s.
    """

    kp: tuple[float, ...] = param(PAPER_KP, "proportional gain Kp", unit="N·m/rad",
                                  per_joint=True, min=0.0)  # fmt: skip
    kd: tuple[float, ...] = param(PAPER_KD, "derivative gain Kd", unit="N·m·s/rad",
                                  per_joint=True, min=0.0)  # fmt: skip
    kind = NAME


Params = PDGParams


RULE_KEYS = ("kp", "kd")
default_params = paper_defaults(NAME, Params, RULE_KEYS)


def gain_rule(scale: Any) -> PDGParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``Kp = ω² m_i``, ``Kd = 2 ω
    m_i``, critically damped at ω."""
    w, m = scale.omega, scale.m
    return PDGParams(kp=tuple(w * w * m), kd=tuple(2.0 * w * m))


LAYOUT = ControllerLayout(
    params=Layout("pd_g_params", (Field("kp", ("n",), "Kp"), Field("kd", ("n",), "Kd"))),
    state=Layout("pd_g_state", writable=True),
    work=Layout("pd_g_work", writable=True),
)
"""What :func:`step` reads: the gains; no state, no scratch."""


def pack(params: PDGParams, ctx: Context) -> dict[str, Any]:
    return {"kp": params.kp, "kd": params.kd}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """``τ = Kp (qd - q) + Kd (q̇d - q̇) + G(q)``; ``p``: :data:`LAYOUT`'s named views."""
    n = q.shape[0]
    for i in range(n):
        tau[i] = p.kp[i] * (qd[i] - q[i]) + p.kd[i] * (dqd[i] - dq[i]) + G[i]


SPEC = ControllerSpec(
    name=NAME,
    summary="PD plus gravity compensation, tau = Kp e + Kd de + G(q), e = qd - q",
    equations="docs/controllers.md (pd_g); Spong et al. 2006, §8.4",
    params=Params,
    default_params=default_params,
    terms="G",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=(),
    state="none",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
