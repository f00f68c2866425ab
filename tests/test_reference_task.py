"""The task-space line of eq. (29) for any arm: resolved rates with a null-space posture.

Oracles: the arm's forward kinematics (the tool on x_d at every sample), central
differences of θd and θ̇d (θ̇d, θ̈d are the ODE's rate and its derivative, computed from J
and J̇, not by differencing), the posture condition N (q_p - θ) = 0 at t = 0, and for the
paper arm the closed form of the current main, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftcarm import load_arm
from ftcarm.components.reference import (
    CosineLine,
    _joint_reference,
    default_posture,
    joint_reference,
)
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.model.dh import Joint, dh_arm
from ftcarm.model.loader import builtin_arm_model
from ftcarm.model.tree import ArmModel
from ftcarm.sim.simulator import simulate

UR5_POSTURE = (0.0, -1.2, 1.2, -1.5, -1.5, 0.0)
LINES = {
    "panda": CosineLine(center=(0.5, 0.0, 0.4), amplitude=(0.0, 0.15, 0.1)),
    "ur5": CosineLine(center=(0.4, 0.2, 0.3), amplitude=(0.0, 0.2, 0.1), posture=UR5_POSTURE),
}


def _rrr() -> ArmModel:
    """A 3-joint DH arm (yaw + planar 2R): not the paper's structure, so resolved rates."""

    def link(name: str, a: float, alpha: float, d: float) -> Joint:
        L = max(a, d)
        return Joint(name, a, alpha, d, 0.0, 0.01, 1.0, (-a / 2, 0.0, 0.0),
                     (1e-3, L * L / 12, L * L / 12, 0.0, 0.0, 0.0))  # fmt: skip

    joints = [link("yaw", 0.0, math.pi / 2, 0.3), link("shoulder", 0.3, 0.0, 0.0),
              link("elbow", 0.25, 0.0, 0.0)]  # fmt: skip
    return dh_arm("rrr", joints)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_tool_on_the_line_at_every_sample_and_continuous(name):
    arm, line = builtin_arm_model(name), LINES[name]
    ts = 0.01
    t = np.arange(3001) * ts  # 30 s, the scenarios' sampling
    ref = joint_reference(arm, line, t)
    err = np.linalg.norm(arm.tool_position(ref.q) - line.task(t)[0], axis=1)
    assert err.max() < 1e-9
    # continuous: no sample moves further than the rate allows (a branch jump would)
    step = np.abs(np.diff(ref.q, axis=0)).max(axis=0)
    assert np.all(step <= 1.01 * ts * np.abs(ref.dq).max(axis=0) + 1e-12)
    # starts at rest (phase 0) at a posture-stationary point: N (q_p - θ(0)) = 0
    assert np.abs(ref.dq[0]).max() < 1e-9
    qp = np.array(line.posture) if line.posture else default_posture(arm)
    J = arm.jacobian(ref.q[0])
    d = qp - ref.q[0]
    assert np.linalg.norm(d - np.linalg.pinv(J) @ (J @ d)) < 1e-9
    # a closed line: after one period the tool is back, and the posture pull has settled
    # the self-motion, so θd nearly repeats (k = 1/s, 10 s period)
    assert np.abs(ref.q[1000] - ref.q[2000]).max() < 1e-2


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_rates_match_central_differences_with_second_order_error(name):
    """θ̇d against (θd[k+1] - θd[k-1]) / 2h, θ̈d against the same of θ̇d. The differencing
    error is h²/6 |d³θ| (about 1e-7 of the peak at h = 1 ms for these 0.1 Hz lines), the
    RK4 and Newton contributions are O(h⁴) and 1e-16: so the relative error is below
    1e-6 at 1 ms and falls by 4 when h halves (a wrong θ̇d or θ̈d gives an error of order
    1 that does not fall)."""
    arm, line = builtin_arm_model(name), LINES[name]
    errors = []
    for h in (2e-3, 1e-3):
        t = np.arange(round(6.0 / h) + 1) * h
        ref = joint_reference(arm, line, t)
        e1 = np.abs((ref.q[2:] - ref.q[:-2]) / (2 * h) - ref.dq[1:-1]).max()
        e2 = np.abs((ref.dq[2:] - ref.dq[:-2]) / (2 * h) - ref.ddq[1:-1]).max()
        errors.append((e1 / np.abs(ref.dq).max(), e2 / np.abs(ref.ddq).max()))
    (a1, a2), (b1, b2) = errors
    assert b1 < 1e-6 and b2 < 1e-6
    assert 3.5 < a1 / b1 < 4.5 and 3.5 < a2 / b2 < 4.5


