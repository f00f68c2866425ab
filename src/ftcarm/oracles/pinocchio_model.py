"""A Pinocchio model built from the DH table of an arm read from DH (``model.dh``, an
:class:`~ftcarm.model.dh.DHArm`), as an oracle.

Pinocchio joint i's frame is DH frame i-1 turned by the joint offset, so its
placement in the parent joint's frame is ``Tz(d) Tx(a) Rx(alpha)`` of the
previous DH row followed by ``Rz(offset_i)``. Link i's body frame (DH frame i)
sits at ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` in joint i's frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.model.tree import ArmModel


def import_pinocchio() -> Any:
    """The ``pinocchio`` module, or an ImportError that says how to install it."""
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the Pinocchio oracle needs the 'pin' package: pip install 'ftcarm[test]'"
        ) from exc
    return pinocchio


def _dh_placement(pin: Any, a: float, alpha: float, d: float) -> Any:
    ca, sa = np.cos(alpha), np.sin(alpha)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return pin.SE3(rot, np.array([a, 0.0, d]))


def _rz(pin: Any, angle: float) -> Any:
    c, s = np.cos(angle), np.sin(angle)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


@dataclass
class PinocchioArm:
    """Pinocchio's answers for the same arm, one state at a time."""

    model: Any
    data: Any
    tool_frame: int
    pin: Any

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = self.pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def bias_forces(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.pin.nonLinearEffects(self.model, self.data, q, dq).copy()

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        self.pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tool_frame].translation.copy()

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return self.pin.aba(self.model, self.data, q, dq, tau).copy()


def pinocchio_arm(model_or_table: Any) -> PinocchioArm:
    """Pinocchio's model of an arm read from DH (or of its table), built from the DH rows."""
    arm = model_or_table.dh if isinstance(model_or_table, ArmModel) else model_or_table
    pin = import_pinocchio()
    model = pin.Model()
    model.name = arm.name
    parent = 0
    prev = pin.SE3.Identity()
    for i, j in enumerate(arm.joints):
        placement = prev * _rz(pin, j.offset)
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}_{j.name}")
        body = _dh_placement(pin, j.a, j.alpha, j.d)
        inertia = pin.Inertia(j.mass, np.array(j.com), j.inertia_matrix())
        model.appendBodyToJoint(jid, body.act(inertia), pin.SE3.Identity())
        parent, prev = jid, body
    model.armature = np.array(arm.armatures)
    model.gravity.linear = np.array(arm.gvec)
    tool = prev * pin.SE3(np.eye(3), np.array(arm.tool_point))
    frame = model.addFrame(pin.Frame("tool", parent, 0, tool, pin.FrameType.OP_FRAME))
    return PinocchioArm(model, model.createData(), frame, pin)
