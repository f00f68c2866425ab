"""``pid``: PID control plus gravity feed-forward.

The textbook joint-space PID (Spong, Hutchinson & Vidyasagar, *Robot Modeling and
Control*, 2006, §8.3-§8.4; Åström & Hägglund, *PID Controllers*, 1995) with the gravity of
the nominal arm fed forward, and with this controller's own error convention ``e = qd - q``
(as :mod:`ftcarm.components.controllers.pd_g`, of which it is the version with an integral)::

    τ_k = Kp e_k + Ki z_k + Kd ė_k + G(q_k),    e = qd - q,  ė = q̇d - q̇
    z_{k+1} = z_k + Ts e_k,  z_0 = 0

Discrete: τ is computed at each sample from the measured state and held over Ts; the
integral ``z`` (n) is the controller's state, the forward-Euler sum of the held error, so
``τ_k`` uses the error up to the previous sample. The integral removes the steady error a
constant disturbance leaves under PD + G (a torque bias, the Coulomb share of friction);
against a loss of efficiency or a moving reference it is no estimator. Every gain must be
positive (a zero gain is pd_g, or P + D alone).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ftcarm.components import Context, ControllerSpec, param
from ftcarm.components.controllers import pd_g
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "pid"

OMEGA = 20.0  # rad/s: pd_g's bandwidth on the paper arm
INTEGRAL_RATIO = 0.1  # Ki = 0.1 ω Kp: well inside m s³ + Kd s² + Kp s + Ki's Routh bound
PAPER_KP, PAPER_KD = pd_g.PAPER_KP, pd_g.PAPER_KD
PAPER_KI = tuple(INTEGRAL_RATIO * OMEGA * k for k in PAPER_KP)


@dataclass(frozen=True)
class PIDParams:
    """Proportional, integral and derivative gains per joint; defaults for the paper arm:
    pd_g's Kp and Kd (ω = 20 rad/s, critically damped) and ``Ki = 0.1 ω Kp``. On an inertia
    m the loop ``m s³ + Kd s² + Kp s + Ki`` is stable for ``Ki < Kd Kp / m = 2 ω³ m``; the
    default is a twentieth of that."""

    kp: tuple[float, ...] = param(PAPER_KP, "proportional gain Kp", unit="N·m/rad",
                                  per_joint=True, positive=True)  # fmt: skip
    ki: tuple[float, ...] = param(PAPER_KI, "integral gain Ki", unit="N·m/(rad·s)",
                                  per_joint=True, positive=True)  # fmt: skip
    kd: tuple[float, ...] = param(PAPER_KD, "derivative gain Kd", unit="N·m·s/rad",
                                  per_joint=True, positive=True)  # fmt: skip
    kind = NAME


Params = PIDParams


RULE_KEYS = ("kp", "ki", "kd")
default_params = paper_defaults(NAME, Params, RULE_KEYS)


def gain_rule(scale: Any) -> PIDParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): pd_g's ``Kp = ω² m_i``,
    ``Kd = 2 ω m_i`` and ``Ki = 0.1 ω Kp``."""
    pd = pd_g.gain_rule(scale)
    ki = INTEGRAL_RATIO * scale.omega * np.asarray(pd.kp)
    return PIDParams(kp=pd.kp, ki=tuple(ki), kd=pd.kd)


LAYOUT = ControllerLayout(
    params=Layout("pid_params", (Field("kp", ("n",), "Kp"), Field("ki", ("n",), "Ki"),
                                 Field("kd", ("n",), "Kd"))),
    state=Layout("pid_state", (Field("z", ("n",), "the integral of the error"),), writable=True),
    work=Layout("pid_work", writable=True),
)  # fmt: skip
"""What :func:`step` reads and writes: the gains and the integral z (zero at the start)."""


def pack(params: PIDParams, ctx: Context) -> dict[str, Any]:
    return {"kp": params.kp, "ki": params.ki, "kd": params.kd}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """``τ = Kp e + Ki z + Kd ė + G(q)``, ``z_next = z + Ts e``, ``e = qd - q``."""
    n = q.shape[0]
    z, z_next = x.z, x_next.z
    for i in range(n):
        e = qd[i] - q[i]
        tau[i] = p.kp[i] * e + p.ki[i] * z[i] + p.kd[i] * (dqd[i] - dq[i]) + G[i]
        z_next[i] = z[i] + ts * e


SPEC = ControllerSpec(
    name=NAME,
    summary="PID plus gravity feed-forward, tau = Kp e + Ki int(e) + Kd de + G(q), e = qd - q",
    equations="docs/controllers.md (pid); Spong et al. 2006, §8.3-§8.4",
    params=Params,
    default_params=default_params,
    terms="G",
    step=step,
    layout=LAYOUT,
    pack=pack,
    state="the integral z (n) of the error",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
