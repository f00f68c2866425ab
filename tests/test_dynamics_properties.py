"""The paper's Properties 1-4 of the manipulator dynamics, at random states.

1. M(q) is symmetric positive definite.
2. dM/dt - 2C(q, dq) is skew-symmetric (dM/dt by central differences).
3. ||C(q, dq)||_2 <= c_b ||dq||.
4. ||G(q)|| <= g_b.

The constants c_b and g_b of the paper arm are documented in docs/arm.md; the
tests parse them from there and check them against a fresh computation, so the
doc cannot drift. Regenerate them with

    python tests/test_dynamics_properties.py
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from ftcarm import ArmModel, Joint, dh_arm, load_arm
from ftcarm.model.dh import from_dh

DOC = Path(__file__).resolve().parents[1] / "docs" / "arm.md"

# The paper arm's bounds, as docs/arm.md states them (the test checks they agree).
BOUNDS = {"c_b": 0.345, "g_b": 13.4}
# How the documented numbers are made from the estimated suprema.
MARGIN = 1.05
BOUND_SEED = 20240601
BOUND_SAMPLES = 20000
BOUND_STARTS = 10

_BOUND_LINE = re.compile(r"^\s*(c_b|g_b) = ([0-9.]+) (N·m·s²/rad²|N·m)\s*$", re.MULTILINE)
_UNITS = {"c_b": "N·m·s²/rad²", "g_b": "N·m"}


# ------------------------------------------------------------------ helpers
def random_arm(seed: int) -> ArmModel:
    """A random but physical 4R arm: box-shaped links (so the triangle inequality holds)."""
    rng = np.random.default_rng(seed)
    joints = []
    for i in range(4):
        m = rng.uniform(0.3, 3.0)
        box = rng.uniform(0.02, 0.3, 3)
        principal = (
            m
            / 12
            * np.array(
                [box[1] ** 2 + box[2] ** 2, box[0] ** 2 + box[2] ** 2, box[0] ** 2 + box[1] ** 2]
            )
        )
        Rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertia = Rot @ np.diag(principal) @ Rot.T
        joints.append(
            Joint(
                name=f"j{i}",
                a=rng.uniform(-0.3, 0.3),
                alpha=rng.uniform(-np.pi, np.pi),
                d=rng.uniform(-0.2, 0.2),
                offset=rng.uniform(-np.pi, np.pi),
                armature=rng.uniform(0.0, 0.1),
                mass=m,
                com=tuple(rng.uniform(-0.1, 0.1, 3)),
                inertia=(*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2]),
            )
        )
    return dh_arm("random", joints, gravity=(0.0, 0.0, -9.81), tool=(0.1, 0.0, 0.02))


@pytest.fixture(scope="module", params=["paper", "random", "paper-tree", "random-tree"])
def arm(request: pytest.FixtureRequest) -> ArmModel:
    """Arms read from DH, and the same as plain trees (the tree's kernels)."""
    model = load_arm("paper") if request.param.startswith("paper") else random_arm(seed=11)
    return from_dh(model) if request.param.endswith("-tree") else model


@pytest.fixture(scope="module")
def paper_arm() -> ArmModel:
    return load_arm("paper")


def random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """q in [-pi, pi], dq in [-3, 3] rad/s, both (n, 4)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 4)), rng.uniform(-3.0, 3.0, (n, 4))


def coriolis_gain(arm: ArmModel, x: np.ndarray) -> float:
    """||C(q, dq)||_2 / ||dq|| at ``x = (q, dq)``; C is linear in dq, so dq's length is moot."""
    q, dq = x[:4], x[4:]
    return float(np.linalg.norm(arm.coriolis_matrix(q, dq / np.linalg.norm(dq)), 2))


def estimate_suprema(arm: ArmModel, samples: int, starts: int, seed: int) -> dict[str, float]:
    """sup ||C||/||dq|| and sup ||G|| over all states, estimated.

    Random sampling alone falls short of the supremum (for the paper arm, 20000
    samples give 0.306 against a supremum of 0.328), so the best ``starts``
    samples are then polished by a local maximisation (Nelder-Mead).
    """
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (samples, 4))
    dq = rng.normal(size=(samples, 4))
    dq /= np.linalg.norm(dq, axis=1, keepdims=True)
    c = np.linalg.norm(arm.coriolis_matrix(q, dq), 2, axis=(1, 2))
    g = np.linalg.norm(arm.gravity(q), axis=1)
    options = {"xatol": 1e-9, "fatol": 1e-12, "maxiter": 20000, "maxfev": 20000}
    c_sup, g_sup = float(c.max()), float(g.max())
    for i in np.argsort(c)[-starts:]:
        res = minimize(
            lambda x: -coriolis_gain(arm, x),
            np.r_[q[i], dq[i]],
            method="Nelder-Mead",
            options=options,
        )
        c_sup = max(c_sup, -float(res.fun))
    for i in np.argsort(g)[-starts:]:
        res = minimize(
            lambda x: -float(np.linalg.norm(arm.gravity(x))),
            q[i],
            method="Nelder-Mead",
            options=options,
        )
        g_sup = max(g_sup, -float(res.fun))
    return {"c_b": c_sup, "g_b": g_sup}


