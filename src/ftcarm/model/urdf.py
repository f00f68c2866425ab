"""URDF import: a URDF file to an :class:`~ftcarm.model.tree.ArmModel`.

Parsing uses yourdfpy (``pip install "ftcarm[urdf]"``): it is maintained, pure
Python over lxml, returns the URDF as plain dataclasses, and parses without
resolving or loading any mesh (``load_meshes=False``, no scene graph), so a URDF
whose ``package://`` meshes are not installed loads. Pinocchio's own parser
(``pinocchio.buildModelFromUrdf``) is the test oracle, not the reader: it hides
the merging of fixed joints and the link-level checks we want to report in one
line, and it is a large binary dependency. Only :func:`from_urdf` needs
yourdfpy (without it: one ``ConfigError`` naming the file and the ``pip`` line);
the built-in arms ship in the tree TOML format as well, so
``builtin_arm_model`` needs no URDF parser.

Rules (``docs/arm-tree.md``):

- The base is ``base`` (a link name), default the URDF's root link; the model
  is the subtree below it, the base frame is the base link's frame.
- ``revolute`` and ``continuous`` joints become joints (continuous: no position
  limits). ``fixed`` joints merge their child link into the parent's body: mass,
  centre of mass and inertia combine (parallel-axis theorem). A joint named in
  ``lock`` (any type but floating/planar) is fixed at that position
  (radians or metres) and merged the same way.
- ``prismatic``, ``floating`` and ``planar`` joints that are not locked are
  refused, naming the joint; so is any other type.
- ``tip`` (a link name) picks the chain from the base to it: movable joints on
  that path are the model's joints; a movable joint off the path is an error
  unless locked (a silently dropped joint would give wrong dynamics); fixed
  subtrees off the path are merged. The tool point is the tip link's origin.
  Without ``tip`` every movable joint below the base is taken (a tree), and the
  tool point is the origin of the last joint's child link.
- A link without ``<inertial>`` is massless (the URDF specification's
  default). A link with mass must have a positive-definite inertia obeying the
  triangle inequality; a negative mass, or an inertia without mass, is an
  error; the body each joint moves (its child link and the links merged into
  it) must have mass > 0.
- The base link and the links welded to it (by fixed or locked joints ahead of
  the first moving joint) do not move: their inertials are not checked, and
  one that is invalid (a floating-base robot's placeholder) is named in the
  model's description instead of refusing the file.
- Limits (``<limit lower upper velocity effort>``) and ``<dynamics damping
  friction>`` are read; absent ones are unlimited / zero. The zeros some
  exporters write for "not given" (SolidWorks to URDF: ``velocity="0"``,
  ``effort="0"``, ``lower="0" upper="0"``) are read as no limit, and the
  description names the joints. Axes are normalised.
- A link with two parents, a cycle, several roots, an unknown link named by a
  joint, an unknown tip or base: one-line errors naming the file and element.
  Errors name what the file says (``joint 'elbow' <limit velocity>``,
  ``link 'upper_arm' <inertial> <mass>``); a bad ``base``, ``tip`` or ``lock``
  option is an :class:`OptionError`, which a scenario reports under its own
  ``arm.tip`` ... key. Where a joint must be locked, the message shows how, in a
  scenario's TOML (``arm = { file = "...", lock = { NAME = 0.0 } }``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm.errors import ConfigError
from ftcarm.model.catalog import BUILTIN_ARMS, builtin_description, builtin_urdf_spec
from ftcarm.model.toml import is_file, toml_key, toml_string
from ftcarm.model.tree import (
    ArmModel,
    JointKey,
    TreeJoint,
    check_inertia,
    check_joint,
    inertia6,
    tuple3x3,
)

Array = NDArray[np.float64]

_MOVABLE = ("revolute", "continuous")
_LOCKABLE = ("revolute", "continuous", "prismatic")
_KNOWN = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
INSTALL = 'pip install "ftcarm[urdf]"'


class OptionError(ConfigError):
    """A bad ``base``, ``tip`` or ``lock`` option of :func:`from_urdf` rather than a fault of
    the file: ``option`` is the option's name, ``entry`` the joint a ``lock`` entry names
    (empty for ``base`` and ``tip``), so that a scenario can name its own key
    (``arm.lock.NAME``); ``source`` is the URDF file."""

    def __init__(self, source: str | Path, option: str, entry: str, message: str) -> None:
        super().__init__(source, f"{option} {entry!r}" if entry else option, message)
        self.option = option
        self.entry = entry


def _load_robot(path: Path) -> Any:
    if not is_file(path):
        raise ConfigError(path, "", "no such file")
    try:
        import yourdfpy
        from lxml import etree
    except ImportError:
        raise ConfigError(path, "", f"reading a URDF file needs yourdfpy: {INSTALL}") from None
    try:  # yourdfpy falls back to a recovering parser (and logs); refuse bad XML first
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        raise ConfigError(path, "", f"not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise ConfigError(path, "", f"root element is <{root.tag}>, not <robot>")
    for tag in ("link", "joint"):
        for el in root.findall(tag):
            if not el.get("name"):
                raise ConfigError(path, f"<{tag}> at line {el.sourceline}", "has no name")
    for el in root.findall("joint"):
        for sub in ("parent", "child"):
            if el.find(sub) is None or not el.find(sub).get("link"):
                raise ConfigError(path, f"joint {el.get('name')!r}", f"has no <{sub} link=...>")
    _check_numbers(path, root)
    try:  # non-finite numbers reach our checks, which name the element, without warnings
        with np.errstate(all="ignore"):
            urdf = yourdfpy.URDF.load(
                str(path),
                build_scene_graph=False,
                build_collision_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
    except Exception as exc:  # yourdfpy raises ValueError, KeyError, ... on bad values
        raise ConfigError(path, "", f"cannot read URDF: {type(exc).__name__}: {exc}") from None
    return urdf.robot


# element -> its numeric attributes and how many numbers each holds (the URDF specification;
# yourdfpy converts every one of them, visual geometry included)
_NUMBERS = {
    "origin": {"xyz": 3, "rpy": 3},
    "axis": {"xyz": 3},
    "mass": {"value": 1},
    "inertia": {k: 1 for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")},
    "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
    "dynamics": {"damping": 1, "friction": 1},
    "mimic": {"multiplier": 1, "offset": 1},
    "safety_controller": {k: 1 for k in ("soft_lower_limit", "soft_upper_limit", "k_position",
                                         "k_velocity")},
    "calibration": {"rising": 1, "falling": 1},
    "box": {"size": 3},
    "cylinder": {"radius": 1, "length": 1},
    "sphere": {"radius": 1},
    "color": {"rgba": 4},
}  # fmt: skip


def _check_numbers(path: Path, root: Any) -> None:
    """Every numeric attribute of a joint or link (what yourdfpy converts) holds its count of
    numbers, else one line naming the element as the file has it (``joint 'elbow' <origin
    xyz>: expected 3 numbers, got '1 2'``) rather than the parser's own exception."""
    for owner in (*root.findall("joint"), *root.findall("link")):
        for el in owner.iter(*_NUMBERS):
            for attr, count in _NUMBERS[el.tag].items():
                text = el.get(attr)
                if text is None:
                    continue
                try:
                    ok = len([float(x) for x in text.split()]) == count
                except ValueError:
                    ok = False
                if not ok:
                    where = " ".join([f"{owner.tag} {owner.get('name')!r}",
                                      *(f"<{t}>" for t in _between(owner, el)),
                                      f"<{el.tag} {attr}>"])  # fmt: skip
                    want = "a number" if count == 1 else f"{count} numbers"
                    raise ConfigError(path, where, f"expected {want}, got {text!r}")


