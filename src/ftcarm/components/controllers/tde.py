"""``tde``: time-delay estimation control.

Hsia & Gao, "Robot manipulator control using decentralized linear time-invariant
time-delayed joint controllers", ICRA 1990; Youcef-Toumi & Ito, "A time delay controller
for systems with unknown dynamics", ASME JDSMC 1990. The plant ``M q̈ + C q̇ + G = τ - d``
(eq. (2)) is written with a constant diagonal inertia M̄ (kg·m², one per joint) as
``M̄ q̈ + H = τ`` with ``H = (M - M̄) q̈ + C q̇ + G + d`` everything else, and H is taken
from the previous sample. With this controller's own error convention ``e = qd - q``,
at sample k::

    τ_k     = M̄ (q̈d + Kd ė + Kp e) + Ĥ_k
    Ĥ_k     = τ_{k-1} - M̄ q̈̂_{k-1},      q̈̂_{k-1} = (q̇_k - q̇_{k-1}) / Ts

The backward difference is exact for what it is used for: under the zero-order hold,
``(q̇_k - q̇_{k-1}) / Ts`` is the mean acceleration over ``[t_{k-1}, t_k)``, the interval
in which ``τ_{k-1}`` acted, so ``Ĥ_k`` is the mean of H over the previous interval.
No model enters the law; the nominal arm is used once: at the first sample there is no
previous one, and ``Ĥ_0 = C(q_0, q̇_0) q̇_0 + G(q_0)`` (the nominal arm at rest, q̈ = 0 and
d = 0; G(q_0) for a start at rest).

Stability. With ``τ_{k-1}`` fed back, the acceleration follows its command through
``a_k = M⁻¹M̄ v_k + (I - M⁻¹M̄) a_{k-1} + …``: the TDE condition is
``ρ(I - M(q)⁻¹ M̄) < 1`` (the literature's sufficient ``‖I - M⁻¹ M̄‖ < 1``), i.e. the
eigenvalues λ of ``M⁻¹ M̄`` in (0, 2). Sampled at Ts with the PD (one joint, or one
eigen-direction of ``M⁻¹ M̄`` with the same gains on every joint, M frozen), Jury's test
on the loop's characteristic polynomial ``z [(z - 1)³ + λ (a z² + b z + 1)]``,
``a = 1 + Kd Ts + Kp Ts²/2``, ``b = Kp Ts²/2 - Kd Ts - 2``, narrows it to::

    2 Kp Ts / (Kp Ts + 2 Kd)  <  λ  <  2 / (1 + Kd Ts / 2)

(0.095 < λ < 1.67 at the default gains, Ts = 0.01 s). Below the lower end the estimate,
a first-order lag with pole ``1 - λ``, is too slow for the PD loop. An actuator
efficiency α scales λ by α.

Signal ``d_hat``: the inverse-dynamics residual of the previous interval on the nominal
arm, ``d̂_k = τ_{k-1} - M(q_k) q̈̂_{k-1} - C(q_k, q̇_k) q̇_k - G(q_k)`` (zero at the first
sample): ``Ĥ_k`` less the nominal ``(M - M̄) q̈̂ + C q̇ + G``, an estimate of d in torque
units with d's sign, one sample late. It is logged only (``terms = "MCG"`` for it); the law
does not use it. The state is ``τ_{k-1}``, ``q̇_{k-1}`` and a flag (2n + 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numba import njit

from ftcarm.components import Context, ControllerSpec, Signal, param
from ftcarm.components.layout import Field, Layout
from ftcarm.components.specs import ControllerLayout, paper_defaults

NAME = "tde"

OMEGA = 20.0  # rad/s: the PD loop's bandwidth, critically damped
PAPER_KP = (OMEGA * OMEGA,) * 4
PAPER_KD = (2.0 * OMEGA,) * 4
# m_i / ρ of the paper arm along its reference (m = 0.273, 0.364, 0.177, 0.103 kg·m²,
# ρ = 1.49; ftcarm.components.controllers.rules), rounded: the eigenvalues of M⁻¹ M̄ along it lie in
# [0.49, 0.98], inside the sampled loop's (0.095, 1.67) and, at α = 0.5, still in it.
PAPER_MBAR = (0.18, 0.24, 0.12, 0.07)


@dataclass(frozen=True)
class TDEParams:
    """Acceleration-level PD gains and the constant inertia M̄, per joint; paper-arm defaults.

    ``Kp = ω²``, ``Kd = 2 ω`` at ω = 20 rad/s (critically damped); ``M̄ = m_i / ρ`` of the
    paper arm along its reference, rounded (the eigenvalues of ``M⁻¹ M̄`` there in
    [0.49, 0.98], the sampled loop's limits 0.095 and 1.67).
    """

    kp: tuple[float, ...] = param(PAPER_KP, "proportional gain Kp (acceleration per rad)",
                                  unit="1/s²", per_joint=True, min=0.0)  # fmt: skip
    kd: tuple[float, ...] = param(PAPER_KD, "derivative gain Kd (acceleration per rad/s)",
                                  unit="1/s", per_joint=True, min=0.0)  # fmt: skip
    mbar: tuple[float, ...] = param(PAPER_MBAR, "constant diagonal inertia M̄", unit="kg·m²",
                                    per_joint=True, positive=True)  # fmt: skip
    kind = NAME


Params = TDEParams


RULE_KEYS = ("kp", "kd", "mbar")
default_params = paper_defaults(NAME, Params, RULE_KEYS)


def gain_rule(scale: Any) -> TDEParams:
    """Gains for any arm (:mod:`ftcarm.components.controllers.rules`): ``Kp = ω²``, ``Kd = 2 ω``,
    ``M̄_i = m_i / ρ``. The eigenvalues of ``M⁻¹ M̄`` along the reference are then at most
    1, within the upper limit ``2 / (1 + ω Ts) ≥ 1.67``. The lower limit
    ``2 ω Ts / (ω Ts + 4)`` is not checked: the scale does not give the smallest
    eigenvalue, and on a strongly coupled arm it falls below the limit (Panda: 0.005
    against 0.044; the loop diverges; docs/controllers.md)."""
    n, w = len(scale.m), scale.omega
    return TDEParams(kp=(w * w,) * n, kd=(2.0 * w,) * n, mbar=tuple(scale.m / scale.rho))


LAYOUT = ControllerLayout(
    params=Layout("tde_params", (Field("kp", ("n",), "Kp"), Field("kd", ("n",), "Kd"),
                                 Field("mbar", ("n",), "constant diagonal inertia M̄"))),
    state=Layout("tde_state", (Field("tau", ("n",), "τ_{k-1}"),
                               Field("dq", ("n",), "q̇_{k-1}"),
                               Field("started", (1,), "0 before the first sample")),
                 writable=True),
    work=Layout("tde_work", (Field("acc", ("n",), "q̈̂_{k-1}"),), writable=True),
)  # fmt: skip
"""What :func:`step` reads and writes; the state zero at the start: no previous sample."""


def pack(params: TDEParams, ctx: Context) -> dict[str, Any]:
    return {"kp": params.kp, "kd": params.kd, "mbar": params.mbar}


@njit(cache=True, _nrt=False)  # allocates nothing: no reference counts
def step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """``τ = M̄ (q̈d + Kd (q̇d - q̇) + Kp (qd - q)) + Ĥ``, ``Ĥ = τ_{k-1} - M̄ (q̇ - q̇_{k-1}) / Ts``
    (``C q̇ + G`` at the first sample); ``signals[0]`` = the residual ``d̂`` (module docstring).
    """
    n = q.shape[0]
    acc = w.acc
    started = x.started[0] != 0.0
    d_hat = signals[0]
    for i in range(n):
        acc[i] = (dq[i] - x.dq[i]) / ts if started else 0.0
    for i in range(n):
        bias = G[i]
        for j in range(n):
            bias += C[i, j] * dq[j]
        if started:
            h = x.tau[i] - p.mbar[i] * acc[i]
            est = x.tau[i] - bias
            for j in range(n):
                est -= M[i, j] * acc[j]
        else:
            h = bias
            est = 0.0
        v = ddqd[i] + p.kd[i] * (dqd[i] - dq[i]) + p.kp[i] * (qd[i] - q[i])
        tau[i] = p.mbar[i] * v + h
        d_hat[i] = est
    for i in range(n):
        x_next.tau[i] = tau[i]
        x_next.dq[i] = dq[i]
    x_next.started[0] = 1.0


SPEC = ControllerSpec(
    name=NAME,
    summary=(
        "time-delay estimation control, tau_k = Mbar v_k + tau_{k-1} - Mbar (dq_k - dq_{k-1})/Ts"
    ),
    equations="docs/controllers.md (tde); Hsia & Gao 1990; Youcef-Toumi & Ito 1990",
    params=Params,
    default_params=default_params,
    terms="MCG",
    step=step,
    layout=LAYOUT,
    pack=pack,
    signals=(Signal("d_hat", "Nm", "the time-delay estimate d̂ of the residual", role="estimate"),),
    state="[τ_{k-1} (n), q̇_{k-1} (n), started]: the previous sample",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
)
