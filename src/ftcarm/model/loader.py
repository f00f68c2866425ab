"""One loader for every arm: :func:`load_arm` (``ftcarm.load_arm``).

An arm comes from a built-in name (``ftcarm arm list``: ``paper``, ``ur5``,
``panda``), a DH TOML file (docs/arm.md), a tree TOML file (``format = "tree"``,
docs/arm-tree.md) or a URDF file (:func:`ftcarm.model.urdf.from_urdf`, which needs the
``urdf`` extra). Whatever the source, it returns the one model class,
:class:`~ftcarm.model.tree.ArmModel` (a DH file's keeps its table: ``model.dh``).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

from ftcarm.errors import ConfigError
from ftcarm.model.catalog import BUILTIN_ARMS, builtin_names
from ftcarm.model.dh import arm_from_dict, load_dh_arm
from ftcarm.model.toml import Reader, expect_kind, is_file, parse, resolve
from ftcarm.model.toml import builtin_names as dh_builtin_names
from ftcarm.model.tree import JOINT_LIMITS, ArmModel, TreeJoint
from ftcarm.model.urdf import OptionError, from_urdf

__all__ = ["OptionError", "builtin_arm_model", "load_arm", "model_from_dict"]


def load_arm(
    name_or_path: str | Path = "paper",
    *,
    base: str | None = None,
    tip: str | None = None,
    lock: dict[str, float] | None = None,
) -> ArmModel:
    """The arm of a built-in name or a file (``paper``, ``ur5``, ``panda``; DH TOML, tree
    TOML or URDF files).

    ``base``, ``tip`` (link names) and ``lock`` (joint name -> position, rad or m) are a
    URDF's options (:func:`ftcarm.model.urdf.from_urdf`; without them: the whole tree below
    the root, the default tip); for any other arm they are an :class:`OptionError`.
    Bad input is a one-line :class:`~ftcarm.errors.ConfigError` naming the file.
    """
    path = Path(name_or_path)
    builtin = isinstance(name_or_path, str) and name_or_path in builtin_names()
    if not builtin and not is_file(path):
        known = ", ".join(builtin_names())
        raise ConfigError(path, "", f"no such file, and not a built-in name ({known})")
    if not builtin and path.suffix.lower() == ".urdf":
        return from_urdf(path, base=base, tip=tip, lock=lock)
    options = [k for k, v in (("base", base), ("tip", tip), ("lock", lock)) if v is not None]
    if options:
        raise OptionError(str(name_or_path), options[0], "", "only a URDF file takes it")
    if builtin and name_or_path not in dh_builtin_names("arms"):
        return builtin_arm_model(str(name_or_path))
    source, text = resolve(name_or_path, "arms")  # "paper" (ftcarm/arms/paper.toml), a file
    data = parse(source, text)
    if "format" in data:
        return model_from_dict(data, source)
    return arm_from_dict(data, source)


# ---------------------------------------------------------------- tree TOML files


def model_from_dict(data: dict, source: str) -> ArmModel:
    """An :class:`ArmModel` from a parsed TOML file: the tree format, or the DH format."""
    expect_kind(source, data, "arm")
    if "format" not in data:
        return arm_from_dict(data, source)
    top = Reader(source, data)
    top.string("format", choices=["tree"])
    name = top.string("name")
    description = top.string("description", "")
    gravity = tuple(top.vector("gravity", 3, [0.0, 0.0, -9.81]))
    joints: list[TreeJoint] = []
    index: dict[str, int] = {}
    for jr in top.table_list("joints"):
        jname = jr.string("name")
        if jname in index:
            raise jr.error("name", f"joint {jname!r} appears twice")
        parent_name = jr.string("parent", "")
        if parent_name and parent_name not in index:
            raise jr.error(
                "parent", f"no joint {parent_name!r} before this one (parents come first)"
            )
        rot = jr.vector("rotation", 9)
        unlimited = (-math.inf, math.inf, math.inf, math.inf)
        limits = {  # absent = unlimited (the Reader refuses a non-finite number)
            k: jr.number(k) if jr.has(k) else d
            for k, d in zip(JOINT_LIMITS, unlimited, strict=True)
        }
        joints.append(
            TreeJoint(
                name=jname,
                link=jr.string("link", ""),
                parent=index[parent_name] if parent_name else -1,
                rotation=(tuple(rot[0:3]), tuple(rot[3:6]), tuple(rot[6:9])),
                translation=tuple(jr.vector("translation", 3)),
                axis=tuple(jr.vector("axis", 3)),
                mass=jr.number("mass", positive=True),
                com=tuple(jr.vector("com", 3)),
                inertia=tuple(jr.vector("inertia", 6)),
                armature=jr.number("armature", 0.0, min=0.0),
                damping=jr.number("damping", 0.0, min=0.0),
                friction=jr.number("friction", 0.0, min=0.0),
                **limits,
            )
        )
        index[jname] = len(joints) - 1
        jr.done()
    tool_name = top.string("tool_frame", joints[-1].name if joints else "")
    if joints and tool_name not in index:
        raise top.error("tool_frame", f"no joint {tool_name!r}")
    tool = tuple(top.vector("tool", 3, [0.0, 0.0, 0.0]))
    top.done()
    return ArmModel(
        name=name,
        joints=tuple(joints),
        gravity_vector=gravity,  # type: ignore[arg-type]
        tool_frame=index.get(tool_name, -1),
        tool_point=tool,  # type: ignore[arg-type]
        description=description,
        source=source,
    )


# ---------------------------------------------------------------- built-ins


def builtin_arm_model(name: str) -> ArmModel:
    """A built-in arm as an :class:`ArmModel`.

    ``paper`` comes from the DH file ``arms/paper.toml`` (:func:`ftcarm.model.dh.load_dh_arm`);
    ``ur5`` and ``panda`` from ``arms/tree/NAME.toml``, the tree form of the
    shipped ``arms/NAME.urdf`` written by :func:`ftcarm.model.urdf.from_urdf` (a test
    checks the two agree, bit for bit), so that loading a built-in needs no
    URDF parser.
    """
    if name not in BUILTIN_ARMS:
        raise ConfigError(name, "", f"no built-in arm of this name ({', '.join(BUILTIN_ARMS)})")
    if name == "paper":
        return load_dh_arm("paper")
    res = resources.files("ftcarm") / "arms" / "tree" / f"{name}.toml"
    source = f"{name} (built-in)"
    return model_from_dict(parse(source, res.read_text(encoding="utf-8")), source)