def _between(owner: Any, el: Any) -> list[str]:
    """The tags of the elements between ``owner`` and its descendant ``el``, outermost first."""
    tags = []
    node = el.getparent()
    while node is not None and node is not owner:
        tags.append(node.tag)
        node = node.getparent()
    return tags[::-1]


def _origin(T: Any) -> Array:
    return np.eye(4) if T is None else np.asarray(T, dtype=float)


def _rot(axis: Array, angle: float) -> Array:
    x, y, z = axis
    c, s, u = math.cos(angle), math.sin(angle), 1.0 - math.cos(angle)
    return np.array(
        [
            [c + u * x * x, u * x * y - s * z, u * x * z + s * y],
            [u * x * y + s * z, c + u * y * y, u * y * z - s * x],
            [u * x * z - s * y, u * y * z + s * x, c + u * z * z],
        ]
    )


def _unit_axis(source: str, joint: Any) -> Array:
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    ok = axis.shape == (3,) and np.all(np.isfinite(axis)) and np.abs(axis).max() > 0
    if not ok:
        raise ConfigError(source, f"joint {joint.name!r} <axis>", f"bad axis {axis.tolist()}")
    axis = axis / np.abs(axis).max()  # no overflow in the norm of a huge axis
    return axis / np.linalg.norm(axis)


