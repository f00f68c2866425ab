"""The built-in arms: their names, one-line descriptions and shipped URDFs
(``ftcarm/arms``); :func:`ftcarm.model.loader.load_arm` reads them."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

# name -> (one-line description, URDF file in ftcarm/arms, tip link, locked joints)
BUILTIN_ARMS: dict[str, tuple[str, str | None, str | None, dict[str, float] | None]] = {
    "paper": ("4-DOF yaw + planar 3R arm of docs/paper.md §5 (its DH table)", None, None, None),
    "ur5": (
        "Universal Robots UR5, 6 DOF (example-robot-data ur_description), tool at tool0",
        "ur5.urdf",
        "tool0",
        None,
    ),
    "panda": (
        "Franka Emika Panda, 7 DOF (example-robot-data panda_description), "
        "fingers locked closed, tool at panda_hand_tcp",
        "panda.urdf",
        "panda_hand_tcp",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
    ),
}


def builtin_names() -> list[str]:
    """Names of the built-in tree arms: ``paper``, ``ur5``, ``panda``."""
    return list(BUILTIN_ARMS)


def builtin_description(name: str) -> str:
    return BUILTIN_ARMS[name][0]


def builtin_urdf_spec(name: str) -> tuple[Path, str | None, dict[str, float] | None]:
    """The shipped URDF of a built-in arm, its tip link and locked joints (not for ``paper``)."""
    _desc, urdf, tip, lock = BUILTIN_ARMS[name]
    if urdf is None:
        raise ValueError(f"built-in arm {name!r} has no URDF")
    return Path(str(resources.files("ftcarm") / "arms" / urdf)), tip, lock
