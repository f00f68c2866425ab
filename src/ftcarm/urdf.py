"""URDF import: a URDF file to an :class:`~ftcarm.tree.ArmModel`.

Parsing uses yourdfpy (``pip install 'ftcarm[urdf]'``): it is maintained, pure
Python over lxml, returns the URDF as plain dataclasses, and parses without
resolving or loading any mesh (``load_meshes=False``, no scene graph), so a URDF
whose ``package://`` meshes are not installed loads. Pinocchio's own parser
(``pinocchio.buildModelFromUrdf``) is the test oracle, not the reader: it hides
the merging of fixed joints and the link-level checks we want to report in one
line, and it is a large binary dependency. Only :func:`from_urdf` needs
yourdfpy; the built-in arms ship in the tree TOML format as well, so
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
- Limits (``<limit lower upper velocity effort>``) and ``<dynamics damping
  friction>`` are read; absent ones are unlimited / zero. Axes are normalised.
- A link with two parents, a cycle, several roots, an unknown link named by a
  joint, an unknown tip or base: one-line errors naming the file and element.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError
from .tree import ArmModel, TreeJoint, _check_inertia, _inertia6, _tuple3x3

Array = NDArray[np.float64]

_MOVABLE = ("revolute", "continuous")
_LOCKABLE = ("revolute", "continuous", "prismatic")
_KNOWN = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def _load_robot(path: Path) -> Any:
    try:
        import yourdfpy
        from lxml import etree
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("URDF import needs yourdfpy: pip install 'ftcarm[urdf]'") from exc
    if not path.is_file():
        raise ConfigError(path, "", "no such file")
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
    try:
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
    norm = float(np.linalg.norm(axis))
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or norm < 1e-12:
        raise ConfigError(source, f"joint {joint.name!r}", f"bad <axis> {axis.tolist()}")
    return axis / norm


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
    where = f"link {link.name!r}"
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
        raise ConfigError(source, f"{where} <inertial>", "must be finite")
    if mass < 0:
        raise ConfigError(source, f"{where} <mass>", f"must be >= 0, got {mass!r}")
    if mass == 0:
        if np.any(inertia != 0):
            raise ConfigError(source, f"{where} <inertia>", "nonzero inertia with zero mass")
        return 0.0, np.zeros(3), np.zeros((3, 3))
    _check_inertia(source, f"{where} <inertia>", where, inertia)
    R = T[:3, :3]
    return mass, T[:3, 3].copy(), R @ inertia @ R.T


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
            raise ConfigError(src, f"lock {jname!r}", "no joint of this name")
        if joints[jname].type not in _LOCKABLE:
            raise ConfigError(
                src, f"joint {jname!r}", f"a {joints[jname].type} joint can't be locked"
            )
        if not math.isfinite(value):
            raise ConfigError(src, f"lock {jname!r}", "the position must be finite")
    base = roots[0] if base is None else base
    if base not in links:
        raise ConfigError(src, f"base {base!r}", "no link of this name")
    if tip is not None and tip not in links:
        raise ConfigError(src, f"tip {tip!r}", "no link of this name")

    def movable(j: Any) -> bool:
        return j.type != "fixed" and j.name not in lock

    # the path from the base to the tip, as a set of joint names
    path_joints: set[str] | None = None
    if tip is not None:
        path_joints = set()
        n = tip
        while n != base:
            if n not in parent_joint:
                raise ConfigError(src, f"tip {tip!r}", f"is not below the base link {base!r}")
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
                    f"lock it at a position with lock={{{j.name!r}: value}}",
                )
            if path_joints is not None and j.name not in path_joints:
                raise ConfigError(
                    src,
                    f"joint {j.name!r}",
                    f"is movable but not on the path from {base!r} to the tip {tip!r}; "
                    f"lock it with lock={{{j.name!r}: value}}",
                )
            if j.mimic is not None:
                raise ConfigError(
                    src, f"joint {j.name!r}", "mimic joints are not supported; lock it"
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

    # inertials, merged per body
    parts: list[list[tuple[float, Array, Array]]] = [[] for _ in order]
    members: list[list[str]] = [[] for _ in order]
    for lname, (body, T) in pose.items():
        m, c, inertia = _link_inertial(src, links[lname])
        if body < 0:
            continue
        members[body].append(lname)
        if m > 0:
            R = T[:3, :3]
            parts[body].append((m, R @ c + T[:3, 3], R @ inertia @ R.T))
    tree_joints = []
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
        mass = sum(m for m, _, _ in parts[k])
        com = sum(m * c for m, c, _ in parts[k]) / mass
        inertia = np.zeros((3, 3))
        for m, c, inertia_c in parts[k]:
            d = c - com
            inertia += inertia_c + m * (d @ d * np.eye(3) - np.outer(d, d))
        limit = j.limit
        lower = -math.inf if limit is None or j.type == "continuous" else limit.lower
        upper = math.inf if limit is None or j.type == "continuous" else limit.upper
        dyn = j.dynamics
        tree_joints.append(
            TreeJoint(
                name=j.name,
                link=j.child,
                parent=parent,
                rotation=_tuple3x3(T[:3, :3]),
                translation=tuple(float(x) for x in T[:3, 3]),
                axis=tuple(float(x) for x in _unit_axis(src, j)),
                mass=float(mass),
                com=tuple(float(x) for x in com),
                inertia=tuple(float(x) for x in _inertia6(inertia)),
                damping=_float(src, f"{where} <dynamics damping>", dyn and dyn.damping, 0.0),
                friction=_float(src, f"{where} <dynamics friction>", dyn and dyn.friction, 0.0),
                lower=_float(src, f"{where} <limit lower>", lower, -math.inf),
                upper=_float(src, f"{where} <limit upper>", upper, math.inf),
                velocity=_float(
                    src, f"{where} <limit velocity>", limit and limit.velocity, math.inf
                ),
                effort=_float(src, f"{where} <limit effort>", limit and limit.effort, math.inf),
            )
        )
    tool_link = tip if tip is not None else order[-1][0].child
    tool_body, T_tool = pose[tool_link]
    if tool_body < 0:
        raise ConfigError(src, f"tip {tip!r}", "no movable joint between the base and the tip")
    locked = f", locked {lock}" if lock else ""
    return ArmModel(
        name=name or robot.name,
        joints=tuple(tree_joints),
        tool_frame=tool_body,
        tool_point=tuple(float(x) for x in T_tool[:3, 3]),
        description=f"from URDF {path.name} (base {base}, tip {tool_link}{locked})",
        source=src,
    )


def builtin_from_urdf(name: str) -> ArmModel:
    """A built-in arm read from its shipped URDF (what ``arms/tree/NAME.toml`` holds)."""
    from .tree import builtin_description, builtin_urdf_spec

    path, tip, lock = builtin_urdf_spec(name)
    model = from_urdf(path, tip=tip, lock=lock, name=name)
    return ArmModel(
        name=model.name,
        joints=model.joints,
        gravity=model.gravity,
        tool_frame=model.tool_frame,
        tool_point=model.tool_point,
        description=builtin_description(name),
        source=f"{name} (built-in)",
    )


def write_builtin_trees(folder: str | Path | None = None) -> list[Path]:
    """Write ``arms/tree/NAME.toml`` for the URDF built-ins (``python -m ftcarm.urdf``)."""
    from .tree import _BUILTINS

    out = Path(folder) if folder else Path(__file__).parent / "arms" / "tree"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (_desc, urdf, _tip, _lock) in _BUILTINS.items():
        if urdf is None:
            continue
        header = (
            f"# {name}: the tree form of ftcarm/arms/{urdf}, written by `python -m ftcarm.urdf`;\n"
            "# do not edit (tests/test_tree_urdf.py checks it equals from_urdf of the URDF).\n"
        )
        target = out / f"{name}.toml"
        target.write_text(header + builtin_from_urdf(name).to_toml(), encoding="utf-8")
        written.append(target)
    return written


if __name__ == "__main__":
    for p in write_builtin_trees():
        print(p)