def _float(source: str, where: str, value: Any, default: float) -> float:
    if value is None:
        return default
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(source, where, f"expected a number, got {value!r}") from None
    if math.isnan(out):
        raise ConfigError(source, where, "is NaN")
    return out


def _link_inertial(source: str, link: Any) -> tuple[float, Array, Array]:
    """``(mass, com, inertia about the com)`` in the link frame; zero without <inertial>."""
    where = f"link {link.name!r} <inertial>"
    ine = link.inertial
    if ine is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    mass = _float(source, f"{where} <mass>", ine.mass, 0.0)
    try:
        inertia = np.asarray(ine.inertia if ine.inertia is not None else np.zeros((3, 3)), float)
    except (TypeError, ValueError):
        raise ConfigError(source, f"{where} <inertia>", "expected numbers") from None
    T = _origin(ine.origin)
    if not (np.all(np.isfinite(inertia)) and np.all(np.isfinite(T)) and math.isfinite(mass)):
        raise ConfigError(source, where, "must be finite")
    if mass < 0:
        raise ConfigError(source, f"{where} <mass>", f"must be >= 0, got {mass!r}")
    if mass == 0:
        if np.any(inertia != 0):
            raise ConfigError(source, f"{where} <inertia>", "nonzero inertia with zero mass")
        return 0.0, np.zeros(3), np.zeros((3, 3))
    check_inertia(source, f"{where} <inertia>", inertia)
    R = T[:3, :3]
    return mass, T[:3, 3].copy(), R @ inertia @ R.T


def _lock_advice(path: Path, joint: str, options: dict[str, Any]) -> str:
    """How to lock ``joint`` as well, in a scenario's TOML with the ``base``, ``tip`` and
    ``lock`` already given (the Python API takes the same as ``lock={...}``)."""
    lock = {**options["lock"], joint: 0.0}
    entries = ", ".join(f"{toml_key(k)} = {float(v)!r}" for k, v in lock.items())
    given = "".join(f", {k} = {toml_string(options[k])}" for k in ("base", "tip") if options[k])
    return (
        f"lock it at a position, in a scenario: arm = {{ file = {toml_string(path.name)}"
        f"{given}, lock = {{ {entries} }} }}"
    )