def test_posture_and_seed_choose_the_solution():
    arm = builtin_arm_model("ur5")
    t = np.arange(501) * 0.01
    base = joint_reference(arm, LINES["ur5"], t)
    other = CosineLine(center=(0.4, 0.2, 0.3), amplitude=(0.0, 0.2, 0.1),
                       posture=(0.0, -1.0, 1.0, -1.2, -1.5, 0.5))  # fmt: skip
    moved = joint_reference(arm, other, t)
    assert np.abs(moved.q - base.q).max() > 0.1  # another self-motion ...
    for ref, line in ((base, LINES["ur5"]), (moved, other)):  # ... on the same line
        assert np.abs(arm.tool_position(ref.q) - line.task(t)[0]).max() < 1e-9
    # the seed q0 picks the branch: elbow down on the 3-joint DH arm
    rrr, t = _rrr(), np.arange(1001) * 0.01
    up = CosineLine(center=(0.3, 0.1, 0.4), amplitude=(0.0, 0.1, 0.1), q0=(0.0, 0.8, -1.5))
    down = CosineLine(center=(0.3, 0.1, 0.4), amplitude=(0.0, 0.1, 0.1), q0=(0.0, 0.1, 1.5))
    qu, qd = joint_reference(rrr, up, t).q, joint_reference(rrr, down, t).q
    assert np.all(qu[:, 2] < 0) and np.all(qd[:, 2] > 0)
    for q, line in ((qu, up), (qd, down)):
        assert np.abs(rrr.tool_position(q) - line.task(t)[0]).max() < 1e-9


def test_paper_arm_keeps_its_closed_form_bit_for_bit():
    arm = load_arm("paper")
    assert arm.closed_form_ik and not _rrr().closed_form_ik
    t = np.arange(3001) * 0.01
    ref = joint_reference(arm, CosineLine(), t)
    old = _joint_reference(arm, CosineLine(), t)
    for a, b in ((ref.q, old.q), (ref.dq, old.dq), (ref.ddq, old.ddq)):
        assert np.array_equal(a, b)
    # values of main before this change (541242e), to rounding across machines
    np.testing.assert_allclose(
        ref.q[777], [0.06212176023947069, 1.404905948233523, -2.164985813439439,
                     0.760079865205916], rtol=1e-14)  # fmt: skip
    np.testing.assert_allclose(
        ref.dq[777], [0.227283328866614, 0.2246133465434647, 0.1924763425846011,
                      -0.4170896891280658], rtol=1e-13)  # fmt: skip
    np.testing.assert_allclose(
        ref.ddq[2500], [0.1280641351555985, 0.2339049038714121, -0.11518631423812918,
                        -0.11871858963328291], rtol=1e-13)  # fmt: skip


def test_out_of_reach_is_one_line_with_time_point_and_residual():
    arm = builtin_arm_model("panda")
    line = CosineLine(center=(0.5, 0.0, 0.4), amplitude=(0.0, 0.0, 0.2), frequency=0.1)
    t = np.arange(3001) * 0.01
    joint_reference(arm, line, t)  # reachable ...
    far = CosineLine(center=(0.5, 0.0, 0.4), amplitude=(0.6, 0.0, 0.0), phase=math.pi)
    with pytest.raises(ValueError) as exc:  # ... this one leaves the workspace on the way
        joint_reference(arm, far, t)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("at t = ") and " m is out of reach (IK residual " in msg
    when = float(msg.split("at t = ")[1].split(" s")[0])
    x = 0.5 - 0.6 * math.cos(2 * math.pi * 0.1 * when)
    assert 0.1 < when < 5.0 and x > 0.8 and f"({x:.4g}, 0, " in msg


