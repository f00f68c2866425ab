"""The fault signatures of a fault diagnosis (:mod:`ftcarm.analysis.diagnosis`): friction,
efficiency and bias fitted to a residual over a window after a detection, and the class
they point to (docs/diagnosis.md)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.analysis.diagnosis_residuals import Array, Settings, lowpass
from ftcarm.components.specs import DIAGNOSIS_CLASSES

CLASSES = (
    DIAGNOSIS_CLASSES  # the signatures fitted; a fault kind names its own (ftcarm.components.specs)
)


@dataclass(frozen=True)
class SignatureFit:
    """The three signature regressions of one joint over one window (docs/diagnosis.md).

    ``r2``: uncentred R² = 1 - |e - ê|² / |e|² of each class's least-squares fit;
    ``params``: friction ``b, c, psi`` (b, c ≥ 0), efficiency ``kappa`` (≥ 0) and
    ``alpha = 1 / (1 + kappa)``, bias ``bias``; ``guess``: the best class, or the classes
    within ``class_margin`` of the best joined by ``"|"`` (in :data:`CLASSES` order:
    ambiguous), ``"unknown"`` if the best R² is below ``class_min_r2``.
    """

    joint: int
    r2: dict[str, float]
    params: dict[str, float]
    guess: str

    @property
    def best(self) -> str:
        return max(CLASSES, key=lambda c: self.r2[c])

    def as_dict(self) -> dict[str, Any]:
        return {"joint": self.joint + 1, "class": self.guess, "r2": dict(self.r2),
                "params": dict(self.params)}  # fmt: skip


def _regressor(x: Array, pole: float | None, held: bool) -> Array:
    """A signature regressor as the residual sees it: for the momentum residual (a pole),
    its interval mean (the held τ as is, a function of q̇ by the trapezoid rule), low-passed
    like d̄; for D̂ (None) the samples as they are."""
    x = np.asarray(x, dtype=float)
    if pole is None:
        return x
    u = x[:-1] if held else 0.5 * (x[:-1] + x[1:])
    return lowpass(u, pole)


def _nnls2(X: Array, y: Array) -> tuple[Array, float]:
    """min |X θ - y|² over θ ≥ 0 for two columns, by the KKT cases: the unconstrained
    solution if it is ≥ 0, else the better of the one-column fits (each clipped at 0).
    Returns (θ, the residual sum of squares)."""
    G = X.T @ X
    g = X.T @ y
    yy = float(y @ y)
    best = (np.zeros(2), yy)
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    if det > 1e-12 * max(G[0, 0] * G[1, 1], 1e-300):
        th = np.array([G[1, 1] * g[0] - G[0, 1] * g[1], G[0, 0] * g[1] - G[1, 0] * g[0]]) / det
        if np.all(th >= 0):
            return th, max(0.0, yy - float(th @ g))
    for i in range(2):
        if G[i, i] > 0 and g[i] > 0:
            th = np.zeros(2)
            th[i] = g[i] / G[i, i]
            sse = max(0.0, yy - th[i] * g[i])
            if sse < best[1]:
                best = (th, sse)
    return best


def _friction_columns(dq: Array, psi: float, pole: float | None) -> Array:
    return _regressor(np.column_stack([dq, np.tanh(dq / psi)]), pole, held=False)


def fit_signatures(
    e: Array, dq: Array, tau: Array, window: slice, pole: float | None,
    settings: Settings | None = None, joint: int = 0,
) -> SignatureFit:  # fmt: skip
    """Fit the friction, efficiency and bias signatures to ``e`` (N,) over ``window``.

    With ``e`` the residual (or its deviation from an earlier fit), per joint:

    - friction: ``e ≈ b q̇ + c tanh(q̇ / ψ)``, b, c ≥ 0 (non-negative least squares), ψ the
      best of ``psi_grid``;
    - efficiency: ``e ≈ κ (τ - e)``, κ ≥ 0: a loss ``α τ`` gives ``d = (1 - α) τ``, i.e.
      ``κ = (1 - α)/α`` times the torque the motion takes (τ less the residual);
      fitting ``e ≈ β τ`` instead would fit anything the controller compensates
      (then τ ≈ e, β ≈ 1);
    - bias: ``e ≈ constant``.
    """
    s = settings or Settings()
    stop = window.indices(len(e))[
        1
    ]  # the regressors are causal: the samples up to the window's end
    dq = np.asarray(dq, dtype=float)[:stop]
    tau = np.asarray(tau, dtype=float)[:stop]
    y = np.asarray(e, dtype=float)[:stop][window]
    yy = float(y @ y)
    r2: dict[str, float] = {}
    params: dict[str, float] = {}
    if yy == 0.0 or y.size < 3:
        return SignatureFit(joint, dict.fromkeys(CLASSES, 0.0), {}, "unknown")
    best = (-np.inf, 0.0, 0.0, 0.0)
    for psi in s.psi_grid:
        X = _friction_columns(dq, psi, pole)[window]
        th, sse = _nnls2(X, y)
        v = 1.0 - sse / yy
        if v > best[0]:
            best = (v, float(th[0]), float(th[1]), float(psi))
    r2["friction"] = float(best[0])
    params.update(b=best[1], c=best[2], psi=best[3])
    w = _regressor(tau, pole, held=True)[window] - y
    ww = float(w @ w)
    kappa = max(0.0, float(w @ y) / ww) if ww > 0 else 0.0
    res = y - kappa * w
    r2["efficiency"] = float(1.0 - (res @ res) / yy)
    params.update(kappa=kappa, alpha=1.0 / (1.0 + kappa))
    m = float(y.mean())
    r2["bias"] = float(m * m * y.size / yy)  # 1 - |y - m|² / |y|²
    params["bias"] = m
    top = max(r2.values())
    if top < s.class_min_r2:
        guess = "unknown"
    else:  # the best and every class within class_margin of it, in CLASSES order
        guess = "|".join(c for c in CLASSES if r2[c] >= top - s.class_margin)
    return SignatureFit(joint, r2, params, guess)


def predict(
    fit: SignatureFit, dq: Array, tau: Array, pole: float | None, cls: str | None = None
) -> Array:
    """Class ``cls``'s fitted signature (default the best) over the whole run (N,), as the
    residual sees it."""
    p = fit.params
    if not p:
        return np.zeros(len(dq))
    cls = cls or fit.best
    if cls == "friction":
        return _friction_columns(dq, p["psi"], pole) @ np.array([p["b"], p["c"]])
    if cls == "efficiency":  # e = κ (τ - e)  =>  e = κ / (1 + κ) τ
        return p["kappa"] / (1.0 + p["kappa"]) * _regressor(tau, pole, held=True)
    return np.full(len(dq), p["bias"])


def overall_class(fits: Sequence[SignatureFit]) -> str:
    """The guess most of the isolated joints make; a tie: the classes of the tied guesses
    joined by '|' ("unknown" only if every tied guess is)."""
    if not fits:
        return "unknown"
    votes: dict[str, int] = {}
    for f in fits:
        votes[f.guess] = votes.get(f.guess, 0) + 1
    top = max(votes.values())
    tied = {c for g, v in votes.items() if v == top for c in g.split("|")}
    named = [c for c in CLASSES if c in tied]
    return "|".join(named) if named else "unknown"