def _element_key(j: Any) -> JointKey:
    """A joint's :class:`~ftcarm.model.tree.TreeJoint` fields -> the URDF element that gave them:
    ``joint 'elbow' <limit velocity>``; the body's ``link 'forearm' <inertial>``."""
    elements = {"lower": "<limit lower>", "upper": "<limit upper>",
                "velocity": "<limit velocity>", "effort": "<limit effort>",
                "damping": "<dynamics damping>", "friction": "<dynamics friction>",
                "axis": "<axis>", "rotation": "<origin>", "translation": "<origin>"}  # fmt: skip

    def key(field: str) -> str:
        if field in ("mass", "com", "inertia"):
            return f"link {j.child!r} <inertial>"
        return f"joint {j.name!r} {elements[field]}" if field in elements else f"joint {j.name!r}"

    return key


def _limits(src: str, j: Any) -> tuple[dict[str, float], bool]:
    """``lower``, ``upper``, ``velocity``, ``effort`` of a joint's ``<limit>`` (absent ones
    unlimited), and whether exporter placeholders were read as no limit: velocity or
    effort 0, or lower = upper = 0 on a revolute joint."""
    limit = j.limit
    where = f"joint {j.name!r} <limit"
    ranged = limit is not None and j.type != "continuous"
    out = {
        "lower": _float(src, f"{where} lower>", limit.lower if ranged else None, -math.inf),
        "upper": _float(src, f"{where} upper>", limit.upper if ranged else None, math.inf),
        "velocity": _float(src, f"{where} velocity>", limit and limit.velocity, math.inf),
        "effort": _float(src, f"{where} effort>", limit and limit.effort, math.inf),
    }
    placeholder = False
    if out["lower"] == 0.0 and out["upper"] == 0.0:
        out["lower"], out["upper"], placeholder = -math.inf, math.inf, True
    for name in ("velocity", "effort"):
        if out[name] == 0.0:
            out[name], placeholder = math.inf, True
    return out, placeholder


