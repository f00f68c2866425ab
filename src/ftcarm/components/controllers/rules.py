"""Default gains for any arm: one rule per controller, scaled by the arm along its reference.

The paper arm keeps Table 1 (``smc``, ``smc_rbf``) and its PD gains (``pd_g``). For any
other arm, the gains a scenario leaves out are derived from two numbers per joint, taken
from the nominal arm's M(θd) at the reference samples (at most :data:`SAMPLES` of them):

- the effective inertia ``m_i = max_k 1 / (M(θd_k)⁻¹)_ii``, the inertia joint i's torque
  meets when the other joints move freely (for a coupled arm it can be far below
  ``M_ii``: Panda's joint 7 sees 5 % of its diagonal);
- a bandwidth ``ω = min(20 rad/s, 0.5 / (Ts ρ))``, ``ρ = max_k ρ(M(θd_k)⁻¹ diag(m))``
  (spectral radius; not bounded by n, since each ``m_i`` is a maximum over the samples:
  13.3 on the Panda along panda-bench's reference, so ω = 3.76 rad/s there, for every
  joint: docs/benchmark.md), which keeps every damping loop sampled at Ts with a margin of
  2: ``2 ω Ts ρ(M⁻¹ diag(m)) ≤ 1`` where instability starts at 2.

Each controller component with a rule declares ``gain_rule(scale: ArmScale) -> Params``
and ``rule_keys`` (the keys it sets) in its spec (:class:`ftcarm.components.specs.ControllerSpec`);
per joint i (Ts the sample time):

==========  =====================================================================
``pd_g``    ``Kp = ω² m_i``, ``Kd = 2 ω m_i`` (critically damped at ω)
``smc``     ``λ = ω``, ``k = 2 ω m_i``, ``η = 0.5 rad/s · m_i / Ts`` (the switching term
            moves s by at most 0.5 rad/s per sample)
``smc_rbf`` as ``smc``, and the network of Table 1 with the adaptation gain
            ``Δ = min(0.4, ω² min_i m_i / neurons)``, which keeps the estimate's
            integral loop (``D̂' ≈ -Δ m h² s``, ``h ≤ 1``) below ω on the lightest joint
``ctc``     ``Kp = ω²``, ``Kd = 2 ω`` (acceleration units: the inertia is in M(q))
``smc_bl``  as ``smc``, and the layer ``φ_i = ρ η_i Ts / m_i`` (= 0.5 rad/s · ρ)
``sta``     ``λ = ω``, Levant's ``k1 = 1.5 √L``, ``k2 = 1.1 L`` for ``L = 0.5 rad/s · ω / Ts``
``eso``     ``Kp = ω²``, ``Kd = 2 ω``, observer bandwidth ``ω_o = min(5 ω, 1 / Ts)``
``tde``     ``Kp = ω²``, ``Kd = 2 ω``, ``M̄_i = m_i / ρ`` (diverges on the Panda: the lower
            stability limit of M⁻¹M̄ is not checked; docs/controllers.md)
==========  =====================================================================

A scenario says which gains were derived (``ftcarm scenario show``, the written
``scenario.toml``); any gain it gives is used as given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

OMEGA_MAX = 20.0  # rad/s: the paper arm's PD bandwidth
SAMPLES = 301  # reference samples at which M is evaluated


@dataclass(frozen=True)
class ArmScale:
    """What the rules read of an arm along its reference."""

    m: Array  # effective inertia per joint, kg·m²
    rho: float  # max spectral radius of M⁻¹ diag(m)
    omega: float  # rad/s
    ts: float  # s

    def describe(self) -> str:
        ms = ", ".join(f"{x:.4g}" for x in self.m)
        return f"omega = {self.omega:.4g} rad/s, effective inertias [{ms}] kg·m²"


def arm_scale(arm: Any, q_ref: Array, ts: float) -> ArmScale:
    """:class:`ArmScale` of ``arm`` (its ``mass_matrix`` takes a batch) over ``q_ref`` (N, n)."""
    idx = np.unique(np.linspace(0, len(q_ref) - 1, min(SAMPLES, len(q_ref))).astype(int))
    M = np.asarray(arm.mass_matrix(np.ascontiguousarray(q_ref[idx])))
    Minv = np.linalg.inv(M)
    m = (1.0 / np.diagonal(Minv, axis1=1, axis2=2)).max(axis=0)
    rho = float(np.abs(np.linalg.eigvals(Minv * m[None, None, :])).max())
    omega = min(OMEGA_MAX, 0.5 / (ts * rho))
    return ArmScale(m, rho, omega, ts)


def derived_params(kind: str, scale: ArmScale) -> Any:
    """Controller ``kind``'s parameters by its own rule (its component's ``gain_rule``)."""
    from ftcarm import components

    rule = components.controller_spec(kind).gain_rule
    if rule is None:
        raise ValueError(f"no default-gain rule for controller {kind!r}")
    return rule(scale)


def rule_keys(kind: str) -> tuple[str, ...]:
    """The keys controller ``kind``'s rule sets (its spec's ``rule_keys``; none without a rule)."""
    from ftcarm import components

    return components.controller_spec(kind).rule_keys