def test_singular_path_is_one_line_with_time_and_point():
    # through the yaw axis of the 3-joint arm: reachable, but J loses rank at x = 0
    line = CosineLine(center=(0.0, 0.0, 0.5), amplitude=(0.2, 0.0, 0.0), q0=(0.0, 0.8, -1.5))
    with pytest.raises(ValueError) as exc:
        joint_reference(_rrr(), line, np.arange(1001) * 0.01)
    msg = str(exc.value)
    assert msg.startswith("at t = 2.5 s the point (0, 0, 0.5) m is near a singularity")
    assert "smallest singular value of J" in msg and "\n" not in msg


def test_other_dh_arm_on_the_line():
    arm, t = _rrr(), np.arange(1001) * 0.01
    line = CosineLine(center=(0.3, 0.1, 0.4), amplitude=(0.0, 0.1, 0.1), q0=(0.0, 0.8, -1.5))
    ref = joint_reference(arm, line, t)
    assert np.abs(arm.tool_position(ref.q) - line.task(t)[0]).max() < 1e-9


def _write(tmp_path, reference: str, duration: float = 1.0):
    path = tmp_path / "s.toml"
    path.write_text(
        f'name = "s"\narm = "panda"\n[simulation]\nduration = {duration}\n'
        f'sample_time = 0.01\n[reference]\nkind = "cosine_line"\n{reference}\n'
        "[controllers.pd_g]\n"
    )
    return path


def test_panda_scenario_loads_and_runs_pd_g(tmp_path):
    sc = load_scenario(_write(tmp_path, "center = [0.5, 0.0, 0.4]\namplitude = [0.0, 0.15, 0.1]"))
    assert sc.reference.posture is None and sc.reference.posture_gain == 1.0
    res = simulate(sc, "pd_g")
    assert res.t[-1] == pytest.approx(1.0)
    assert np.isfinite(res.error).all() and np.abs(res.error).max() < 0.05  # rad


def test_scenario_reads_and_checks_the_posture_keys(tmp_path):
    ok = ("center = [0.5, 0.0, 0.4]\namplitude = [0.0, 0.15, 0.1]\n"
          "posture = [0, 0.2, 0, -1.8, 0, 1.8, 0.8]\nq0 = [0, 0.2, 0, -1.8, 0, 1.8, 0.8]\n"
          "posture_gain = 2.0\npitch = 0.0")  # fmt: skip
    sc = load_scenario(_write(tmp_path, ok))
    assert sc.reference.posture == (0, 0.2, 0, -1.8, 0, 1.8, 0.8)
    assert sc.reference.q0 == sc.reference.posture and sc.reference.posture_gain == 2.0
    with pytest.raises(ConfigError, match=r"reference\.pitch: the tool pitch is held only"):
        load_scenario(_write(tmp_path, ok.replace("pitch = 0.0", "pitch = 0.3")))
    with pytest.raises(ConfigError, match=r"reference\.posture"):
        load_scenario(_write(tmp_path, ok.replace("posture = [0, 0.2, ", "posture = [")))
    far = "center = [1.5, 0.0, 0.4]\namplitude = [0.0, 0.15, 0.1]"
    with pytest.raises(ConfigError) as exc:
        load_scenario(_write(tmp_path, far))
    assert exc.value.key == "reference" and "\n" not in str(exc.value)
    assert "trajectory not feasible: at t = 0 s the point (1.5, 0.15, 0.5) m is out of reach" in (
        str(exc.value)
    )
    # the joint-limit check applies: 3 Hz makes the joints too fast
    fast = "center = [0.5, 0.0, 0.4]\namplitude = [0.0, 0.15, 0.1]\nfrequency = 3.0"
    with pytest.raises(ConfigError, match="faster than its velocity limit"):
        load_scenario(_write(tmp_path, fast))
