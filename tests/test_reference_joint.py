"""Joint-space references for any n: derivatives against finite differences, waypoints at
rest, and the joint-limit check at load time."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm.components.reference import JointSine, Waypoints, joint_reference
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.model.loader import builtin_arm_model


def _fd(f, t, h=1e-5):
    """Central differences of ``f(t) -> (q, dq, ddq)``: (dq, ddq) from q and dq."""
    qp, dqp, _ = f(t + h)
    qm, dqm, _ = f(t - h)
    return (qp - qm) / (2 * h), (dqp - dqm) / (2 * h)


def _check(ref, t):
    _q, dq, ddq = ref.joint(t)
    fdq, fddq = _fd(ref.joint, t)
    np.testing.assert_allclose(dq, fdq, atol=1e-7 * (1 + np.abs(dq).max()))
    np.testing.assert_allclose(ddq, fddq, atol=1e-6 * (1 + np.abs(ddq).max()))


def test_joint_sine_derivatives_match_finite_differences():
    ref = JointSine(center=(0.1, -0.5, 0.3), amplitude=(0.2, 0.4, 0.1),
                    frequency=(0.1, 0.3, 1.0), phase=(0.0, 0.7, -2.0))  # fmt: skip
    _check(ref, np.linspace(0.0, 7.0, 301))
    q, dq, _ = ref.joint(np.array([0.0]))
    np.testing.assert_allclose(q[0], (0.3, -0.5 + 0.4 * np.cos(0.7), 0.3 + 0.1 * np.cos(-2.0)))
    assert dq[0, 0] == 0.0  # phase 0: starts at rest


def test_waypoints_are_minimum_jerk_and_rest_at_each_waypoint():
    ref = Waypoints(times=(0.0, 1.0, 2.5, 4.0), q=((0, 0), (0.5, -0.2), (0.1, 0.3), (0.1, 0.3)))
    t = np.linspace(0.013, 3.99, 400)  # away from the knots, where d³q jumps
    _check(ref, t[np.min(np.abs(t[:, None] - [1.0, 2.5]), axis=1) > 1e-3])
    q, dq, ddq = ref.joint(np.array([-1.0, 0.0, 1.0, 2.5, 4.0, 9.0]))
    np.testing.assert_allclose(q, [[0, 0], [0, 0], [0.5, -0.2], [0.1, 0.3], [0.1, 0.3],
                                   [0.1, 0.3]], atol=1e-15)  # fmt: skip
    assert np.abs(dq).max() < 1e-15 and np.abs(ddq).max() < 1e-12
    q_mid, dq_mid, ddq_mid = ref.joint(np.array([0.5]))
    np.testing.assert_allclose(q_mid[0], [0.25, -0.1])  # s(1/2) = 1/2
    np.testing.assert_allclose(dq_mid[0], [0.5 * 1.875, -0.2 * 1.875])  # s'(1/2) = 15/8
    np.testing.assert_allclose(ddq_mid[0], 0.0, atol=1e-12)


def test_joint_reference_needs_as_many_joints_as_the_arm():
    arm = builtin_arm_model("ur5")
    with pytest.raises(ValueError, match="3 joints, the arm 6"):
        joint_reference(arm, JointSine((0,) * 3, (0,) * 3, (0,) * 3, (0,) * 3), np.zeros(2))


def _write(tmp_path, reference: str):
    path = tmp_path / "s.toml"
    path.write_text(
        f'name = "s"\narm = "panda"\n[simulation]\nduration = 4.0\n[reference]\n{reference}\n'
        "[controllers.pd_g]\nkp = 1.0\nkd = 0.1\n"
    )
    return path


def test_joint_limits_checked_at_load_time(tmp_path):
    # panda joint 4 lives in [-3.0718, -0.0698]: centre -0.3, amplitude 0.5 leaves it
    path = _write(tmp_path, 'kind = "joint_sine"\ncenter = [0, 0, 0, -0.3, 0, 1.8, 0]\n'
                  "amplitude = [0, 0, 0, 0.5, 0, 0, 0]\nfrequency = 0.1")  # fmt: skip
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert "\n" not in msg and exc.value.key == "reference"
    assert "at t = 0 s joint 4 (panda_joint4) is above its upper limit" in msg


def test_waypoints_read_and_checked(tmp_path):
    good = ('kind = "waypoints"\ntimes = [0.0, 2.0, 4.0]\n'
            "q = [[0, 0, 0, -1.8, 0, 1.8, 0.8], [0.3, 0.2, 0, -1.6, 0, 1.9, 0.8],"
            " [0, 0, 0, -1.8, 0, 1.8, 0.8]]")  # fmt: skip
    sc = load_scenario(_write(tmp_path, good))
    assert sc.reference.times == (0.0, 2.0, 4.0) and sc.reference.q[1][0] == 0.3
    bad = good.replace("[0.3, 0.2, 0, -1.6, 0, 1.9, 0.8]", "[0.3, 0.2]")
    with pytest.raises(ConfigError, match=r"reference\.q\[2\]: must be 7 finite numbers"):
        load_scenario(_write(tmp_path, bad))
    back = good.replace("[0.0, 2.0, 4.0]", "[0.0, 2.0, 1.0]")
    with pytest.raises(ConfigError, match=r"times\[3\]: waypoint times must increase"):
        load_scenario(_write(tmp_path, back))
    fast = good.replace("[0.0, 2.0, 4.0]", "[0.0, 0.1, 4.0]")
    with pytest.raises(ConfigError, match="faster than its velocity limit"):
        load_scenario(_write(tmp_path, fast))


def test_cosine_line_accepted_for_a_tree_arm(tmp_path):
    # resolved rates since the ik branch: tests/test_reference_task.py
    sc = load_scenario(_write(tmp_path, 'kind = "cosine_line"'))
    assert sc.reference.center == (0.38, 0.0, 0.4)
