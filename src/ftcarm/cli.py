"""The ``ftcarm`` command line.

Every command loads its input, does its work through the public API, and
prints. Bad input (:class:`~ftcarm.errors.ConfigError`) and failed runs
(:class:`~ftcarm.errors.SimulationError`) end with one line on stderr and exit
status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import numpy as np

from .errors import ConfigError, SimulationError

EXIT_BAD_INPUT = 2


def _arm_show(args: argparse.Namespace) -> int:
    from .arm import load_arm

    arm = load_arm(args.name)
    print(f"# arm {arm.name!r} from {arm.source}")
    print(f"# {arm.description}")
    print(f"# joints: {arm.n}   total mass: {arm.total_mass:.4g} kg   reach: {arm.reach:.4g} m")
    q0 = np.zeros(arm.n)
    print(f"# tool at q = 0: {np.round(arm.tool_position(q0), 6).tolist()} m")
    print(f"# M(0) diagonal: {np.round(np.diag(arm.mass_matrix(q0)), 6).tolist()} kg·m²")
    print(f"# G(0): {np.round(arm.gravity(q0), 6).tolist()} N·m")
    print()
    print(arm.to_toml(), end="")
    return 0


def _arm_list(args: argparse.Namespace) -> int:
    from ._toml import builtin_names

    for name in builtin_names("arms"):
        print(name)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftcarm", description="Fault-tolerant control of robot manipulators."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    arm = sub.add_parser("arm", help="inspect arm descriptions").add_subparsers(
        dest="arm_command", required=True
    )
    p = arm.add_parser("show", help="print an arm's data and derived facts")
    p.add_argument("name", nargs="?", default="paper", help="built-in name or TOML path")
    p.set_defaults(func=_arm_show)
    p = arm.add_parser("list", help="list the built-in arms")
    p.set_defaults(func=_arm_list)

    for register in _EXTENSIONS:
        register(sub)
    return parser


# Later layers (scenario runs, sweeps) add their sub-commands here.
_EXTENSIONS: list[Callable[[argparse._SubParsersAction], None]] = []


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, SimulationError) as exc:
        print(f"ftcarm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("ftcarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
