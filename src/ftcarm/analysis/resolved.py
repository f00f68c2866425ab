"""Resolved scenarios and sweep specs: every setting written out as TOML, numbers exact.

``scenario_files(sc)`` and ``sweep_files(spec)`` return ``{file name: TOML
text}`` for a results folder. Each file holds every field, defaults included,
so that ``ftcarm run scenario.toml`` (``ftcarm sweep sweep.toml``) in that
folder loads the same scenario (spec) as the one that produced the results
and reproduces its numbers bit for bit:

- floats are written as ``repr(float(x))``, which TOML reads back as the same
  double (``inf`` and ``nan`` are TOML too, though the loaders refuse them);
- a built-in arm is named (``arm = "paper"``) only when its data is exactly
  the built-in's; any other arm (a URDF's with its ``tip``, ``base`` and ``lock``
  applied among them) is written beside the scenario as ``arm.toml``
  (:meth:`ftcarm.model.tree.ArmModel.to_toml`), which the
  scenario loader resolves relative to the scenario file.

TOML is written by hand, as :meth:`~ftcarm.model.tree.ArmModel.to_toml` does: no TOML
writer library is a dependency (``tomllib`` only reads). Every file is parsed
back before it is returned, so a writer bug shows here and not at re-run time.
"""

from __future__ import annotations

import operator
from collections.abc import Iterable
from typing import Any

from ftcarm.analysis.sweep_spec import Distribution, Fixed, Grid, LogUniform, SweepSpec, Uniform
from ftcarm.components.specs import field_name
from ftcarm.config.scenario import Scenario
from ftcarm.config.scenario_data import scenario_table
from ftcarm.model.catalog import builtin_names
from ftcarm.model.loader import load_arm
from ftcarm.model.toml import parse, toml_key, toml_string, toml_value
from ftcarm.model.tree import ArmModel

SCENARIO_FILE = "scenario.toml"
ARM_FILE = "arm.toml"
SWEEP_FILE = "sweep.toml"


def scenario_files(sc: Scenario) -> dict[str, str]:
    """``{"scenario.toml": ...}``, plus ``"arm.toml"`` unless the arm is a built-in one."""
    files = {}
    arm = _builtin_name(sc.arm)
    if arm is None:
        arm = ARM_FILE
        files[ARM_FILE] = _header("arm of scenario.toml", "ftcarm run scenario.toml") + (
            sc.arm.to_toml()
        )
    files[SCENARIO_FILE] = _header("scenario", "ftcarm run scenario.toml") + _scenario(sc, arm)
    return _checked(dict(sorted(files.items())))


def sweep_files(spec: SweepSpec) -> dict[str, str]:
    """``{"sweep.toml": ..., "scenario.toml": ...}`` (and ``"arm.toml"``): the spec and its base."""
    lines = [
        f"name = {toml_string(spec.name)}",
        f"description = {toml_string(spec.description)}",
        f"scenario = {toml_string(SCENARIO_FILE)}",
        f"controllers = [{', '.join(toml_string(c) for c in spec.controllers)}]",
        f"runs = {_int(spec.runs)}",
        f"seed = {_int(spec.seed)}",
    ]
    if spec.chunk is not None:
        lines.append(f"chunk = {_int(spec.chunk)}")
    lines += ["", "[parameters]"]
    lines += [f"{toml_key(name)} = {_distribution(d)}" for name, d in spec.parameters]
    text = _header("sweep spec", "ftcarm sweep sweep.toml") + "\n".join(lines) + "\n"
    return {**_checked({SWEEP_FILE: text}), **scenario_files(spec.base)}


# --------------------------------------------------------------------------- pieces


def _header(what: str, command: str) -> str:
    from ftcarm import __version__

    return (
        f"# Resolved {what}, written by ftcarm {__version__}: every setting spelled out,\n"
        f"# numbers exact. `{command}` in this folder re-runs it.\n"
    )


