"""The DH arm file format: a serial chain of revolute joints by standard DH rows, read into
the one arm model, :class:`ftcarm.model.tree.ArmModel`.

``load_dh_arm("paper" | path)`` reads a DH TOML file (format in ``ftcarm/arms/paper.toml``
and ``docs/arm.md``), validates it, and returns an :class:`~ftcarm.model.tree.ArmModel`;
:func:`ftcarm.load_arm` reads every kind of arm (DH files among them).
:func:`dh_arm` builds one from :class:`Joint` rows in Python. The model keeps its table, a
:class:`DHArm` (``model.dh``), which it computes with where a DH table has more to say:
the closed-form inverse kinematics of the paper's yaw + planar 3R structure, the DH file
it writes back, the DH kernels (:mod:`ftcarm.dynamics.dh`) of its M, C, G.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftcarm.dynamics import dh as K
from ftcarm.errors import ConfigError
from ftcarm.model.toml import Reader, expect_kind, parse, resolve, toml_string
from ftcarm.model.tree import (
    ArmModel,
    TreeJoint,
    inertia6,
    principal_moments,
    shifted_body,
    tuple3x3,
)

Array = NDArray[np.float64]

_INERTIA_KEYS = "[ixx, iyy, izz, ixy, ixz, iyz]"


@dataclass(frozen=True)
class Joint:
    """One revolute joint and the link it moves (standard DH row)."""

    name: str
    a: float
    alpha: float
    d: float
    offset: float
    armature: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    def inertia_matrix(self) -> Array:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@dataclass(frozen=True, eq=False)
class DHArm:
    """A validated DH table (build it with :meth:`DHArm.from_joints`): the description that
    a model read from DH keeps as ``model.dh``, and the arrays of the DH kernels."""

    name: str
    description: str
    joints: tuple[Joint, ...]
    gravity_vector: tuple[float, float, float]
    tool: tuple[float, float, float]
    source: str = "<memory>"
    # Plain arrays for the compiled kernels, derived from the fields above.
    dh: Array = field(init=False, repr=False)
    masses: Array = field(init=False, repr=False)
    coms: Array = field(init=False, repr=False)
    inertias: Array = field(init=False, repr=False)
    armatures: Array = field(init=False, repr=False)
    gvec: Array = field(init=False, repr=False)
    tool_point: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        js = self.joints
        arrays = {
            "dh": np.array([[j.a, j.alpha, j.d, j.offset] for j in js], dtype=float),
            "masses": np.array([j.mass for j in js], dtype=float),
            "coms": np.array([j.com for j in js], dtype=float),
            "inertias": np.array([j.inertia_matrix() for j in js], dtype=float),
            "armatures": np.array([j.armature for j in js], dtype=float),
            "gvec": np.array(self.gravity_vector, dtype=float),
            "tool_point": np.array(self.tool, dtype=float),
        }
        for name, value in arrays.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------- facts
    @property
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""
        return len(self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        """The joints' names, base to tip."""
        return tuple(j.name for j in self.joints)

    @property
    def total_mass(self) -> float:
        return float(self.masses.sum())

    def scaled(self, scale: float) -> DHArm:
        """The table with every link's mass and inertia times ``scale``, named
        ``NAME*SCALE`` (:meth:`ftcarm.model.tree.ArmModel.scaled`)."""
        joints = [
            dataclasses.replace(j, mass=j.mass * scale, inertia=tuple(x * scale for x in j.inertia))
            for j in self.joints
        ]
        return DHArm.from_joints(f"{self.name}*{scale:g}", joints, self.gravity_vector,
                                 self.tool, self.description, self.source)  # fmt: skip

    def with_point_mass(self, mass: float, point: ArrayLike | None = None) -> DHArm:
        """The table with a point mass at ``point`` in the last DH frame (default: the tool
        point), named ``NAME+MASSkg`` (:meth:`ftcarm.model.tree.ArmModel.with_point_mass`)."""
        r = np.asarray(self.tool if point is None else point, dtype=float)
        joints = [*self.joints[:-1], shifted_body(self.joints[-1], mass, r)]
        return DHArm.from_joints(f"{self.name}+{mass:g}kg", joints, self.gravity_vector,
                                 self.tool, self.description, self.source)  # fmt: skip

    # ------------------------------------------------------------- dynamics
    def tree(self) -> ArmModel:
        """This table as a plain tree, exactly (:func:`from_dh`)."""
        return from_dh(self)

    def _state(self, q: ArrayLike) -> tuple[Array, bool]:
        q = np.ascontiguousarray(q, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.n:
            raise ValueError(f"expected q of shape ({self.n},) or (B, {self.n}), got {q.shape}")
        return q, q.ndim == 2

    def _states(self, q: ArrayLike, dq: ArrayLike) -> tuple[Array, Array, bool]:
        """``q`` and ``dq`` of one shape (the kernels index ``dq`` like ``q``, unchecked)."""
        q, batch = self._state(q)
        dq, _ = self._state(dq)
        if dq.shape != q.shape:
            raise ValueError(f"q and dq shapes differ: {q.shape} vs {dq.shape}")
        return q, dq, batch

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia M(q), armature included: (n, n) or (B, n, n)."""
        q, batch = self._state(q)
        args = (self.dh, self.masses, self.coms, self.inertias, self.armatures)
        if batch:
            out = np.empty((q.shape[0], self.n, self.n))
            K.mass_matrix_batch(*args, q, out)
        else:
            out = np.empty((self.n, self.n))
            K.mass_matrix(*args, q, out)
        return out

    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Coriolis matrix C(q, dq) in Christoffel form: (n, n) or (B, n, n)."""
        q, dq, batch = self._states(q, dq)
        args = (self.dh, self.masses, self.coms, self.inertias)
        if batch:
            out = np.empty((q.shape[0], self.n, self.n))
            K.coriolis_matrix_batch(*args, q, dq, out)
        else:
            out = np.empty((self.n, self.n))
            K.coriolis_matrix(*args, q, dq, out)
        return out

    def gravity(self, q: ArrayLike) -> Array:
        """Gravity torques G(q): (n,) or (B, n)."""
        q, batch = self._state(q)
        out = np.empty(q.shape)
        fn = K.gravity_batch if batch else K.gravity
        fn(self.dh, self.masses, self.coms, self.gvec, q, out)
        return out

    def bias_forces(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """``C(q, dq) dq + G(q)`` by an O(n²) recursion: (n,) or (B, n)."""
        q, dq, batch = self._states(q, dq)
        out = np.empty(q.shape)
        fn = K.bias_forces_batch if batch else K.bias_forces
        fn(self.dh, self.masses, self.coms, self.inertias, self.gvec, q, dq, out)
        return out

    # ------------------------------------------------------------- kinematics
    def tool_position(self, q: ArrayLike) -> Array:
        """Tool point in the base frame: (3,) or (B, 3)."""
        q, batch = self._state(q)
        if batch:
            out = np.empty((q.shape[0], 3))
            K.tool_position_batch(self.dh, self.tool_point, q, out)
        else:
            out = np.empty(3)
            K.tool_position(self.dh, self.tool_point, q, out)
        return out

    def link_points(self, q: ArrayLike) -> Array:
        """The arm's points, for drawing: the base origin, each DH frame's origin and the
        tool point, (n + 2, 3), or (B, n + 2, 3) for a batch of states (metres). Point k
        is drawn as a segment from point :attr:`link_parents` [k]; the same method of
        :class:`ftcarm.model.tree.ArmModel` gives the same shapes."""
        q, batch = self._state(q)
        qs = q if batch else q[None]
        n = self.n
        out = np.empty((qs.shape[0], n + 2, 3))
        R = np.empty((n + 1, 3, 3))
        o = np.empty((n + 1, 3))
        for k, qk in enumerate(qs):
            K.frames(self.dh, qk, R, o)
            out[k, : n + 1] = o
            out[k, n + 1] = o[n] + R[n] @ self.tool_point
        return out if batch else out[0]

    @property
    def link_parents(self) -> tuple[int, ...]:
        """For each of the n + 2 points of :meth:`link_points`, the point its segment is
        drawn from (-1: the base, drawn from nothing). A serial chain: (-1, 0, 1, ..., n)."""
        return (-1, *range(self.n + 1))

    def jacobian(self, q: ArrayLike) -> Array:
        """Linear Jacobian of the tool point, d(tool)/dq: (3, n) or (B, 3, n)."""
        return self.jacobian_and_derivative(q, np.zeros_like(np.asarray(q, dtype=float)))[1]

    def jacobian_and_derivative(self, q: ArrayLike, dq: ArrayLike) -> tuple[Array, Array, Array]:
        """Tool position, Jacobian J and its time derivative dJ/dt along dq."""
        q, dq, batch = self._states(q, dq)
        lead = (q.shape[0],) if batch else ()
        p = np.empty((*lead, 3))
        J = np.empty((*lead, 3, self.n))
        dJ = np.empty((*lead, 3, self.n))
        fn = K.tool_jacobian_batch if batch else K.tool_jacobian
        fn(self.dh, self.tool_point, q, dq, p, J, dJ)
        return p, J, dJ

    # ------------------------------------------------------------- inverse kinematics
    @property
    def pitch_row(self) -> Array:
        """Row a with tool pitch = a·(q + offset): the planar joints 2..n (yaw-planar arms)."""
        row = np.ones(self.n)
        row[0] = 0.0
        return row

    def pitch(self, q: ArrayLike) -> Array:
        """Tool pitch: the sum of the planar joint angles, offsets included."""
        q = np.asarray(q, dtype=float)
        return (q + self.dh[:, 3]) @ self.pitch_row

    def yaw_planar(self) -> bool:
        """Whether the table has the paper arm's structure: 4 joints, yaw + planar 3R, tool
        on x (:meth:`inverse_kinematics` has a closed form)."""
        js = self.joints
        return (
            self.n == 4
            and abs(js[0].a) < 1e-12
            and abs(js[0].alpha - math.pi / 2) < 1e-12
            and all(abs(j.alpha) < 1e-12 and abs(j.d) < 1e-12 for j in js[1:])
            and abs(self.tool[1]) < 1e-12
            and abs(self.tool[2]) < 1e-12
        )

    def require_yaw_planar(self) -> None:
        if not self.yaw_planar():
            raise ConfigError(
                self.source,
                "joints",
                "inverse kinematics is implemented for 4-joint yaw + planar 3R arms "
                "(joint 1: a = 0, alpha = pi/2; joints 2-4: alpha = 0, d = 0; tool on x)",
            )

    def inverse_kinematics(self, p: ArrayLike, pitch: float = 0.0) -> Array:
        """Joint angles that put the tool at ``p`` (3,) or (B, 3) with the given tool pitch.

        Closed form for yaw + planar 3R arms, elbow-up branch (the elbow above
        the shoulder-wrist line). Raises ``ValueError`` naming the first
        unreachable point.
        """
        self.require_yaw_planar()
        p = np.asarray(p, dtype=float)
        single = p.ndim == 1
        P = np.atleast_2d(p)
        if P.shape[-1] != 3:
            raise ValueError(f"expected points of shape (3,) or (B, 3), got {p.shape}")
        d1 = self.joints[0].d
        a2, a3 = self.joints[1].a, self.joints[2].a
        a4 = self.joints[3].a + self.tool[0]
        x, y, z = P[:, 0], P[:, 1], P[:, 2]
        r = np.hypot(x, y)
        th1 = np.arctan2(y, x)
        rw = r - a4 * math.cos(pitch)
        zw = z - d1 - a4 * math.sin(pitch)
        cos3 = (rw**2 + zw**2 - a2**2 - a3**2) / (2.0 * a2 * a3)
        bad = (np.abs(cos3) > 1.0) | (r < 1e-9) | ~np.isfinite(cos3)
        if bad.any():
            i = int(np.argmax(bad))
            why = "on the yaw axis" if r[i] < 1e-9 else "out of reach"
            raise ValueError(
                f"point {P[i].tolist()} with pitch {pitch:g} rad is {why} of arm "
                f"{self.name!r} (wrist at distance {math.hypot(rw[i], zw[i]):.4g} m from "
                f"the shoulder; the wrist reaches [{abs(a2 - a3):.4g}, {a2 + a3:.4g}] m)"
            )
        th3 = -np.arccos(cos3)  # elbow up
        th2 = np.arctan2(zw, rw) - np.arctan2(a3 * np.sin(th3), a2 + a3 * np.cos(th3))
        th4 = pitch - th2 - th3
        q = np.stack([th1, th2, th3, th4], axis=-1) - self.dh[:, 3]
        return q[0] if single else q

    # ------------------------------------------------------------- construction
    @classmethod
    def from_joints(
        cls,
        name: str,
        joints: list[Joint],
        gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
        tool: tuple[float, float, float] = (0.0, 0.0, 0.0),
        description: str = "",
        source: str = "<memory>",
    ) -> DHArm:
        arm = cls(name, description, tuple(joints), tuple(gravity), tuple(tool), source)
        _validate_physics(arm)
        return arm

    def to_toml(self) -> str:
        """The arm as TOML, in the format :func:`load_dh_arm` reads."""

        def num(x: float) -> str:  # exact; float() so that a numpy scalar is a TOML float
            return repr(float(x))

        def vec(v) -> str:
            return "[" + ", ".join(num(x) for x in v) + "]"

        lines = [
            f"name = {toml_string(self.name)}",
            f"description = {toml_string(self.description)}",
            f"gravity = {vec(self.gravity_vector)}",
            f"tool = {vec(self.tool)}",
        ]
        for j in self.joints:
            lines += [
                "",
                "[[joints]]",
                f"name = {toml_string(j.name)}",
                f"a = {num(j.a)}",
                f"alpha = {num(j.alpha)}",
                f"d = {num(j.d)}",
                f"offset = {num(j.offset)}",
                f"armature = {num(j.armature)}",
                f"mass = {num(j.mass)}",
                f"com = {vec(j.com)}",
                f"inertia = {vec(j.inertia)}",
            ]
        return "\n".join(lines) + "\n"


def _validate_physics(arm: DHArm) -> None:
    """Checks that catch silently wrong dynamics: masses, inertias, armature."""
    for i, j in enumerate(arm.joints):
        key = f"joints[{i + 1}]"
        for name in ("a", "alpha", "d", "offset", "armature", "mass", "com", "inertia"):
            if not np.all(np.isfinite(getattr(j, name))):  # a scaled arm can overflow
                raise ConfigError(arm.source, f"{key}.{name}", "must be finite")
        if not j.mass > 0:
            raise ConfigError(arm.source, f"{key}.mass", f"must be > 0, got {j.mass!r}")
        if j.armature < 0:
            raise ConfigError(arm.source, f"{key}.armature", f"must be >= 0, got {j.armature!r}")
        with np.errstate(over="ignore", invalid="ignore"):  # moments near the float limit
            eig = np.linalg.eigvalsh(j.inertia_matrix())
            if not eig[0] > 0:
                raise ConfigError(
                    arm.source,
                    f"{key}.inertia",
                    f"not positive definite (principal moments {principal_moments(eig)}); "
                    f"order is {_INERTIA_KEYS}",
                )
            # A rigid body's principal moments obey the triangle inequality.
            if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
                raise ConfigError(
                    arm.source,
                    f"{key}.inertia",
                    f"principal moments {principal_moments(eig)} break the triangle "
                    "inequality (I1 + I2 >= I3): no rigid body has them",
                )
    if not np.all(np.isfinite(arm.gvec)):
        raise ConfigError(arm.source, "gravity", "must be finite")
    if not np.all(np.isfinite(arm.tool_point)):
        raise ConfigError(arm.source, "tool", "must be finite")


def dh_arm(
    name: str,
    joints: list[Joint],
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
    tool: tuple[float, float, float] = (0.0, 0.0, 0.0),
    description: str = "",
    source: str = "<memory>",
) -> ArmModel:
    """The arm of DH rows ``joints`` (base to tip), validated, as the one model: what a DH
    file with these values reads as (``gravity`` in m/s², ``tool`` in the last DH frame)."""
    return model_of(DHArm.from_joints(name, joints, gravity, tool, description, source))


def _rz(angle: float) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _dh_body(a: float, alpha: float, d: float) -> tuple[Array, Array]:
    """``Tz(d) Tx(a) Rx(alpha)``: DH link frame i in joint frame i (rotation, translation)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]]), np.array([a, 0.0, d])


def from_dh(arm: DHArm | ArmModel) -> ArmModel:
    """The DH table ``arm`` (or the one a model was read from) as a plain tree, exactly
    (same M, C, G to rounding), computing with the tree's kernels: the tree part of what
    :func:`load_dh_arm` returns.

    DH row i: ``T_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, link i's
    inertial in DH frame i. Joint frame i is DH frame i-1 turned by
    ``Rz(offset_i)``, so joint i's placement in joint frame i-1 is
    ``B_{i-1} Rz(offset_i)`` with ``B_k = Tz(d_k) Tx(a_k) Rx(alpha_k)`` (and
    ``Rz(offset_0)`` for the first), its axis z; link i's COM and inertia move
    to joint frame i by the constant ``B_i``, and so does the tool point
    (``B_{n-1}``).
    """
    if isinstance(arm, ArmModel):
        if arm.dh is None:
            raise ValueError(f"arm {arm.name!r} was not read from a DH table")
        arm = arm.dh
    joints = []
    prev_R, prev_p = np.eye(3), np.zeros(3)
    for i, j in enumerate(arm.joints):
        R = prev_R @ _rz(j.offset)
        B_R, B_p = _dh_body(j.a, j.alpha, j.d)
        com = B_R @ np.array(j.com) + B_p
        inertia = B_R @ j.inertia_matrix() @ B_R.T
        joints.append(
            TreeJoint(
                name=j.name,
                parent=i - 1,
                rotation=tuple3x3(R),
                translation=tuple(float(x) for x in prev_p),
                axis=(0.0, 0.0, 1.0),
                mass=j.mass,
                com=tuple(float(x) for x in com),
                inertia=tuple(float(x) for x in inertia6(inertia)),
                armature=j.armature,
            )
        )
        prev_R, prev_p = B_R, B_p
    tool = prev_R @ arm.tool_point + prev_p
    return ArmModel(
        name=arm.name,
        joints=tuple(joints),
        gravity_vector=tuple(float(g) for g in arm.gvec),
        tool_frame=len(joints) - 1,
        tool_point=tuple(float(x) for x in tool),
        description=arm.description,
        source=arm.source,
    )


def model_of(table: DHArm) -> ArmModel:
    """The model read from DH ``table``: its tree (:func:`from_dh`, exact), the
    table kept, and the paper's defaults for a scenario (the task-space line of eq. 29, the
    paper's gains rather than the default-gain rule)."""
    return dataclasses.replace(from_dh(table), default_reference="cosine_line",
                               derive_gains=False, dh=table)  # fmt: skip


def load_dh_arm(name_or_path: str | Path = "paper") -> ArmModel:
    """The arm of a DH file by built-in name (``"paper"``) or path (every kind of arm:
    :func:`ftcarm.load_arm`)."""
    source, text = resolve(name_or_path, "arms")
    return arm_from_dict(parse(source, text), source)


def arm_from_dict(data: dict, source: str) -> ArmModel:
    """The arm of a parsed DH file."""
    expect_kind(source, data, "arm")
    top = Reader(source, data)
    name = top.string("name")
    description = top.string("description", "")
    gravity = top.vector("gravity", 3, [0.0, 0.0, -9.81])
    tool = top.vector("tool", 3, [0.0, 0.0, 0.0])
    joints = []
    for jr in top.table_list("joints"):
        joints.append(
            Joint(
                name=jr.string("name", f"joint{len(joints) + 1}"),
                a=jr.number("a"),
                alpha=jr.number("alpha"),
                d=jr.number("d"),
                offset=jr.number("offset", 0.0),
                armature=jr.number("armature", 0.0, min=0.0),
                mass=jr.number("mass", positive=True),
                com=tuple(jr.vector("com", 3)),
                inertia=tuple(jr.vector("inertia", 6)),
            )
        )
        jr.done()
    top.done()
    if not joints:
        raise ConfigError(source, "joints", "an arm needs at least one joint")
    return dh_arm(name, joints, tuple(gravity), tuple(tool), description, source)