def round_up(x: float, digits: int = 3) -> float:
    """``x`` rounded up to ``digits`` significant digits."""
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(abs(x))))
    return math.ceil(x * scale - 1e-9) / scale


def documented_bounds(text: str) -> dict[str, float]:
    """The ``c_b = ... N·m·s²/rad²`` and ``g_b = ... N·m`` lines of docs/arm.md."""
    found: dict[str, float] = {}
    for name, value, unit in _BOUND_LINE.findall(text):
        assert unit == _UNITS[name], f"{name} has unit {unit}, expected {_UNITS[name]}"
        assert name not in found, f"{name} stated twice in {DOC}"
        found[name] = float(value)
    return found


# ------------------------------------------------------------------ Property 1
def test_mass_matrix_symmetric_positive_definite(arm: ArmModel) -> None:
    q, _ = random_states(500, seed=21)
    M = arm.mass_matrix(q)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    eig = np.linalg.eigvalsh(M)
    assert eig.min() > 0
    # M = (links' inertia, positive semidefinite) + diag(armature).
    assert eig.min() >= arm.arrays().armature.min() - 1e-12


def test_mass_matrix_independent_of_first_joint(paper_arm: ArmModel) -> None:
    """A yaw about the gravity axis changes nothing in M, C or G."""
    q, dq = random_states(50, seed=22)
    q0 = q.copy()
    q0[:, 0] = 0.0
    np.testing.assert_allclose(paper_arm.mass_matrix(q), paper_arm.mass_matrix(q0), atol=1e-14)
    np.testing.assert_allclose(
        paper_arm.coriolis_matrix(q, dq), paper_arm.coriolis_matrix(q0, dq), atol=1e-14
    )
    np.testing.assert_allclose(paper_arm.gravity(q), paper_arm.gravity(q0), atol=1e-13)


# ------------------------------------------------------------------ Property 2
def test_mdot_minus_2c_skew_symmetric(arm: ArmModel) -> None:
    q, dq = random_states(300, seed=23)
    h = 1e-6
    Mdot = (arm.mass_matrix(q + h * dq) - arm.mass_matrix(q - h * dq)) / (2 * h)
    S = Mdot - 2 * arm.coriolis_matrix(q, dq)
    assert np.abs(S + np.swapaxes(S, 1, 2)).max() < 1e-6
    # Equivalently, for any x: x^T (dM/dt - 2C) x = 0.
    x = np.random.default_rng(24).normal(size=(300, 4))
    assert np.abs(np.einsum("bi,bij,bj->b", x, S, x)).max() < 1e-6


def test_coriolis_times_dq_plus_gravity_is_bias_forces(arm: ArmModel) -> None:
    q, dq = random_states(300, seed=25)
    Cdq = np.einsum("bij,bj->bi", arm.coriolis_matrix(q, dq), dq)
    np.testing.assert_allclose(Cdq + arm.gravity(q), arm.bias_forces(q, dq), rtol=0, atol=1e-10)


