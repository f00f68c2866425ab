"""Controllers: parameters as data, a step function with explicit state, a registry.

Every controller is used the same way::

    ctrl = make_controller("smc_rbf", arm, params)  # params: SMCParams; default Table 1
    state = ctrl.initial_state()
    tau, state, info = ctrl.step(t, q, dq, ref, state)

``ref`` is ``(qd, dqd, ddqd)``. The step calls the same compiled kernel as the
simulator's loop (:func:`ftcarm._loop.smc_rbf_step`, with the arm's generated
terms from :mod:`ftcarm._codegen`), so what a 1 kHz hardware loop would run is
what the simulations ran.

- ``smc``: the passive FTC, eqs. (10), (13)-(15).
- ``smc_rbf``: the active FTC, eqs. (6)-(9), (21): SMC plus ``D̂ = Ŵᵀ H``.

Adaptation law (docs/paper.md §3.4): ``law = "consistent"`` is
``Ŵ' = -Δ (H sᵀ + ρ |s| Ŵ)``, the sign the Lyapunov proof needs with
``e = q - qd``; ``law = "printed"`` is eq. (9) as printed,
``Ŵ' = Δ (H sᵀ - ρ |s| Ŵ)``, kept for comparison: it pushes the estimate the
wrong way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _codegen
from .arm import Arm

Array = NDArray[np.float64]

# Table 1: λ = 6.5 diag(6.5, 6.5, 6, 6), η = 6.5 diag(6.5, 6.5, 6, 6), k = 3.5 diag(3, 3, 3, 2).
TABLE1_LAMBDA = (42.25, 42.25, 39.0, 39.0)
TABLE1_ETA = (42.25, 42.25, 39.0, 39.0)
TABLE1_K = (10.5, 10.5, 10.5, 7.0)

LAWS = {"consistent": 1.0, "printed": -1.0}
CENTER_LAYOUTS = ("paper", "grid", "lhs")


@dataclass(frozen=True)
class RBFParams:
    """RBF network of eqs. (6)-(9); defaults are Table 1."""

    neurons: int = 100  # m
    width: float = 10.0  # b
    gain: float = 0.4  # Δ
    leakage: float = 0.15  # ρ
    law: str = "consistent"
    centers: str = "paper"  # "paper": every centre at center_value; "grid" | "lhs": spread
    center_value: float = 0.5
    spread: float = 0.3  # rad beyond the reference's range, for "grid" and "lhs"


@dataclass(frozen=True)
class SMCParams:
    """Sliding-mode gains (diagonals); defaults are Table 1. ``rbf=None`` is plain SMC."""

    lam: tuple[float, ...] = TABLE1_LAMBDA
    eta: tuple[float, ...] = TABLE1_ETA
    k: tuple[float, ...] = TABLE1_K
    rbf: RBFParams | None = None


REGISTRY: dict[str, SMCParams] = {
    "smc": SMCParams(),
    "smc_rbf": SMCParams(rbf=RBFParams()),
}
"""Controller types by name, with their default (Table 1) parameters."""


def rbf_centers(rbf: RBFParams, n: int, q_range: tuple[Array, Array] | None, seed: int) -> Array:
    """Centres ``(m, 2n)``: columns ``[:n]`` are μ1 (for q), ``[n:]`` μ2 (for qd).

    ``paper``: every centre equal (Table 1), so the m neurons act as one adaptive
    term. ``grid``: m points spread evenly along the diagonal of the reference's
    joint range (widened by ``spread``). ``lhs``: a Latin hypercube over that box
    (``scipy.stats.qmc``), seeded.
    """
    m = rbf.neurons
    if rbf.centers == "paper" or q_range is None:
        return np.full((m, 2 * n), rbf.center_value)
    lo = np.asarray(q_range[0]) - rbf.spread
    hi = np.asarray(q_range[1]) + rbf.spread
    if rbf.centers == "grid":
        u = np.linspace(0.0, 1.0, m)[:, None] * np.ones(n)
    else:
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=n, seed=seed).random(m)
    mu = lo + u * (hi - lo)
    return np.hstack([mu, mu])


@dataclass(frozen=True)
class ControllerArrays:
    """A controller as the arrays the compiled loop takes."""

    lam: Array
    k: Array
    eta: Array
    mu1: Array
    mu2: Array
    width: float
    gain: float
    leak: float
    law_sign: float
    W0: Array


def controller_arrays(
    params: SMCParams, n: int, q_range: tuple[Array, Array] | None = None, seed: int = 0
) -> ControllerArrays:
    rbf = params.rbf
    if rbf is None:
        mu = np.zeros((0, 2 * n))
        width, gain, leak, sign = 1.0, 0.0, 0.0, 1.0
    else:
        mu = rbf_centers(rbf, n, q_range, seed)
        width, gain, leak, sign = rbf.width, rbf.gain, rbf.leakage, LAWS[rbf.law]
    m = mu.shape[0]
    return ControllerArrays(
        lam=np.asarray(params.lam, dtype=float),
        k=np.asarray(params.k, dtype=float),
        eta=np.asarray(params.eta, dtype=float),
        mu1=np.ascontiguousarray(mu[:, :n]),
        mu2=np.ascontiguousarray(mu[:, n:]),
        width=float(width),
        gain=float(gain),
        leak=float(leak),
        law_sign=float(sign),
        W0=np.zeros((m, n)),
    )


def arm_tuple(arm: Arm) -> tuple[Array, ...]:
    """The arm as the tuple the compiled kernels take."""
    return (arm.dh, arm.masses, arm.coms, arm.inertias, arm.armatures, arm.gvec)


@dataclass
class SlidingModeController:
    """SMC or SMC-RBFNN on a nominal arm, as a step function with explicit state.

    The state is the RBF weight matrix ``Ŵ`` (m, n); plain SMC has m = 0.
    """

    arm: Arm
    params: SMCParams
    sample_time: float
    arrays: ControllerArrays = field(init=False)

    q_range: tuple[Array, Array] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        self.arrays = controller_arrays(self.params, self.arm.n, self.q_range, self.seed)
        self._nom = arm_tuple(self.arm)
        # The kernels of this arm's structure: the same generated controller terms as the
        # simulator's loop (ftcarm._codegen), so a step from here equals a step there.
        dh, mass, com, inertia, _armature, gvec = self._nom
        structure = _codegen.structure_of(dh, mass, com, inertia, gvec)
        self._step = _codegen.kernels(structure).smc_rbf_step
        # The kernel takes the centres one column per neuron, (n, m).
        self._centres = tuple(np.ascontiguousarray(c.T) for c in (self.arrays.mu1, self.arrays.mu2))

    def initial_state(self) -> Array:
        return self.arrays.W0.copy()

    def step(
        self, t: float, q: Array, dq: Array, ref: tuple[Array, Array, Array], state: Array
    ) -> tuple[Array, Array, dict[str, Any]]:
        """``(t, q, dq, (qd, dqd, ddqd), W) -> (tau, W_next, {"d_hat", "s"})``; no mutation."""
        a = self.arrays
        n = self.arm.n
        tau, d_hat, s = np.empty(n), np.empty(n), np.empty(n)
        W_next = np.empty_like(state)
        qd, dqd, ddqd = (np.ascontiguousarray(x, dtype=float) for x in ref)
        self._step(
            self._nom, a.lam, a.k, a.eta, *self._centres, a.width, a.gain, a.leak, a.law_sign,
            self.sample_time, np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(dq, dtype=float), qd, dqd, ddqd, state, tau, d_hat, s, W_next,
        )  # fmt: skip
        return tau, W_next, {"d_hat": d_hat, "s": s}


def make_controller(
    kind: str, arm: Arm, params: SMCParams | None = None, sample_time: float = 0.01, **kw: Any
) -> SlidingModeController:
    """A controller by registry name; ``params`` default to Table 1."""
    if kind not in REGISTRY:
        raise KeyError(f"unknown controller {kind!r}; known: {', '.join(REGISTRY)}")
    return SlidingModeController(arm, params or REGISTRY[kind], sample_time, **kw)
