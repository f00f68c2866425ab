"""``smc_rbf``: the paper's active FTC, SMC plus an RBF network estimating the lumped
uncertainty.

Eqs. (6)-(9), (21) (docs/paper.md §3.3-§3.4): ``D̂ = Ŵᵀ H(q, qd)`` with Gaussian neurons
``h_j = exp(-(|q - μ1_j|² + |qd - μ2_j|²) / b²)`` is added to the SMC law of
:mod:`ftcarm.components.controllers.smc`, and the weights adapt once per sample (forward Euler over
Ts)::

    law = "consistent":  Ŵ' = -Δ (H sᵀ + ρ |s| Ŵ)   (the sign the Lyapunov proof needs)
    law = "printed":     Ŵ' =  Δ (H sᵀ - ρ |s| Ŵ)   (eq. (9) as printed, for comparison)

The state is Ŵ (m × n, flat). The compiled law is smc's
(:func:`ftcarm.components.controllers.smc.step`, which is plain SMC at m = 0), so both run in one
generated module.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from ftcarm.components.controllers import smc
from ftcarm.components.controllers.smc import LAYOUT, RBFParams, SMCParams, pack  # noqa: F401 - its

# parts
from ftcarm.components.controllers.smc import default_params as _smc_defaults
from ftcarm.components.controllers.smc import gain_rule as _smc_rule

NAME = "smc_rbf"
Params = SMCParams


def default_params(n: int) -> SMCParams:
    """Table 1 for the paper arm, with its 100-neuron network."""
    return replace(_smc_defaults(n), rbf=RBFParams())


def gain_rule(scale: Any) -> SMCParams:
    """smc's rule (:func:`ftcarm.components.controllers.smc.gain_rule`) and Table 1's network with
    ``Δ = min(0.4, ω² min_i m_i / neurons)``, which keeps the estimate's integral loop
    (``D̂' ≈ -Δ m h² s``, ``h ≤ 1``) below ω on the lightest joint."""
    rbf = RBFParams()
    gain = min(rbf.gain, scale.omega**2 * float(scale.m.min()) / rbf.neurons)
    return replace(_smc_rule(scale), rbf=replace(rbf, gain=gain))


SPEC = replace(
    smc.SPEC,
    name=NAME,
    summary="SMC plus an adaptive RBF estimate of the lumped uncertainty (the paper's AFTC)",
    equations="docs/paper.md §3.3-§3.4, eqs. (6)-(9), (21); Table 1",
    default_params=default_params,
    gain_rule=gain_rule,
    rule_keys=("lambda", "eta", "k", "rbf.gain"),
    label="SMC-RBFNN",
    colour="tab:red",
    paper_rmse_deg=(2.2537, 1.9933, 2.8485, 1.7519),
)