def from_urdf(
    path: str | Path,
    base: str | None = None,
    tip: str | None = None,
    lock: dict[str, float] | None = None,
    name: str | None = None,
) -> ArmModel:
    """Read a URDF file into an :class:`ArmModel` (rules in the module docstring)."""
    path = Path(path)
    src = str(path)
    robot = _load_robot(path)
    lock = dict(lock or {})
    links = {lk.name: lk for lk in robot.links}
    joints = {j.name: j for j in robot.joints}
    if len(links) != len(robot.links):
        dup = next(n for n in links if sum(lk.name == n for lk in robot.links) > 1)
        raise ConfigError(src, f"link {dup!r}", "defined twice")
    if len(joints) != len(robot.joints):
        dup = next(n for n in joints if sum(j.name == n for j in robot.joints) > 1)
        raise ConfigError(src, f"joint {dup!r}", "defined twice")
    parent_joint: dict[str, Any] = {}
    children: dict[str, list[Any]] = {n: [] for n in links}
    for j in robot.joints:
        for end in (j.parent, j.child):
            if end not in links:
                raise ConfigError(src, f"joint {j.name!r}", f"names an unknown link {end!r}")
        if j.child in parent_joint:
            other = parent_joint[j.child].name
            raise ConfigError(
                src,
                f"link {j.child!r}",
                f"has two parent joints ({other!r} and {j.name!r}): a URDF is a tree",
            )
        if j.type not in _KNOWN:
            raise ConfigError(src, f"joint {j.name!r}", f"unknown joint type {j.type!r}")
        parent_joint[j.child] = j
        children[j.parent].append(j)
    roots = [n for n in links if n not in parent_joint]
    if not roots:
        raise ConfigError(src, "", "no root link: the joints form a cycle")
    if len(roots) > 1:
        raise ConfigError(src, "", f"several root links ({', '.join(roots)}): a URDF is one tree")
    reach: set[str] = set()
    stack = [roots[0]]
    while stack:
        n = stack.pop()
        reach.add(n)
        stack.extend(j.child for j in children[n])
    if len(reach) != len(links):
        lost = next(n for n in links if n not in reach)
        raise ConfigError(src, f"link {lost!r}", "is in a cycle of joints (not below the root)")
    for jname, value in lock.items():
        if jname not in joints:
            raise OptionError(src, "lock", jname, "no joint of this name")
        if joints[jname].type not in _LOCKABLE:
            raise OptionError(src, "lock", jname, f"a {joints[jname].type} joint can't be locked")
        if not math.isfinite(value):
            raise OptionError(src, "lock", jname, "the position must be finite")
    given = {"base": base, "tip": tip, "lock": lock}  # as the caller gave them, for advice
    base = roots[0] if base is None else base
    if base not in links:
        raise OptionError(src, "base", "", f"no link {base!r}")
    if tip is not None and tip not in links:
        raise OptionError(src, "tip", "", f"no link {tip!r}")

    def movable(j: Any) -> bool:
        return j.type != "fixed" and j.name not in lock

    # the path from the base to the tip, as a set of joint names
    path_joints: set[str] | None = None
    if tip is not None:
        path_joints = set()
        n = tip
        while n != base:
            if n not in parent_joint:
                raise OptionError(src, "tip", "", f"link {tip!r} is not below the base {base!r}")
            path_joints.add(parent_joint[n].name)
            n = parent_joint[n].parent

    # Walk the subtree below the base depth first, children in file order (as Pinocchio's
    # parser does). Each link gets (body index, pose in that body's joint frame); -1 is the
    # base body.
    order: list[tuple[Any, int, Array]] = []  # (joint, parent body, placement 4x4)
    pose: dict[str, tuple[int, Array]] = {base: (-1, np.eye(4))}
    stack = list(reversed(children[base]))
    while stack:  # preorder: a joint, then its child link's joints in file order
        j = stack.pop()
        body, T_link = pose[j.parent]
        T = T_link @ _origin(j.origin)
        if movable(j):
            if j.type not in _MOVABLE:
                raise ConfigError(
                    src,
                    f"joint {j.name!r}",
                    f"{j.type} joints are not supported (only revolute and continuous); "
                    + _lock_advice(path, j.name, given),
                )
            if path_joints is not None and j.name not in path_joints:
                raise ConfigError(
                    src,
                    f"joint {j.name!r}",
                    f"is movable but not on the path from {base!r} to the tip {tip!r}; "
                    + _lock_advice(path, j.name, given),
                )
            if j.mimic is not None:
                raise ConfigError(
                    src,
                    f"joint {j.name!r}",
                    "mimic joints are not supported; " + _lock_advice(path, j.name, given),
                )
            order.append((j, body, T))
            pose[j.child] = (len(order) - 1, np.eye(4))
        else:
            if j.name in lock:
                L = np.eye(4)
                axis = _unit_axis(src, j)
                if j.type == "prismatic":
                    L[:3, 3] = axis * lock[j.name]
                else:
                    L[:3, :3] = _rot(axis, lock[j.name])
                T = T @ L
            pose[j.child] = (body, T)
        stack.extend(reversed(children[j.child]))
    if not order:
        raise ConfigError(src, "", f"no revolute or continuous joint below the base {base!r}")

    # inertials, merged per body; the base body's do not move and are not checked
    parts: list[list[tuple[float, Array, Array]]] = [[] for _ in order]
    members: list[list[str]] = [[] for _ in order]
    ignored: list[tuple[str, str]] = []  # the base body's invalid inertials: (link, why)
    for lname, (body, T) in pose.items():
        if body < 0:
            try:
                _link_inertial(src, links[lname])
            except ConfigError as exc:
                ignored.append((lname, exc.message))
            continue
        m, c, inertia = _link_inertial(src, links[lname])
        members[body].append(lname)
        if m > 0:
            R = T[:3, :3]
            parts[body].append((m, R @ c + T[:3, 3], R @ inertia @ R.T))
    tree_joints = []
    placeholders: list[str] = []  # joints whose <limit> zeros were read as no limit
    for k, (j, parent, T) in enumerate(order):
        where = f"joint {j.name!r}"
        if not parts[k]:
            missing = [n for n in members[k] if links[n].inertial is None]
            why = f"link {missing[0]!r} has no <inertial>" if missing else "all zero mass"
            raise ConfigError(
                src,
                where,
                f"moves no mass (links {', '.join(members[k])}: {why}); "
                "URDF links without <inertial> are massless",
            )
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow: check_joint says so
            mass = sum(m for m, _, _ in parts[k])
            com = sum(m * c for m, c, _ in parts[k]) / mass
            inertia = np.zeros((3, 3))
            for m, c, inertia_c in parts[k]:
                d = c - com
                inertia += inertia_c + m * (d @ d * np.eye(3) - np.outer(d, d))
        limits, placeholder = _limits(src, j)
        if placeholder:
            placeholders.append(j.name)
        dyn = j.dynamics
        joint = TreeJoint(
            name=j.name,
            link=j.child,
            parent=parent,
            rotation=tuple3x3(T[:3, :3]),
            translation=tuple(float(x) for x in T[:3, 3]),
            axis=tuple(float(x) for x in _unit_axis(src, j)),
            mass=float(mass),
            com=tuple(float(x) for x in com),
            inertia=tuple(float(x) for x in inertia6(inertia)),
            damping=_float(src, f"{where} <dynamics damping>", dyn and dyn.damping, 0.0),
            friction=_float(src, f"{where} <dynamics friction>", dyn and dyn.friction, 0.0),
            **limits,
        )
        check_joint(src, joint, _element_key(j))  # named as the file says, before ArmModel's
        tree_joints.append(joint)
    tool_link = tip if tip is not None else order[-1][0].child
    tool_body, T_tool = pose[tool_link]
    if tool_body < 0:
        raise OptionError(src, "tip", "", f"no movable joint between the base and {tip!r}")
    notes = [f"base {base}, tip {tool_link}" + (f", locked {lock}" if lock else "")]
    if placeholders:
        notes.append(f"<limit> zeros read as no limit on {', '.join(placeholders)}")
    if ignored:
        names = ", ".join(repr(lname) for lname, _ in ignored)
        notes.append(f"invalid inertials of the fixed base ignored: {names} ({ignored[0][1]})")
    return ArmModel(
        name=name or robot.name,
        joints=tuple(tree_joints),
        tool_frame=tool_body,
        tool_point=tuple(float(x) for x in T_tool[:3, 3]),
        description=f"from URDF {path.name} ({'; '.join(notes)})",
        source=src,
    )


