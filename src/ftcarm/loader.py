"""One loader for every arm: :func:`load_arm` (``ftcarm.load_arm``).

An arm comes from a built-in name (``ftcarm arm list``: ``paper``, ``ur5``,
``panda``), a DH TOML file (docs/arm.md), a tree TOML file (``format = "tree"``,
docs/arm-tree.md) or a URDF file (:func:`ftcarm.urdf.from_urdf`, which needs the
``urdf`` extra). What it returns answers the same public calls whatever the source
(``mass_matrix``, ``coriolis_matrix``, ``gravity``, ``bias_forces``, ``limits``, ...):
a DH arm is an :class:`~ftcarm.arm.Arm`, whose structure the loop's generated kernels
use, every other arm an :class:`~ftcarm.tree.ArmModel`.
"""

from __future__ import annotations

from pathlib import Path

from ._toml import builtin_names as dh_builtin_names
from ._toml import is_file, parse, resolve
from .arm import Arm, arm_from_dict
from .errors import ConfigError
from .tree import ArmModel, builtin_arm_model, builtin_names, from_dh, model_from_dict
from .urdf import OptionError, from_urdf

__all__ = ["OptionError", "load_arm", "load_arm_model"]


def load_arm(
    name_or_path: str | Path = "paper",
    *,
    base: str | None = None,
    tip: str | None = None,
    lock: dict[str, float] | None = None,
) -> Arm | ArmModel:
    """The arm of a built-in name or a file: an :class:`Arm` for ``paper`` and DH TOML
    files, an :class:`ArmModel` for ``ur5``, ``panda``, tree TOML files and URDF files.

    ``base``, ``tip`` (link names) and ``lock`` (joint name -> position, rad or m) are a
    URDF's options (:func:`ftcarm.urdf.from_urdf`; without them: the whole tree below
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


def load_arm_model(name_or_path: str | Path) -> ArmModel:
    """:func:`load_arm`'s arm as a kinematic tree (a DH arm through
    :func:`ftcarm.tree.from_dh`, exact)."""
    arm = load_arm(name_or_path)
    return from_dh(arm) if isinstance(arm, Arm) else arm
