"""A Pinocchio model built from an :class:`~ftcarm.model.tree.ArmModel`, as a test oracle.

Joint i becomes a ``JointModelRevoluteUnaligned`` about ``axes[i]`` at the
placement ``SE3(R_i, p_i)`` in its parent's frame, with the body's
``Inertia(mass, com, inertia)`` appended in the joint frame, the armature and
the gravity vector copied. Pinocchio's algorithms (``crba`` in particular)
assume its joints in depth-first order (a joint's subtree is the joints right
after it), which a topological order need not be, so the joints are added in
depth-first order and every answer is permuted back to the model's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.model.tree import ArmModel
from ftcarm.oracles.pinocchio_model import import_pinocchio


def depth_first_order(parents: np.ndarray) -> np.ndarray:
    """The joints in depth-first order (children in index order): ``order[k]`` is a joint."""
    n = len(parents)
    children: list[list[int]] = [[] for _ in range(n)]
    roots = []
    for i, k in enumerate(parents):
        (roots if k < 0 else children[k]).append(i)
    order: list[int] = []
    stack = roots[::-1]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(children[i][::-1])
    return np.array(order, dtype=np.int64)


@dataclass
class PinocchioTree:
    """Pinocchio's answers for the same model, one state at a time, in the model's order."""

    model: Any
    data: Any
    tool_frame: int
    order: np.ndarray
    pin: Any

    def _q(self, x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x, dtype=float)[self.order])

    def _vec(self, x: np.ndarray) -> np.ndarray:
        out = np.empty(len(self.order))
        out[self.order] = np.reshape(x, -1)
        return out

    def _mat(self, X: np.ndarray) -> np.ndarray:
        n = len(self.order)
        out = np.empty((n, n))
        out[np.ix_(self.order, self.order)] = np.reshape(X, (n, n))
        return out

    def _cols(self, X: np.ndarray) -> np.ndarray:
        out = np.empty_like(X)
        out[:, self.order] = X
        return out

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = self.pin.crba(self.model, self.data, self._q(q))
        return self._mat(np.triu(M) + np.triu(M, 1).T)

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        C = self.pin.computeCoriolisMatrix(self.model, self.data, self._q(q), self._q(dq))
        return self._mat(C.copy())

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self._vec(self.pin.computeGeneralizedGravity(self.model, self.data, self._q(q)))

    def bias_forces(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        nle = self.pin.nonLinearEffects(self.model, self.data, self._q(q), self._q(dq))
        return self._vec(nle)

    def rnea(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """``M ddq + C dq + G``; Pinocchio's rnea includes the armature term."""
        tau = self.pin.rnea(self.model, self.data, self._q(q), self._q(dq), self._q(ddq))
        return self._vec(tau)

    def tool(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) and its linear Jacobian (3, n), base-frame axes."""
        qp = self._q(q)
        self.pin.computeJointJacobians(self.model, self.data, qp)
        self.pin.framesForwardKinematics(self.model, self.data, qp)
        J = self.pin.getFrameJacobian(
            self.model, self.data, self.tool_frame, self.pin.LOCAL_WORLD_ALIGNED
        )
        return self.data.oMf[self.tool_frame].translation.copy(), self._cols(
            np.reshape(J, (6, -1))[:3].copy()
        )

    def tool_acceleration(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Classical acceleration of the tool point at ddq = 0: ``dJ/dt dq``."""
        zero = np.zeros(len(self.order))
        self.pin.forwardKinematics(self.model, self.data, self._q(q), self._q(dq), zero)
        acc = self.pin.getFrameClassicalAcceleration(
            self.model, self.data, self.tool_frame, self.pin.LOCAL_WORLD_ALIGNED
        )
        return acc.linear.copy()

    def joint_frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint frame in the base frame, model order: (n, 3, 3), (n, 3)."""
        self.pin.forwardKinematics(self.model, self.data, self._q(q))
        n = len(self.order)
        oR, op = np.empty((n, 3, 3)), np.empty((n, 3))
        for k, i in enumerate(self.order):
            oR[i] = self.data.oMi[k + 1].rotation
            op[i] = self.data.oMi[k + 1].translation
        return oR, op


def pinocchio_tree(model: ArmModel) -> PinocchioTree:
    pin = import_pinocchio()
    arrays = model.arrays()
    order = depth_first_order(arrays.parents)
    pin_id = {}
    pm = pin.Model()
    pm.name = model.name
    for i in order:
        j = model.joints[i]
        parent = 0 if j.parent < 0 else pin_id[j.parent]
        placement = pin.SE3(np.array(arrays.R[i]), np.array(arrays.p[i]))
        joint = pin.JointModelRevoluteUnaligned(np.array(arrays.axes[i]))
        jid = pm.addJoint(parent, joint, placement, j.name)
        inertia = pin.Inertia(j.mass, np.array(j.com), j.inertia_matrix())
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        pin_id[i] = jid
    pm.armature = np.array(arrays.armature[order])
    pm.gravity.linear = np.array(arrays.gravity)
    tool = pin.SE3(np.eye(3), np.array(arrays.tool_point))
    frame = pm.addFrame(
        pin.Frame("tool", pin_id[model.tool_frame], 0, tool, pin.FrameType.OP_FRAME)
    )
    return PinocchioTree(pm, pm.createData(), frame, order, pin)