def builtin_from_urdf(name: str) -> ArmModel:
    """A built-in arm read from its shipped URDF (what ``arms/tree/NAME.toml`` holds)."""
    path, tip, lock = builtin_urdf_spec(name)
    model = from_urdf(path, tip=tip, lock=lock, name=name)
    return ArmModel(
        name=model.name,
        joints=model.joints,
        gravity_vector=model.gravity_vector,
        tool_frame=model.tool_frame,
        tool_point=model.tool_point,
        description=builtin_description(name),
        source=f"{name} (built-in)",
    )


def write_builtin_trees(folder: str | Path | None = None) -> list[Path]:
    """Write ``arms/tree/NAME.toml`` for the URDF built-ins (``python -m ftcarm.model.urdf``)."""
    out = Path(folder) if folder else Path(__file__).parent.parent / "arms" / "tree"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (_desc, urdf, _tip, _lock) in BUILTIN_ARMS.items():
        if urdf is None:
            continue
        header = (
            f"# {name}: the tree form of ftcarm/arms/{urdf}, written by\n"
            "# `python -m ftcarm.model.urdf`;\n"
            "# do not edit (tests/test_tree_urdf.py checks it equals from_urdf of the URDF).\n"
        )
        target = out / f"{name}.toml"
        target.write_text(header + builtin_from_urdf(name).to_toml(), encoding="utf-8")
        written.append(target)
    return written


if __name__ == "__main__":
    for p in write_builtin_trees():
        print(p)
