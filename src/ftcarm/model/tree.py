"""An arm as a kinematic tree of revolute joints, Pinocchio style.

An :class:`ArmModel` is a frozen description: per joint its parent (-1 for the
base), the placement of its frame in the parent joint's frame at q = 0, its
rotation axis, the inertial of the body it moves, armature, limits, damping and
friction; plus the gravity vector and a tool point. Algorithms take the model
and a state and change nothing::

    model = ftcarm.load_arm("ur5")  # any arm: built-in name, DH or tree TOML, URDF
    M = model.mass_matrix(q)            # (n, n) or (B, n, n)
    C = model.coriolis_matrix(q, dq)    # Christoffel form
    G = model.gravity(q)                # G(q), the gravity torques
    b = model.bias_forces(q, dq)        # C(q, dq) dq + G(q)
    tau = model.ns_torque(q, dq, v, a)  # M a + C(q, dq) v + G (Niemeyer–Slotine)

Conventions (as Pinocchio's): joint i's frame sits at ``(R_i, p_i)`` in its
parent's frame at q = 0 (``x_parent = R_i x_i + p_i``) and turns by
``Rot(axis_i, q_i)`` about its own origin, so at q its pose in the parent's
frame is ``(R_i Rot(axis_i, q_i), p_i)``. The body joint i moves has its
centre of mass and its inertia (about the centre of mass) in joint frame i.
The kernels are :mod:`ftcarm.dynamics.rnea` (dynamics) and :mod:`ftcarm.dynamics.spatial`
(kinematics); :meth:`ArmModel.arrays` packs a model for them. SI units, radians.

File formats: the tree TOML format (``format = "tree"``, see
``docs/arm-tree.md``; :meth:`ArmModel.to_toml` writes it), the DH format of
:mod:`ftcarm.model.dh` (read into a model whose ``dh`` is its table) and URDF
(:func:`ftcarm.model.urdf.from_urdf`); :func:`ftcarm.model.loader.load_arm` reads any of them
into this one model class.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftcarm.dynamics import rnea as K
from ftcarm.dynamics import spatial as S
from ftcarm.errors import ConfigError
from ftcarm.model.toml import toml_string

if TYPE_CHECKING:
    from ftcarm.model.dh import DHArm

Array = NDArray[np.float64]

LIMIT_KEYS = ("lower", "upper", "velocity", "effort", "damping", "friction")
"""The keys of :meth:`ArmModel.limits`."""

_INERTIA_KEYS = "[ixx, iyy, izz, ixy, ixz, iyz]"
JOINT_LIMITS = LIMIT_KEYS[:4]  # lower, upper, velocity, effort: a joint's <limit> in a URDF


@dataclass(frozen=True)
class TreeJoint:
    """One revolute joint and the body it moves.

    ``rotation`` (row-major 3×3) and ``translation`` place the joint frame in
    its parent joint's frame at q = 0; ``axis`` is a unit vector in the joint
    frame; ``com`` and ``inertia`` ([ixx, iyy, izz, ixy, ixz, iyz], about the
    centre of mass) are in the joint frame. Limits are ``inf`` where not given.
    ``link`` names the source's link (URDF), for messages.
    """

    name: str
    parent: int
    rotation: tuple[tuple[float, float, float], ...]
    translation: tuple[float, float, float]
    axis: tuple[float, float, float]
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]
    armature: float = 0.0
    damping: float = 0.0
    friction: float = 0.0
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf
    link: str = ""

    def inertia_matrix(self) -> Array:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


class TreeArrays(NamedTuple):
    """The packed model the kernels of :mod:`ftcarm.dynamics.rnea` take (read-only arrays)."""

    parents: NDArray[np.int64]  # (n,)
    R: Array  # (n, 3, 3)
    p: Array  # (n, 3)
    axes: Array  # (n, 3)
    mass: Array  # (n,)
    com: Array  # (n, 3)
    inertia: Array  # (n, 3, 3)
    armature: Array  # (n,)
    gravity: Array  # (3,)
    tool_frame: int
    tool_point: Array  # (3,)


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A validated kinematic tree of revolute joints (checked when built: no invalid one exists).

    ``gravity_vector`` is the gravitational acceleration in the base frame (m/s²; the tree
    TOML key ``gravity``). ``tool_frame`` is the index of the joint whose frame carries
    the tool point ``tool_point`` (default: the last joint).

    What a scenario on the arm defaults to is the model's too: ``default_reference`` (the
    reference kind, ``"joint_sine"``; the DH reader sets ``"cosine_line"``, the paper's
    eq. 29) and ``derive_gains`` (whether controller gains left out of a scenario come from
    the default-gain rule, :mod:`ftcarm.components.controllers.rules`; the DH reader sets False: the
    paper's Table 1 gains). ``dh`` is the DH table a model was read from
    (:mod:`ftcarm.model.dh`; None for every other source): the model computes with it where it
    has one (its closed-form inverse kinematics, its files), so that nothing outside the
    model asks how an arm was described.
    """

    name: str
    joints: tuple[TreeJoint, ...]
    gravity_vector: tuple[float, float, float] = (0.0, 0.0, -9.81)
    tool_frame: int = -1
    tool_point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    description: str = ""
    source: str = "<memory>"
    default_reference: str = "joint_sine"
    derive_gains: bool = True
    dh: DHArm | None = field(default=None, repr=False)
    _arrays: TreeArrays = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        if self.tool_frame == -1 and self.joints:
            object.__setattr__(self, "tool_frame", len(self.joints) - 1)
        _validate(self)
        js = self.joints
        arrays = TreeArrays(
            parents=np.array([j.parent for j in js], dtype=np.int64),
            R=np.array([j.rotation for j in js], dtype=float),
            p=np.array([j.translation for j in js], dtype=float),
            axes=np.array([j.axis for j in js], dtype=float),
            mass=np.array([j.mass for j in js], dtype=float),
            com=np.array([j.com for j in js], dtype=float),
            inertia=np.array([j.inertia_matrix() for j in js], dtype=float),
            armature=np.array([j.armature for j in js], dtype=float),
            gravity=np.array(self.gravity_vector, dtype=float),
            tool_frame=int(self.tool_frame),
            tool_point=np.array(self.tool_point, dtype=float),
        )
        for value in arrays:
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        object.__setattr__(self, "_arrays", arrays)

    # ------------------------------------------------------------- facts
    @property
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""
        return len(self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def total_mass(self) -> float:
        return float(sum(j.mass for j in self.joints))

    def arrays(self) -> TreeArrays:
        """Packed arrays for :mod:`ftcarm.dynamics.rnea` (``parents`` int64, R, p, axes,
        inertials...)."""
        return self._arrays

    def limits(self) -> dict[str, Array]:
        """``lower``, ``upper``, ``velocity``, ``effort``, ``damping``, ``friction``: (n,) each."""
        return {k: np.array([getattr(j, k) for j in self.joints], dtype=float) for k in LIMIT_KEYS}

    def scaled(self, scale: float) -> ArmModel:
        """This arm with every body's mass and inertia times ``scale`` (geometry, centres of
        mass, armatures unchanged), named ``NAME*SCALE``: a plant of ``mass_scale``. An
        invalid result (a scale <= 0, NaN, an overflow) is a ``ConfigError`` naming the
        joint and the field (``joints[1].mass``), for the caller to name its own key."""
        if self.dh is not None:
            return self._from_table(self.dh.scaled(scale))
        joints = tuple(
            dataclasses.replace(j, mass=j.mass * scale, inertia=tuple(x * scale for x in j.inertia))
            for j in self.joints
        )
        return dataclasses.replace(self, name=f"{self.name}*{scale:g}", joints=joints)

    def with_point_mass(self, mass: float, point: ArrayLike | None = None) -> ArmModel:
        """This arm with a point mass ``mass`` (kg) at ``point`` in the tool's frame (default:
        the tool point), its tool body's mass, centre of mass and inertia changed (the
        parallel-axis theorem), named ``NAME+MASSkg``: the plant of a payload fault."""
        if self.dh is not None:
            return self._from_table(self.dh.with_point_mass(mass, point))
        k = self.tool_frame
        r = np.asarray(self.tool_point if point is None else point, dtype=float)
        joints = list(self.joints)
        joints[k] = shifted_body(joints[k], mass, r)
        return dataclasses.replace(self, name=f"{self.name}+{mass:g}kg", joints=tuple(joints))

    def _from_table(self, table: DHArm) -> ArmModel:
        """A model read from the DH ``table`` as this one was (its defaults kept)."""
        return dataclasses.replace(table.tree(), default_reference=self.default_reference,
                                   derive_gains=self.derive_gains, dh=table)  # fmt: skip

    def kernel_arrays(self) -> tuple[Array, ...]:
        """The arm as one row of the compiled loop's arm arrays (:mod:`ftcarm.model.kernel_data`): a
        model read from DH its DH table's ``(dh, mass, com, inertia, armature, gvec)``
        (``ArmArrays``; the kernels generated for DH serve it), every other its tree's
        ``(parents, R, p, axes, mass, com, inertia, armature, gravity)`` (``TreeArmArrays``)."""
        if self.dh is not None:
            d = self.dh
            return (d.dh, d.masses, d.coms, d.inertias, d.armatures, d.gvec)
        a = self._arrays
        return (a.parents, a.R, a.p, a.axes, a.mass, a.com, a.inertia, a.armature, a.gravity)

    def is_chain(self) -> bool:
        """True when every joint's parent is the joint before it (a serial arm)."""
        return all(j.parent == i - 1 for i, j in enumerate(self.joints))

    # ------------------------------------------------------------- dynamics
    def _state(self, x: ArrayLike, what: str = "q") -> tuple[Array, bool]:
        x = np.ascontiguousarray(x, dtype=float)
        if x.ndim not in (1, 2) or x.shape[-1] != self.n:
            raise ValueError(
                f"expected {what} of shape ({self.n},) or (B, {self.n}), got {x.shape}"
            )
        return x, x.ndim == 2

    def _states(self, q: ArrayLike, *rest: tuple[str, ArrayLike]) -> tuple[Any, ...]:
        q, batch = self._state(q)
        out = [q]
        for what, x in rest:
            x, _ = self._state(x, what)
            if x.shape != q.shape:
                raise ValueError(f"q and {what} shapes differ: {q.shape} vs {x.shape}")
            out.append(x)
        return (*out, batch)

    def _lead(self, q: Array, batch: bool) -> tuple[int, ...]:
        return (q.shape[0],) if batch else ()

    def _body(self) -> tuple[Array, ...]:
        a = self._arrays
        return a.parents, a.R, a.p, a.axes, a.mass, a.com, a.inertia

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia M(q) by CRBA, armature included: (n, n) or (B, n, n)."""
        if self.dh is not None:
            return self.dh.mass_matrix(q)
        q, batch = self._state(q)
        out = np.empty((*self._lead(q, batch), self.n, self.n))
        fn = K.mass_matrix_batch if batch else K.mass_matrix
        fn(*self._body(), self._arrays.armature, q, out)
        return out

    def bias_forces(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """``C(q, dq) dq + G(q)`` by RNEA: (n,) or (B, n)."""
        if self.dh is not None:
            return self.dh.bias_forces(q, dq)
        q, dq, batch = self._states(q, ("dq", dq))
        out = np.empty(q.shape)
        fn = K.bias_forces_batch if batch else K.bias_forces
        fn(*self._body(), self._arrays.gravity, q, dq, out)
        return out

    def gravity(self, q: ArrayLike) -> Array:
        """Gravity torques G(q), the torques that hold the arm still: (n,) or (B, n)."""
        if self.dh is not None:
            return self.dh.gravity(q)
        q, batch = self._state(q)
        out = np.empty(q.shape)
        fn = K.gravity_batch if batch else K.gravity_torque
        fn(*self._body(), self._arrays.gravity, q, out)
        return out

    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Christoffel-consistent C(q, dq) (dM/dt - 2C skew): (n, n) or (B, n, n)."""
        if self.dh is not None:
            return self.dh.coriolis_matrix(q, dq)
        q, dq, batch = self._states(q, ("dq", dq))
        out = np.empty((*self._lead(q, batch), self.n, self.n))
        fn = K.coriolis_matrix_batch if batch else K.coriolis_matrix
        fn(*self._body(), q, dq, out)
        return out

    def ns_torque(self, q: ArrayLike, dq: ArrayLike, v: ArrayLike, a: ArrayLike) -> Array:
        """Niemeyer–Slotine ``M(q) a + C(q, dq) v + G(q)``, armature in M: (n,) or (B, n)."""
        q, dq, v, a, batch = self._states(q, ("dq", dq), ("v", v), ("a", a))
        out = np.empty(q.shape)
        fn = K.ns_torque_batch if batch else K.ns_torque
        fn(*self._body(), self._arrays.armature, self._arrays.gravity, q, dq, v, a, out)
        return out

    # ------------------------------------------------------------- kinematics
    def frames(self, q: ArrayLike) -> tuple[Array, Array]:
        """Every joint frame in the base frame at one state: rotations (n, 3, 3), origins (n, 3)."""
        q, batch = self._state(q)
        if batch:
            raise ValueError("frames takes one state, shape (n,)")
        oR, op = np.empty((self.n, 3, 3)), np.empty((self.n, 3))
        a = self._arrays
        S.forward_kinematics(a.parents, a.R, a.p, a.axes, q, oR, op)
        return oR, op

    def jacobian_and_derivative(self, q: ArrayLike, dq: ArrayLike) -> tuple[Array, Array, Array]:
        """Tool position (3,), its linear Jacobian J (3, n) and dJ/dt along dq (3, n)."""
        if self.dh is not None:
            return self.dh.jacobian_and_derivative(q, dq)
        q, dq, batch = self._states(q, ("dq", dq))
        lead = self._lead(q, batch)
        pos, J, dJ = (
            np.empty((*lead, 3)),
            np.empty((*lead, 3, self.n)),
            np.empty((*lead, 3, self.n)),
        )
        a = self._arrays
        fn = S.tool_jacobian_batch if batch else S.tool_jacobian
        fn(a.parents, a.R, a.p, a.axes, a.tool_frame, a.tool_point, q, dq, pos, J, dJ)
        return pos, J, dJ

    def tool_position(self, q: ArrayLike) -> Array:
        """Tool point in the base frame: (3,) or (B, 3)."""
        if self.dh is not None:
            return self.dh.tool_position(q)
        q = np.asarray(q, dtype=float)
        return self.jacobian_and_derivative(q, np.zeros_like(q))[0]

    def jacobian(self, q: ArrayLike) -> Array:
        """Linear Jacobian of the tool point: (3, n) or (B, 3, n)."""
        if self.dh is not None:
            return self.dh.jacobian(q)
        q = np.asarray(q, dtype=float)
        return self.jacobian_and_derivative(q, np.zeros_like(q))[1]

    def link_points(self, q: ArrayLike) -> Array:
        """The arm's points, for drawing: the base origin, each joint frame's origin (in
        joint order) and the tool point, (n + 2, 3), or (B, n + 2, 3) for a batch of states
        (metres). A tree branches: point k is drawn as a segment from point
        :attr:`link_parents` [k], not from point k - 1. A model read from DH draws its DH
        frames' origins (its base, frames 1..n, then the tool)."""
        if self.dh is not None:
            return self.dh.link_points(q)
        q, batch = self._state(q)
        qs = q if batch else q[None]
        a = self._arrays
        out = np.zeros((qs.shape[0], self.n + 2, 3))  # point 0: the base origin
        oR, op = np.empty((self.n, 3, 3)), np.empty((self.n, 3))
        for k, qk in enumerate(qs):
            S.forward_kinematics(a.parents, a.R, a.p, a.axes, qk, oR, op)
            out[k, 1:-1] = op
            out[k, -1] = op[a.tool_frame] + oR[a.tool_frame] @ a.tool_point
        return out if batch else out[0]

    @property
    def link_parents(self) -> tuple[int, ...]:
        """For each of the n + 2 points of :meth:`link_points`, the point its segment is
        drawn from: -1 for the base, the base (0) for a root joint, ``parent + 1`` for
        joint i's origin (point i + 1), the tool frame's point for the tool."""
        return (-1, *(j.parent + 1 for j in self.joints), self.tool_frame + 1)

    # ------------------------------------------------------------- inverse kinematics
    @property
    def closed_form_ik(self) -> bool:
        """Whether :meth:`inverse_kinematics` has a closed form here: an arm read from DH of
        the paper arm's structure (yaw + planar 3R, tool on x)."""
        return self.dh is not None and self.dh.yaw_planar()

    @property
    def pitch_row(self) -> Array:
        """Row a with tool pitch = a·(q + offset) (:attr:`closed_form_ik` arms): the planar
        joints 2..n."""
        self._require_closed_form()
        return self.dh.pitch_row  # type: ignore[union-attr]

    def pitch(self, q: ArrayLike) -> Array:
        """Tool pitch (:attr:`closed_form_ik` arms): the sum of the planar joint angles."""
        self._require_closed_form()
        return self.dh.pitch(q)  # type: ignore[union-attr]

    def inverse_kinematics(self, p: ArrayLike, pitch: float = 0.0) -> Array:
        """Joint angles that put the tool at ``p`` (3,) or (B, 3) with the given tool pitch:
        closed form, elbow-up branch, for :attr:`closed_form_ik` arms (a one-line
        ``ConfigError`` for any other); ``ValueError`` naming the first unreachable point.
        Any arm's task-space reference: :mod:`ftcarm.components.reference` (resolved rates)."""
        self._require_closed_form()
        return self.dh.inverse_kinematics(p, pitch)  # type: ignore[union-attr]

    def _require_closed_form(self) -> None:
        if self.dh is None:
            raise ConfigError(self.source, "joints", "closed-form inverse kinematics is "
                              "implemented for DH arms (yaw + planar 3R) only")  # fmt: skip
        self.dh.require_yaw_planar()

    # ------------------------------------------------------------- files
    def to_toml(self) -> str:
        """The model as TOML (exact floats) in the format it was read from: a DH table's
        (:mod:`ftcarm.model.dh`), else the tree format; :func:`ftcarm.model.loader.model_from_dict`
        reads either."""
        if self.dh is not None:
            return self.dh.to_toml()

        def num(x: float) -> str:
            return repr(float(x))

        def vec(v: Any) -> str:
            return "[" + ", ".join(num(x) for x in np.ravel(v)) + "]"

        lines = [
            'format = "tree"',
            f"name = {toml_string(self.name)}",
            f"description = {toml_string(self.description)}",
            f"gravity = {vec(self.gravity_vector)}",
            f"tool_frame = {toml_string(self.joints[self.tool_frame].name)}",
            f"tool = {vec(self.tool_point)}",
        ]
        for j in self.joints:
            lines += ["", "[[joints]]", f"name = {toml_string(j.name)}"]
            if j.link:
                lines.append(f"link = {toml_string(j.link)}")
            if j.parent >= 0:
                lines.append(f"parent = {toml_string(self.joints[j.parent].name)}")
            lines += [
                f"rotation = {vec(j.rotation)}",
                f"translation = {vec(j.translation)}",
                f"axis = {vec(j.axis)}",
                f"mass = {num(j.mass)}",
                f"com = {vec(j.com)}",
                f"inertia = {vec(j.inertia)}",
            ]
            for key in ("armature", "damping", "friction"):
                if getattr(j, key) != 0.0:
                    lines.append(f"{key} = {num(getattr(j, key))}")
            for key in JOINT_LIMITS:
                if math.isfinite(getattr(j, key)):
                    lines.append(f"{key} = {num(getattr(j, key))}")
        return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- validation


def _validate(model: ArmModel) -> None:
    """Checks that catch silently wrong dynamics, each a one-line ConfigError."""
    src = model.source
    if not model.joints:
        raise ConfigError(src, "joints", "an arm needs at least one joint")
    seen: dict[str, int] = {}
    for i, j in enumerate(model.joints):
        key = f"joints[{i + 1}]"
        who = f"joint {j.name!r}"
        if not j.name:
            raise ConfigError(src, f"{key}.name", "must not be empty")
        if j.name in seen:
            raise ConfigError(
                src, f"{key}.name", f"{who} appears twice (also joints[{seen[j.name] + 1}])"
            )
        seen[j.name] = i
        if not -1 <= j.parent < i:
            raise ConfigError(
                src,
                f"{key}.parent",
                f"{who}: parent index {j.parent} is not a joint before it (-1 = base): "
                "joints must come parents first",
            )
        check_joint(src, j, lambda name, key=key: f"{key}.{name}", who)
    if not 0 <= model.tool_frame < len(model.joints):
        raise ConfigError(src, "tool_frame", f"no joint {model.tool_frame}")
    for key, name in (("gravity", "gravity_vector"), ("tool_point", "tool_point")):
        value = np.asarray(getattr(model, name), dtype=float)
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise ConfigError(src, key, "must be 3 finite numbers")


JointKey = Callable[[str], str]
"""A :class:`TreeJoint` field's name -> the key an error about it names."""


def check_joint(source: str, j: TreeJoint, key: JointKey, who: str = "") -> None:
    """The checks of one joint's own values (not of its place in the tree), each a one-line
    ConfigError under ``key(field)``, its message after ``who``: a tree arm names
    ``joints[2].mass`` and the joint, a URDF the element (``joint 'elbow' <limit velocity>``,
    :mod:`ftcarm.model.urdf`)."""
    pre = f"{who}: " if who else ""

    def fail(name: str, message: str) -> ConfigError:
        return ConfigError(source, key(name), pre + message)

    for name in ("rotation", "translation", "axis", "mass", "com", "inertia"):
        value = np.asarray(getattr(j, name), dtype=float)
        expect = {"rotation": (3, 3), "inertia": (6,), "mass": ()}.get(name, (3,))
        if value.shape != expect:
            raise fail(name, f"expected shape {expect}")
        if not np.all(np.isfinite(value)):
            raise fail(name, "must be finite")
    rot = np.array(j.rotation, dtype=float)
    if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-9 or np.linalg.det(rot) < 0:
        raise fail("rotation", "not a rotation matrix")
    if abs(np.linalg.norm(j.axis) - 1.0) > 1e-9:
        raise fail("axis", f"must be a unit vector, got {list(j.axis)}")
    if not j.mass > 0:
        raise fail("mass", f"must be > 0, got {j.mass!r}")
    check_inertia(source, key("inertia"), j.inertia_matrix(), who)
    for name in ("armature", "damping", "friction"):
        value = getattr(j, name)
        if not (math.isfinite(value) and value >= 0):
            raise fail(name, f"must be >= 0, got {value!r}")
    if math.isnan(j.lower) or math.isnan(j.upper) or not j.lower <= j.upper:
        raise fail("lower", f"lower limit {j.lower!r} above upper {j.upper!r}")
    for name in ("velocity", "effort"):
        if not getattr(j, name) > 0:
            raise fail(name, f"must be > 0, got {getattr(j, name)!r}")


def principal_moments(eig: Array) -> list[float]:
    """Principal moments for a message: rounded to 1e-12 (noise shows as 0), huge ones kept."""
    with np.errstate(over="ignore", invalid="ignore"):
        rounded = np.round(eig, 12)
    return np.where(np.isfinite(rounded), rounded, eig).tolist()


def shifted_body(joint: Any, m_p: float, r: Array) -> Any:
    """``joint`` (a :class:`TreeJoint` or a DH row: any frozen dataclass with ``mass``,
    ``com``, ``inertia`` and ``inertia_matrix()``) with a point mass ``m_p`` at ``r`` on
    its body: mass, centre of mass and inertia about the new centre, in the body's frame
    (the parallel-axis theorem)."""
    mass, com = joint.mass, np.asarray(joint.com, dtype=float)
    m = mass + m_p
    c = (mass * com + m_p * r) / m

    def about(d: Array) -> Array:
        return float(d @ d) * np.eye(3) - np.outer(d, d)

    inertia = joint.inertia_matrix() + mass * about(com - c) + m_p * about(r - c)
    return dataclasses.replace(joint, mass=float(m), com=tuple(float(x) for x in c),
                               inertia=tuple(float(x) for x in inertia6(inertia)))  # fmt: skip


def check_inertia(source: str, key: str, inertia: Array, who: str = "") -> None:
    """Positive definite, and principal moments that obey the triangle inequality."""
    pre = f"{who}: " if who else ""
    with np.errstate(over="ignore", invalid="ignore"):
        eig = np.linalg.eigvalsh(inertia)
    moments = principal_moments(eig)
    if not eig[0] > 0:
        raise ConfigError(
            source,
            key,
            f"{pre}inertia not positive definite (principal moments {moments}); "
            f"order is {_INERTIA_KEYS}",
        )
    with np.errstate(over="ignore", invalid="ignore"):  # moments near the float limit
        broken = eig[0] + eig[1] < eig[2] * (1 - 1e-9)
    if broken:
        raise ConfigError(
            source,
            key,
            f"{pre}principal moments {moments} break the triangle inequality "
            "(I1 + I2 >= I3): no rigid body has them",
        )


def tuple3x3(m: Array) -> tuple[tuple[float, float, float], ...]:
    return tuple(tuple(float(x) for x in row) for row in m)


def inertia6(m: Array) -> tuple[float, float, float, float, float, float]:
    """A symmetric 3x3 inertia as ``(ixx, iyy, izz, ixy, ixz, iyz)``, the files' order."""
    return (m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2])