def _builtin_name(arm: ArmModel) -> str | None:
    """The built-in name of ``arm`` if its data is exactly that built-in arm's, else None.

    ``ArmModel.source`` alone is not enough: the plant arm of a scaled scenario keeps
    its nominal arm's source (``"paper (built-in)"``) under another name. The
    comparison is of the files the two would write (:meth:`to_toml`), so a tree arm
    named ``paper`` is not the DH built-in.
    """
    if arm.name in builtin_names() and arm.to_toml() == load_arm(arm.name).to_toml():
        return arm.name
    return None


def _scenario(sc: Scenario, arm: str) -> str:
    """The scenario's file data (:func:`ftcarm.config.scenario_data.scenario_table`)
    as TOML text; the gains the default-gain rule derived are said in a comment above
    their controller's table."""
    comments = {
        f"controllers.{toml_key(name)}": [
            f"# {', '.join(keys)}: derived by the default-gain rule",
            f"# (ftcarm.components.controllers.rules; {sc.gain_rule})",
        ]
        for name, keys in sc.derived_gains.items()
    }
    lines: list[str] = []
    _render(scenario_table(sc, arm), "", lines, comments)
    return "\n".join(lines) + "\n"


def _render(table: dict[str, Any], path: str, lines: list[str],
            comments: dict[str, list[str]]) -> None:  # fmt: skip
    """``table`` as TOML lines: its values first, then its sub-tables and arrays of
    tables in their order (a table of tables alone gets no header of its own)."""

    def is_tables(v: Any) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    nested = {k: v for k, v in table.items() if isinstance(v, dict) or is_tables(v)}
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items() if k not in nested]
    for k, v in nested.items():
        sub = f"{path}.{toml_key(k)}" if path else toml_key(k)
        for item in v if isinstance(v, list) else [v]:
            has_values = any(not isinstance(x, dict) for x in item.values())
            if isinstance(v, list) or has_values or not item:
                lines += ["", *comments.get(sub, []), f"[[{sub}]]" if isinstance(v, list)
                          else f"[{sub}]"]  # fmt: skip
            _render(item, sub, lines, comments)


def derived_gains_text(sc: Scenario) -> str:
    """The gains of ``sc`` that the default-gain rule derived, as TOML comment lines (empty
    when none was)."""
    if not sc.derived_gains:
        return ""
    lines = [f"# Derived gains (ftcarm.components.controllers.rules; {sc.gain_rule}):"]
    for name, keys in sc.derived_gains.items():
        p = sc.controllers[name]
        for key in keys:
            value = p
            for part in key.split("."):  # a dotted key (rbf.gain) through its sub-tables
                value = getattr(value, field_name(value, part))
            lines.append(f"#   controllers.{toml_key(name)}.{key} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


def _distribution(d: Distribution) -> str:
    if isinstance(d, Fixed):
        return f'{{ dist = "fixed", value = {_num(d.value)} }}'
    if isinstance(d, Grid):
        return f'{{ dist = "grid", values = {_vec(d.values)} }}'
    if isinstance(d, (Uniform, LogUniform)):
        dist = "uniform" if isinstance(d, Uniform) else "loguniform"
        return f'{{ dist = "{dist}", low = {_num(d.low)}, high = {_num(d.high)} }}'
    raise TypeError(f"cannot write a {type(d).__name__} distribution")


def _checked(files: dict[str, str]) -> dict[str, str]:
    """``files``, each parsed once with tomllib (raises ``ConfigError`` on a writer bug)."""
    for name, text in files.items():
        parse(f"<written {name}>", text)
    return files


# --------------------------------------------------------------------------- values


def _num(x: float) -> str:
    """A TOML float that reads back as exactly ``x`` (repr of a float, inf and nan included)."""
    return repr(float(x))


def _int(x: int) -> str:
    return str(operator.index(x))  # an integer (numpy's too); a float raises TypeError


def _vec(values: Iterable[float]) -> str:
    return "[" + ", ".join(_num(x) for x in values) + "]"