def test_coriolis_linear_in_dq(arm: ArmModel) -> None:
    q, dq = random_states(50, seed=26)
    dq2 = random_states(50, seed=27)[1]
    C = arm.coriolis_matrix
    np.testing.assert_allclose(C(q, 2.0 * dq - dq2), 2.0 * C(q, dq) - C(q, dq2), atol=1e-12)


def potential_energy(arm: ArmModel, q: np.ndarray) -> float:
    """V(q) = -sum_i m_i g . c_i(q), from the link centres of mass."""
    oR, op = arm.frames(np.ascontiguousarray(q))
    c = op + np.einsum("nij,nj->ni", oR, [j.com for j in arm.joints])
    masses = np.array([j.mass for j in arm.joints])
    return -float(masses @ (c @ np.asarray(arm.gravity_vector)))


def test_gravity_is_gradient_of_potential(arm: ArmModel) -> None:
    q, _ = random_states(20, seed=28)
    h = 1e-6
    for x in q:
        grad = [
            (potential_energy(arm, x + h * e) - potential_energy(arm, x - h * e)) / (2 * h)
            for e in np.eye(4)
        ]
        np.testing.assert_allclose(arm.gravity(x), grad, rtol=0, atol=1e-7)


def test_energy_conserved_without_friction(arm: ArmModel) -> None:
    """M ddq + C dq + G = 0 keeps 1/2 dq^T M dq + V(q) constant."""

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:4], x[4:]
        return np.r_[dq, np.linalg.solve(arm.mass_matrix(q), -arm.bias_forces(q, dq))]

    def energy(x: np.ndarray) -> float:
        q, dq = x[:4], x[4:]
        return 0.5 * dq @ arm.mass_matrix(q) @ dq + potential_energy(arm, q)

    x0 = np.r_[0.3, 0.2, -0.9, 0.4, 1.0, -0.5, 2.0, 1.5]
    sol = solve_ivp(rhs, (0.0, 2.0), x0, method="DOP853", rtol=1e-11, atol=1e-11)
    assert sol.success
    E = np.array([energy(x) for x in sol.y.T])
    assert np.ptp(E) < 1e-7 * max(1.0, abs(E[0]))


# ------------------------------------------------------------------ Properties 3, 4
def test_documented_bounds_match_this_module() -> None:
    assert documented_bounds(DOC.read_text(encoding="utf-8")) == BOUNDS


def test_bounds_hold_at_fresh_random_states(paper_arm: ArmModel) -> None:
    q, dq = random_states(5000, seed=31)
    C = paper_arm.coriolis_matrix(q, dq)
    assert np.all(np.linalg.norm(C, 2, axis=(1, 2)) <= BOUNDS["c_b"] * np.linalg.norm(dq, axis=1))
    assert np.all(np.linalg.norm(paper_arm.gravity(q), axis=1) <= BOUNDS["g_b"])
    # The gravity torque is largest with the arm stretched out horizontally.
    assert np.linalg.norm(paper_arm.gravity(np.zeros(4))) <= BOUNDS["g_b"]


def test_bounds_are_the_documented_computation(paper_arm: ArmModel) -> None:
    """A fresh (smaller, differently seeded) estimate of the suprema: the documented
    constants must bound it and be no looser than the stated margin allows."""
    sup = estimate_suprema(paper_arm, samples=3000, starts=3, seed=32)
    for name, value in BOUNDS.items():
        assert sup[name] <= value, f"{name} = {value} is below a reachable {sup[name]:.6g}"
        assert value <= 1.01 * MARGIN * sup[name], f"{name} = {value} is looser than documented"


def main() -> None:
    """Print the paper arm's c_b and g_b the way docs/arm.md states them."""
    sup = estimate_suprema(load_arm("paper"), BOUND_SAMPLES, BOUND_STARTS, BOUND_SEED)
    print(f"# {BOUND_SAMPLES} random states (seed {BOUND_SEED}), best {BOUND_STARTS} polished;")
    print(f"# documented = {MARGIN} x supremum, rounded up to 3 significant digits")
    for name, value in sup.items():
        print(f"# sup {name}: {value:.6f}")
        print(f"{name} = {round_up(MARGIN * value):g} {_UNITS[name]}")


if __name__ == "__main__":
    main()
