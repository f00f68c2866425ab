"""Forward kinematics, Jacobians and inverse kinematics of the paper arm.

Oracles: the closed-form tool point of docs/paper.md §5, central finite differences for J
and dJ/dt, and FK itself for IK (round trips over the reachable workspace).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ftcarm import ConfigError, dh_arm, load_arm
from ftcarm.model.dh import from_dh
from ftcarm.model.tree import ArmModel

D1, A2, A3, A4 = 0.30, 0.30, 0.25, 0.15


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return load_arm("paper")


@pytest.fixture(scope="module", params=["dh", "tree"])
def kin(request: pytest.FixtureRequest) -> ArmModel:
    """The paper arm as read (its DH table's kernels), and as a plain tree."""
    paper = load_arm("paper")
    return paper if request.param == "dh" else from_dh(paper)


def random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """q in [-pi, pi], dq in [-3, 3] rad/s, both (n, 4)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 4)), rng.uniform(-3.0, 3.0, (n, 4))


def closed_form_tool(q: np.ndarray) -> np.ndarray:
    """docs/paper.md §5: r = a2 c2 + a3 c23 + a4 c234, x = r c1, y = r s1, z = d1 + ..."""
    q1, q2, q3, q4 = q.T
    r = A2 * np.cos(q2) + A3 * np.cos(q2 + q3) + A4 * np.cos(q2 + q3 + q4)
    z = D1 + A2 * np.sin(q2) + A3 * np.sin(q2 + q3) + A4 * np.sin(q2 + q3 + q4)
    return np.stack([r * np.cos(q1), r * np.sin(q1), z], axis=-1)


def paper_reference(t: np.ndarray, f: float = 0.1) -> np.ndarray:
    """Eq. (29): x_d(t) = (0.38, 0.14 cos 2 pi f t, 0.4 + 0.14 cos 2 pi f t), shape (T, 3)."""
    c = np.cos(2 * np.pi * f * t)
    return np.stack([np.full_like(t, 0.38), 0.14 * c, 0.4 + 0.14 * c], axis=-1)


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.angle(np.exp(1j * angle))


# ------------------------------------------------------------------ forward kinematics
def test_tool_position_matches_closed_form(kin: ArmModel) -> None:
    q, _ = random_states(500, seed=1)
    np.testing.assert_allclose(kin.tool_position(q), closed_form_tool(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(kin.tool_position(np.zeros(4)), [0.7, 0.0, 0.3], atol=1e-15)


def test_jacobian_matches_finite_differences(kin: ArmModel) -> None:
    q, _ = random_states(200, seed=2)
    h = 1e-6
    J = kin.jacobian(q)
    assert J.shape == (200, 3, 4)
    for k, e in enumerate(np.eye(4)):
        fd = (kin.tool_position(q + h * e) - kin.tool_position(q - h * e)) / (2 * h)
        assert np.abs(J[:, :, k] - fd).max() < 1e-7


def test_jacobian_derivative_matches_finite_differences(kin: ArmModel) -> None:
    """dJ/dt along dq = d/dt J(q + t dq) at t = 0."""
    q, dq = random_states(200, seed=3)
    h = 1e-6
    p, J, dJ = kin.jacobian_and_derivative(q, dq)
    fd = (kin.jacobian(q + h * dq) - kin.jacobian(q - h * dq)) / (2 * h)
    assert np.abs(dJ - fd).max() < 1e-7
    np.testing.assert_array_equal(p, kin.tool_position(q))
    np.testing.assert_array_equal(J, kin.jacobian(q))


def test_jacobian_single_and_batch(kin: ArmModel) -> None:
    q, dq = random_states(8, seed=4)
    batch = kin.jacobian_and_derivative(q, dq)
    for b in range(8):
        for got, want in zip(kin.jacobian_and_derivative(q[b], dq[b]), batch, strict=True):
            np.testing.assert_array_equal(got, want[b])


def test_mismatched_state_shapes_raise(kin: ArmModel) -> None:
    """The kernels index dq like q without bounds checks: the wrapper must refuse."""
    q, dq = random_states(8, seed=5)
    for call in (kin.coriolis_matrix, kin.bias_forces, kin.jacobian_and_derivative):
        with pytest.raises(ValueError, match="shapes differ"):
            call(q, dq[:2])
        with pytest.raises(ValueError, match="shapes differ"):
            call(q, dq[0])
    with pytest.raises(ValueError, match=r"shape \(4,\) or \(B, 4\)"):
        kin.mass_matrix(np.zeros(3))


def test_pitch(arm: ArmModel) -> None:
    q, _ = random_states(10, seed=6)
    np.testing.assert_allclose(arm.pitch(q), q[:, 1] + q[:, 2] + q[:, 3], atol=1e-15)


# ------------------------------------------------------------------ inverse kinematics
@settings(max_examples=200, deadline=None)
@given(
    q1=st.floats(-math.pi + 1e-3, math.pi - 1e-3),
    q2=st.floats(-math.pi, math.pi),
    q3=st.floats(-math.pi + 0.05, -0.05),
)
def test_ik_round_trip(q1: float, q2: float, q3: float) -> None:
    """Elbow-up, pitch-0 joint angles -> FK -> IK gives the point back (and the angles).

    IK faces the point (q1 = atan2(y, x)), so it covers the targets whose planar
    radius r = a2 c2 + a3 c23 + a4 is positive. With r < 0 the arm reaches back
    over the yaw axis; pitch 0 there is pitch pi for the facing yaw, which IK
    (rightly) reports as out of reach.
    """
    arm = load_arm("paper")
    q = np.array([q1, q2, q3, -q2 - q3])
    r = A2 * math.cos(q2) + A3 * math.cos(q2 + q3) + A4
    assume(r > 1e-3)
    p = arm.tool_position(q)
    q_ik = arm.inverse_kinematics(p)
    np.testing.assert_allclose(arm.tool_position(q_ik), p, rtol=0, atol=1e-9)
    assert abs(arm.pitch(q_ik)) < 1e-9
    assert -math.pi <= q_ik[2] <= 0.0  # elbow up
    np.testing.assert_allclose(wrap(q_ik - q), 0.0, atol=1e-7)


def test_ik_paper_reference_reachable(arm: ArmModel) -> None:
    """Eq. (29) on a 1 ms grid over the 30 s run: every point reachable, FK(IK) exact."""
    t = np.arange(30001) * 1e-3
    x_d = paper_reference(t)
    q_d = arm.inverse_kinematics(x_d)
    assert q_d.shape == (30001, 4) and np.all(np.isfinite(q_d))
    assert np.abs(arm.tool_position(q_d) - x_d).max() < 1e-9
    assert np.abs(arm.pitch(q_d)).max() < 1e-12
    assert np.all(q_d[:, 2] < 0)  # elbow up throughout
    # The reference is smooth, so is its IK: no branch jumps on the grid.
    assert np.abs(np.diff(q_d, axis=0)).max() < 1e-2


def test_ik_batch_equals_single(arm: ArmModel) -> None:
    x_d = paper_reference(np.linspace(0.0, 30.0, 37))
    Q = arm.inverse_kinematics(x_d)
    for b in range(len(x_d)):
        np.testing.assert_array_equal(Q[b], arm.inverse_kinematics(x_d[b]))


def test_ik_with_nonzero_pitch(arm: ArmModel) -> None:
    p = np.array([0.3, 0.2, 0.45])
    for pitch in (-0.6, 0.0, 0.4):
        q = arm.inverse_kinematics(p, pitch=pitch)
        np.testing.assert_allclose(arm.tool_position(q), p, atol=1e-12)
        assert arm.pitch(q) == pytest.approx(pitch, abs=1e-12)


@pytest.mark.parametrize(
    ("point", "why"),
    [
        ((2.0, 0.0, 0.3), "out of reach"),
        ((0.0, 0.0, 0.5), "on the yaw axis"),
        ((0.16, 0.0, 0.3), "out of reach"),  # wrist inside the inner radius |a2 - a3|
    ],
)
def test_ik_unreachable_point_raises(
    arm: ArmModel, point: tuple[float, float, float], why: str
) -> None:
    with pytest.raises(ValueError, match=why) as info:
        arm.inverse_kinematics(np.array(point))
    message = str(info.value)
    assert "'paper'" in message and "reaches [0.05, 0.55] m" in message


def test_ik_names_first_unreachable_point_of_a_batch(arm: ArmModel) -> None:
    P = np.array([[0.38, 0.0, 0.4], [0.38, 0.1, 0.4], [3.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"point \[3\.0, 0\.0, 0\.0\]"):
        arm.inverse_kinematics(P)


def test_ik_refuses_other_arm_shapes(arm: ArmModel) -> None:
    """Closed-form IK is for yaw + planar 3R arms; any other arm is told so."""
    joints = list(arm.dh.joints)
    joints[2] = dataclasses.replace(joints[2], alpha=0.3)
    other = dh_arm("bent", joints)
    with pytest.raises(ConfigError, match="yaw \\+ planar 3R"):
        other.inverse_kinematics(np.array([0.38, 0.0, 0.4]))


def test_link_points_are_the_rigid_arm_ending_at_the_tool() -> None:
    """link_points (for drawing): base, frame origins, tool; its last point is the tool and
    the distance between consecutive points does not depend on q (rigid links)."""
    arm = load_arm("paper")
    q = np.random.default_rng(3).uniform(-2, 2, (50, arm.n))
    pts = arm.link_points(q)
    assert pts.shape == (50, arm.n + 2, 3)
    np.testing.assert_allclose(pts[:, -1], arm.tool_position(q), atol=1e-12)
    np.testing.assert_array_equal(pts[:, 0], 0.0)
    lengths = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    np.testing.assert_allclose(lengths, lengths[:1].repeat(50, axis=0), atol=1e-12)
    np.testing.assert_array_equal(arm.link_points(q[0]), pts[0])
