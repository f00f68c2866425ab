"""``smc_bl``: the paper's SMC with a boundary layer, ``sign(s)`` replaced by ``sat(s/φ)``.

Slotine & Li, *Applied Nonlinear Control*, 1991, §7.2: smooth the switching term inside a
layer ``|s_i| ≤ φ_i`` around the sliding surface, so that the control is continuous and a
sampled loop does not chatter, at the price of tracking to within the layer instead of
onto the surface. With the paper's ``e = q - qd`` (:mod:`ftcarm.components.controllers.smc`)::

    s   = ė + λ e
    τ   = M(q)(q̈d - λ ė) + C(q, q̇)(q̇d - λ e) + G(q) - k s - η sat(s/φ)
    sat(x) = x for |x| ≤ 1, sign(x) otherwise;   φ > 0 per joint (rad/s)

The compiled law is smc's (:func:`ftcarm.components.controllers.smc.step` with φ packed after η and
no neurons), so smc, smc_rbf and smc_bl run in one generated module; smc and smc_rbf
pack φ = 0, for which that step takes ``sign(s)`` exactly as before. Discrete: τ is
computed at each sample from the measured state and held over Ts; no state.

Choosing φ. Inside the layer the switching term is a linear gain η/φ (N·m per rad/s) on
s; sampled at Ts it moves s by ``(η_i/φ_i) Ts / m_i`` times s per sample on a joint of
inertia m_i, and through the coupling of M⁻¹ by up to ρ times that, ρ the spectral radius
of ``M⁻¹ diag(m)`` (:mod:`ftcarm.components.controllers.rules`). Keeping that coupled per-sample
gain at 1 gives ``φ_i = ρ η_i Ts / m_i``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ftcarm.components import Context, param
from ftcarm.components.controllers import smc
from ftcarm.components.controllers.smc import SlidingGains, pack_law
from ftcarm.components.controllers.smc import gain_rule as _smc_rule

NAME = "smc_bl"

# φ_i = ρ η_i Ts / m_i on the paper arm (ρ = 1.492, m = 0.2733, 0.3641, 0.1769, 0.1032
# kg·m², Ts = 0.01 s, Table 1's η), rounded up.
PAPER_PHI = (2.31, 1.74, 3.29, 5.64)


@dataclass(frozen=True)
class SMCBLParams(SlidingGains):
    """Sliding-mode gains (diagonals) and the boundary layer; defaults Table 1 and φ for the
    paper arm.

    φ defaults to ``ρ η_i Ts / m_i`` (module docstring) with the paper arm's scale along its
    reference: (2.31, 1.74, 3.29, 5.64) rad/s. On the paper scenario the loop does not
    chatter before the faults at 0.94 of these widths either; at 0.87 joint 1 does, at 0.74
    every joint (the limit cycle of plain SMC, nearly).
    """

    phi: tuple[float, ...] = param(PAPER_PHI, "boundary-layer width φ", unit="rad/s",
                                   per_joint=True, positive=True)  # fmt: skip
    kind = NAME


Params = SMCBLParams


def default_params(n: int) -> SMCBLParams:
    """Table 1 and the paper arm's layer (n = 4)."""
    if n != len(PAPER_PHI):
        raise ValueError(f"smc_bl has default gains for the 4-joint paper arm only; give "
                         f"lambda, eta, k and phi for this {n}-joint arm")  # fmt: skip
    return SMCBLParams()


RULE_KEYS = ("lambda", "eta", "k", "phi")


def gain_rule(scale: Any) -> SMCBLParams:
    """smc's rule (:func:`ftcarm.components.controllers.smc.gain_rule`: ``λ = ω``, ``k = 2 ω m_i``,
    ``η = 0.5 rad/s · m_i / Ts``) and ``φ_i = ρ η_i Ts / m_i``, which with that η is
    ``0.5 rad/s · ρ`` on every joint."""
    smc = _smc_rule(scale)
    phi = scale.rho * np.asarray(smc.eta) * scale.ts / scale.m
    return SMCBLParams(lam=smc.lam, eta=smc.eta, k=smc.k, phi=tuple(phi))


def pack(params: SMCBLParams, ctx: Context) -> dict[str, Any]:
    """smc's layout (:func:`ftcarm.components.controllers.smc.pack_law`) with φ and no network."""
    return pack_law(params.lam, params.k, params.eta, params.phi, None, ctx)


SPEC = replace(
    smc.SPEC,
    name=NAME,
    summary="SMC with a boundary layer, eta sat(s/phi) in place of eta sign(s) (Slotine & Li)",
    equations="docs/controllers.md (smc_bl); Slotine & Li 1991, §7.2; paper eqs. (10), (13)-(14)",
    params=Params,
    default_params=default_params,
    pack=pack,
    state="none",
    gain_rule=gain_rule,
    rule_keys=RULE_KEYS,
    size_key="",
    label="",
    colour="",
    paper_rmse_deg=None,
)
