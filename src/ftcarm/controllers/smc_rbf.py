"""``smc_rbf``: the paper's active FTC, SMC plus an RBF network estimating the lumped
uncertainty.

Eqs. (6)-(9), (21) (docs/paper.md §3.3-§3.4): ``D̂ = Ŵᵀ H(q, qd)`` with Gaussian neurons
``h_j = exp(-(|q - μ1_j|² + |qd - μ2_j|²) / b²)`` is added to the SMC law of
:mod:`ftcarm.controllers.smc`, and the weights adapt once per sample (forward Euler over Ts)::

    law = "consistent":  Ŵ' = -Δ (H sᵀ + ρ |s| Ŵ)   (the sign the Lyapunov proof needs)
    law = "printed":     Ŵ' =  Δ (H sᵀ - ρ |s| Ŵ)   (eq. (9) as printed, for comparison)

The state is Ŵ (m × n, flat). The compiled law is smc's (:func:`ftcarm.controllers.smc.step`,
which is plain SMC at m = 0), so both run in one generated module.
"""

from __future__ import annotations

from .smc import (  # noqa: F401 - the component's parts
    SIGNALS,
    STEP,
    TERMS,
    WORKSPACE,
    RBFParams,
    SMCParams,
    initial_state,
    pack,
    state_view,
)
from .smc import default_params as _smc_defaults

NAME = "smc_rbf"
SUMMARY = "SMC plus an adaptive RBF estimate of the lumped uncertainty (the paper's AFTC)"
EQUATIONS = "docs/paper.md §3.3-§3.4, eqs. (6)-(9), (21); Table 1"
Params = SMCParams


def default_params(n: int) -> SMCParams:
    """Table 1 for the paper arm, with its 100-neuron network."""
    from dataclasses import replace

    return replace(_smc_defaults(n), rbf=RBFParams())
