"""What the compiled loop (:mod:`ftcarm.codegen.template`) shares with those who run it and
read its results: the run status codes, how often it reports progress, and the plant
integrators by name (:data:`TABLEAUS`; an old name still read: :func:`integrator_name`).

The sampled-data semantics are written once, in the template's docstring (docs/paper.md
§3.6, docs/integrator.md §2).
"""

from __future__ import annotations

import numpy as np

from ftcarm import feedback

# Status codes of a run.
OK = 0
DIVERGED = 1
NONFINITE = 2
INTERRUPTED = 3  # the caller set ``stop[0]`` (Ctrl-C): the logs are incomplete

PROGRESS_EVERY = 64  # samples between two writes of ``done`` (each write is a shared cache line)


# ---------------------------------------------------------------- Rosenbrock-W family
#
# Transformed form (Hairer & Wanner, Solving ODEs II, IV.7 (7.25)): with
# W = I/(h gamma) - J,
#     W u_i = f(x + sum_{j<i} a_ij u_j) + sum_{j<i} (c_ij / h) u_j,   x' = x + sum_i m_i u_i.
# J carries only the fault forces' slope in q', so the velocity block of W u = r reads
#     (M0/(h gamma) + D0) u_v = M0 r_v,   u_q = h gamma (r_q + u_v),
# and f_v = M(q_i)^{-1} F_i at each stage.

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)


def _transformed(alpha, Gamma, b):
    """(a, c, m, gamma) of the transformed form from a method's (alpha, Gamma, b)."""
    alpha, Gamma, b = (np.asarray(x, dtype=float) for x in (alpha, Gamma, b))
    Gi = np.linalg.inv(Gamma)
    a = np.tril(alpha @ Gi, -1)
    c = np.tril(np.diag(1.0 / np.diag(Gamma)) - Gi, -1)
    return a, c, b @ Gi, float(Gamma[0, 0])


_G34 = 4.3586652150845900e-01
TABLEAUS = {
    # Verwer, Spee, Blom & Hundsdorfer (1999): 2 stages, order 2 for any W, L-stable.
    # Given directly in transformed form (u_i = h gamma k_i of its own stage equations).
    "rosw2": (
        np.array([[0.0, 0.0], [1.0 / GAMMA, 0.0]]),
        np.array([[0.0, 0.0], [-2.0 / GAMMA, 0.0]]),
        np.array([1.5 / GAMMA, 0.5 / GAMMA]),
        GAMMA,
    ),
    # Rang & Angermann (2005), ROS34PW2: 4 stages, W-method of order 3, L-stable,
    # stiffly accurate.
    "ros34pw2": _transformed(
        [
            [0, 0, 0, 0],
            [8.7173304301691801e-01, 0, 0, 0],
            [8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0],
            [0, 0, 1, 0],
        ],
        [
            [_G34, 0, 0, 0],
            [-8.7173304301691801e-01, _G34, 0, 0],
            [-9.0338057013044082e-01, 5.4180672388095326e-02, _G34, 0],
            [2.4212380706095346e-01, -1.2232505839045147e00, 5.4526025533510214e-01, _G34],
        ],
        [2.4212380706095346e-01, -1.2232505839045147e00, 1.5452602553351020e00, _G34],
    ),
}
"""Plant integrators by name: the transformed tableau (a, c, m, gamma)."""

RENAMED = {"ros2": "rosw2"}
"""Old integrator names, still read (:func:`integrator_name`) -> the name in :data:`TABLEAUS`
("ros2" read as ROS 2, the robotics middleware)."""


def integrator_name(name: str, written: str) -> str:
    """``name`` as :data:`TABLEAUS` spells it: an old name (:data:`RENAMED`) reads as its new
    one, with one note per command (:func:`ftcarm.feedback.note_once`) saying where it was
    ``written`` (``paper.toml: [simulation] integrator = "ros2"``). Any other name is
    returned as it is (the caller checks it)."""
    new = RENAMED.get(name) if isinstance(name, str) else None
    if new is None:
        return name
    feedback.note_once("integrator renamed", f'{written} is now "{new}" (the old name still works)')
    return new
