"""The hand-written kernels against Pinocchio, at many random states.

Pinocchio is the oracle: hand-derived dynamics are tested against a general
engine at many random states. Both are built from the same data file, so a
second, deliberately irregular arm proves that any serial revolute chain is
one data file away, not just the paper arm.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ftcarm import ArmModel, load_arm
from ftcarm.model.dh import from_dh

pytest.importorskip("pinocchio")
from ftcarm.oracles.pinocchio_model import PinocchioArm, pinocchio_arm

N_STATES = 250
TOL = 1e-9

# Nothing in this arm is special: a base offset, non-diagonal inertias,
# twists of -pi/2, pi/3 and others, nonzero d's, joint offsets, a tool point
# off every axis and gravity not along -z.
SECOND_ARM = """\
name = "skew"
description = "an irregular 4R arm, not the paper's"
gravity = [0.3, -0.2, -9.81]
tool = [0.05, -0.02, 0.07]

[[joints]]
name = "base"
a = 0.05
alpha = -1.5707963267948966   # -pi/2
d = 0.4
offset = 0.3
armature = 0.05
mass = 4.0
com = [0.01, 0.12, -0.02]
inertia = [0.05, 0.04, 0.03, 0.004, -0.002, 0.003]

[[joints]]
name = "upper"
a = 0.35
alpha = 1.0471975511965976    # pi/3
d = 0.08
offset = -0.7
armature = 0.02
mass = 2.5
com = [-0.15, 0.01, 0.02]
inertia = [0.004, 0.03, 0.028, 0.001, 0.0005, -0.0008]

[[joints]]
name = "fore"
a = 0.25
alpha = 0.5
d = -0.06
offset = 1.1
mass = 1.2
com = [-0.1, -0.01, 0.015]
inertia = [0.002, 0.009, 0.0085, -0.0004, 0.0002, 0.0003]

[[joints]]
name = "hand"
a = 0.1
alpha = -1.0
d = 0.03
offset = -0.4
armature = 0.01
mass = 0.6
com = [-0.04, 0.02, 0.01]
inertia = [0.0008, 0.0012, 0.001, 0.0001, -0.00005, 0.0002]
"""


@pytest.fixture(scope="module")
def second_arm_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("arms") / "skew.toml"
    path.write_text(SECOND_ARM, encoding="utf-8")
    return path


@pytest.fixture(scope="module", params=["paper", "second", "paper-tree", "second-tree"])
def arm_pair(
    request: pytest.FixtureRequest, second_arm_file: Path
) -> tuple[ArmModel, PinocchioArm]:
    """An arm read from DH, and the same arm as a plain tree (the tree's kernels)."""
    arm = load_arm(second_arm_file if request.param.startswith("second") else "paper")
    model = from_dh(arm) if request.param.endswith("-tree") else arm
    return model, pinocchio_arm(arm)


def random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states with q in [-pi, pi] and dq in [-3, 3] rad/s, shapes (n, 4)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 4)), rng.uniform(-3.0, 3.0, (n, 4))


def max_error(ours: Callable[..., np.ndarray], oracle: Callable[..., np.ndarray], *states) -> float:
    """Largest absolute difference between two functions over the given states."""
    return max(float(np.max(np.abs(ours(*x) - oracle(*x)))) for x in zip(*states, strict=True))


def test_second_arm_is_irregular(second_arm_file: Path) -> None:
    """The second arm really exercises what the paper arm leaves at zero."""
    arm = load_arm(second_arm_file)
    dh = arm.dh
    assert np.any(dh.dh[:, 2] != 0) and np.any(dh.dh[:, 3] != 0)
    assert {round(a, 6) for a in dh.dh[:, 1]} >= {round(-np.pi / 2, 6), round(np.pi / 3, 6)}
    off_diagonal = dh.inertias[:, [0, 0, 1], [1, 2, 2]]
    assert np.all(off_diagonal != 0)
    assert np.all(dh.tool_point != 0)


def test_mass_matrix(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    arm, pin = arm_pair
    q, _ = random_states(N_STATES, seed=1)
    assert max_error(arm.mass_matrix, pin.mass_matrix, q) < TOL


def test_coriolis_matrix(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    """The full matrix, not only C dq: ours is Christoffel form, as is Pinocchio's."""
    arm, pin = arm_pair
    q, dq = random_states(N_STATES, seed=2)
    assert max_error(arm.coriolis_matrix, pin.coriolis_matrix, q, dq) < TOL


def test_gravity(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    arm, pin = arm_pair
    q, _ = random_states(N_STATES, seed=3)
    assert max_error(arm.gravity, pin.gravity, q) < TOL


def test_bias_forces(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    arm, pin = arm_pair
    q, dq = random_states(N_STATES, seed=4)
    assert max_error(arm.bias_forces, pin.bias_forces, q, dq) < TOL


def test_tool_position(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    arm, pin = arm_pair
    q, _ = random_states(N_STATES, seed=5)
    assert max_error(arm.tool_position, pin.tool_position, q) < TOL


def test_forward_dynamics(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    """M ddq + h = tau solved with our M and h gives Pinocchio's ABA answer."""
    arm, pin = arm_pair
    q, dq = random_states(50, seed=6)
    tau = np.random.default_rng(7).uniform(-20.0, 20.0, (50, 4))
    ddq = np.linalg.solve(arm.mass_matrix(q), (tau - arm.bias_forces(q, dq))[..., None])[..., 0]
    expected = np.array([pin.forward_dynamics(*x) for x in zip(q, dq, tau, strict=True)])
    np.testing.assert_allclose(ddq, expected, rtol=0, atol=1e-8)


def test_batch_equals_single(arm_pair: tuple[ArmModel, PinocchioArm]) -> None:
    """The (B, 4) forms run the same kernel per state: bit for bit equal."""
    arm, _ = arm_pair
    q, dq = random_states(64, seed=8)
    M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, dq), arm.gravity(q)
    h, p = arm.bias_forces(q, dq), arm.tool_position(q)
    pj, J, dJ = arm.jacobian_and_derivative(q, dq)
    assert M.shape == (64, 4, 4) and C.shape == (64, 4, 4) and J.shape == (64, 3, 4)
    assert G.shape == (64, 4) and h.shape == (64, 4) and p.shape == (64, 3)
    for b in range(64):
        np.testing.assert_array_equal(M[b], arm.mass_matrix(q[b]))
        np.testing.assert_array_equal(C[b], arm.coriolis_matrix(q[b], dq[b]))
        np.testing.assert_array_equal(G[b], arm.gravity(q[b]))
        np.testing.assert_array_equal(h[b], arm.bias_forces(q[b], dq[b]))
        np.testing.assert_array_equal(p[b], arm.tool_position(q[b]))
        single = arm.jacobian_and_derivative(q[b], dq[b])
        for got, want in zip((pj[b], J[b], dJ[b]), single, strict=True):
            np.testing.assert_array_equal(got, want)
