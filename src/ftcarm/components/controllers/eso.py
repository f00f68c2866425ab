"""``eso``: computed torque with a linear extended-state observer per joint (ADRC).

Active disturbance rejection (Han, "From PID to active disturbance rejection control",
IEEE TIE 2009) with Gao's bandwidth parameterisation (Gao, "Scaling and bandwidth-
parameterization based controller tuning", ACC 2003), the observer in its discrete
"current estimator" form (Miklosovic, Radke & Gao, "Discrete implementation and
generalization of the extended state observer", ACC 2006). With this controller's own
error convention ``e = qd - q``::

    u   = q̈d + Kd ė + Kp e - ẑ3          (per joint, acceleration units)
    τ   = M(q) u + C(q, q̇) q̇ + G(q)

On the nominal arm the plant ``M q̈ + C q̇ + G = τ - d`` (eq. (2)) then reads, joint by
joint, ``q̈ = u + f`` with ``f = -M(q)⁻¹ d``: the lumped disturbance in acceleration
units (with a plant that differs from the nominal arm, its model error too). Each joint
has an observer of the extended state ``(q, q̇, f)``, whose model is ``q̈ = u + f``,
``ḟ = 0``, measured output ``y = q``. Its known input is the command ``u`` *after* the
``-ẑ3`` compensation: that is the acceleration the joint is given, so the model is the
plant's and ``ẑ3 → f``. (Fed the command before compensation, ``u0 = u + ẑ3``, the
observer would model ``q̈ = u0 + f`` while the joint sees ``u0 - ẑ3 + f``: ẑ3 would
estimate ``f - ẑ3``, and in steady state settle at ``f / 2``.)

Discrete, at the sample time Ts (τ computed at each sample and held): the continuous
ESO (β1 = 3ω_o, β2 = 3ω_o², β3 = ω_o³) under forward Euler has its error poles at
``1 - ω_o Ts`` and is unstable for ``ω_o Ts > 2``, and it uses the sample ``y_k`` one
sample late. This module uses the exact zero-order-hold model of the extended chain
instead (exact for a held ``u`` and a constant ``f``) and corrects with the current
sample before ``u_k`` is computed::

    z̄_k   = Φ ẑ_{k-1} + Γ u_{k-1}          Φ = [[1, Ts, Ts²/2], [0, 1, Ts], [0, 0, 1]]
    ẑ_k   = z̄_k + L (q_k - z̄1_k)           Γ = [Ts²/2, Ts, 0]
    L     = [1 - β³, 3 (1 - β)² (1 + β) / (2 Ts), (1 - β)³ / Ts²],   β = exp(-ω_o Ts)

so the estimation error obeys ``ε_k = (I - L [1 0 0]) Φ ε_{k-1}``, whose three
eigenvalues are all β: stable for every ω_o > 0, the continuous design's poles ``-ω_o``
mapped by ``z = exp(s Ts)``. The state is the prediction ``z̄`` (3n: z̄1, z̄2, z̄3 of every
joint) and a flag; at the first sample the prediction is the measurement,
``z̄_0 = (q_0, q̇_0, 0)``, so the first innovation is zero. Signal ``d_hat = -M(q) ẑ3``:
the estimate of ``d`` in torque units, the sign of the logged ``d``.

Default ω_o = 5 ω = 1/Ts = 100 rad/s (β = 0.37): on one joint (a double integrator
under the zero-order hold, the PD at ω = 20 rad/s, an input gain b times the nominal
one) the loop is stable for b in (0.16, 5), the top being the PD's own limit
``b Kd Ts < 2``. A faster observer narrows it (ω_o = 200: (0.14, 3.3); deadbeat,
β → 0: (0.12, 2.4)) and passes more of a sensor's noise on to ẑ3, through
``L3 = (1 - β)³ / Ts²``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ftcarm.components import Context, ControllerSpec, Signal, param
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "eso"

OMEGA = 20.0  # rad/s: the PD loop's bandwidth, critically damped
PAPER_KP = (OMEGA * OMEGA,) * 4
PAPER_KD = (2.0 * OMEGA,) * 4
OBSERVER_RATIO = 5.0  # ω_o / ω, at most 1 / Ts
PAPER_OMEGA_O = (OBSERVER_RATIO * OMEGA,) * 4


@dataclass(frozen=True)
class ESOParams:
    """Acceleration-level PD gains and the observer bandwidth, per joint; paper-arm defaults.

    ``Kp = ω²``, ``Kd = 2 ω`` at ω = 20 rad/s (critically damped); ``ω_o = 5 ω = 100 rad/s``
    (``ω_o Ts = 1``, error poles at β = exp(-ω_o Ts) = 0.37 at Ts = 0.01 s).
    """

    kp: tuple[float, ...] = param(PAPER_KP, "proportional gain Kp (acceleration per rad)",
                                  unit="1/s²", per_joint=True, min=0.0)  # fmt: skip
    kd: tuple[float, ...] = param(PAPER_KD, "derivative gain Kd (acceleration per rad/s)",
                                  unit="1/s", per_joint=True, min=0.0)  # fmt: skip
    omega_o: tuple[float, ...] = param(PAPER_OMEGA_O, "observer bandwidth ω_o (error poles "
                                       "at exp(-ω_o Ts))", unit="rad/s", per_joint=True,
                                       positive=True)  # fmt: skip
    kind = NAME


Params = ESOParams


RULE_KEYS = ("kp", "kd", "omega_o")
default_params = paper_defaults(NAME, Params, RULE_KEYS)


def gain_rule(scale: Any) -> ESOParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``Kp = ω²``, ``Kd = 2 ω``,
    ``ω_o = min(5 ω, 1 / Ts)`` on every joint (the law is in acceleration units: no
    inertia in it)."""
    n, w = len(scale.m), scale.omega
    wo = min(OBSERVER_RATIO * w, 1.0 / scale.ts)
    return ESOParams(kp=(w * w,) * n, kd=(2.0 * w,) * n, omega_o=(wo,) * n)


LAYOUT = ControllerLayout(
    params=Layout("eso_params", (Field("kp", ("n",), "Kp"), Field("kd", ("n",), "Kd"),
                                 Field("omega_o", ("n",), "observer bandwidth ω_o"))),
    state=Layout("eso_state", (Field("z1", ("n",), "predicted z̄1"),
                               Field("z2", ("n",), "predicted z̄2"),
                               Field("z3", ("n",), "predicted z̄3"),
                               Field("started", (1,), "0 before the first sample")),
                 writable=True),
    work=Layout("eso_work", (Field("u", ("n",), "the command"),
                             Field("z3", ("n",), "the corrected ẑ3")), writable=True),
)  # fmt: skip
"""What :func:`step` reads and writes; the state zero at the start: the first sample sets z̄
from q, q̇."""


def pack(params: ESOParams, ctx: Context) -> dict[str, Any]:
    return {"kp": params.kp, "kd": params.kd, "omega_o": params.omega_o}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """One sample: correct the prediction with q_k, the law, predict the next sample.

    ``ẑ = z̄ + L (q - z̄1)``; ``u = q̈d + Kd (q̇d - q̇) + Kp (qd - q) - ẑ3``;
    ``τ = M u + C q̇ + G``; ``z̄_next = Φ ẑ + Γ u``. Signal ``signals[0]`` = ``-M ẑ3``.
    """
    n = q.shape[0]
    u, z3 = w.u, w.z3
    started = x.started[0] != 0.0
    for i in range(n):
        if started:
            z1 = x.z1[i]
            z2 = x.z2[i]
            zf = x.z3[i]
        else:
            z1 = q[i]
            z2 = dq[i]
            zf = 0.0
        b = np.exp(-p.omega_o[i] * ts)
        c = 1.0 - b
        r = q[i] - z1
        z1 += (1.0 - b * b * b) * r
        z2 += 1.5 * c * c * (1.0 + b) / ts * r
        zf += c * c * c / (ts * ts) * r
        u[i] = ddqd[i] + p.kd[i] * (dqd[i] - dq[i]) + p.kp[i] * (qd[i] - q[i]) - zf
        z3[i] = zf
        acc = zf + u[i]
        x_next.z1[i] = z1 + ts * z2 + 0.5 * ts * ts * acc
        x_next.z2[i] = z2 + ts * acc
        x_next.z3[i] = zf
    x_next.started[0] = 1.0
    d_hat = signals[0]
    for i in range(n):
        acc = G[i]
        est = 0.0
        for j in range(n):
            acc += M[i, j] * u[j] + C[i, j] * dq[j]
            est -= M[i, j] * z3[j]
        tau[i] = acc
        d_hat[i] = est


SPEC = ControllerSpec(
    name=NAME,
    summary="computed torque with a discrete linear extended-state observer per joint (ADRC)",
    equations="docs/controllers.md (eso); Han 2009; Gao 2003; Miklosovic, Radke & Gao 2006",
    params=Params,
    default_params=default_params,
    terms="MCG",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=(Signal("d_hat", "Nm", "the observer's disturbance estimate -M ẑ3", role="estimate"),),
    state="[z̄1 (n), z̄2 (n), z̄3 (n), started]: the observer's predicted state",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
