"""Reading TOML data files with errors that name the file and the key."""

from __future__ import annotations

import math
import operator
import re
import shlex
import sys
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from ftcarm.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


def builtin_names(folder: str) -> list[str]:
    """Names of the TOML files shipped in ``ftcarm/<folder>``."""
    root = resources.files("ftcarm") / folder
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str | Path, folder: str) -> tuple[str, str]:
    """Return ``(source label, TOML text)`` for a built-in name or a file path."""
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and text_name in builtin_names(folder):
        res = resources.files("ftcarm") / folder / f"{text_name}.toml"
        return f"{text_name} (built-in)", res.read_text(encoding="utf-8")
    path = Path(name_or_path)
    if not is_file(path):
        known = ", ".join(builtin_names(folder))
        raise ConfigError(path, "", f"no such file, and not a built-in name ({known})")
    try:
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "", f"cannot read: {exc}") from None


def is_file(path: Path) -> bool:
    """``path.is_file()``, but False for names the OS refuses (too long, NUL bytes)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def parse(source: str, text: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "", f"TOML syntax error: {exc}") from None
    except ValueError as exc:  # an integer of more than sys.get_int_max_str_digits() digits
        raise ConfigError(source, "", f"cannot read as TOML: {exc}") from None


# Top-level keys that only one kind of data file has, and how that kind is used.
_KIND_KEYS = {
    "arm": ("joints", "gravity", "tool"),
    "scenario": ("arm", "simulation", "plant", "reference", "faults", "metrics"),
    "sweep": ("scenario", "runs", "chunk", "parameters"),
}
_KIND_NAMES = {"arm": "an arm file", "scenario": "a scenario file", "sweep": "a sweep spec"}
_KIND_USE = {
    "arm": "ftcarm arm show {0}, or arm = {1} in a scenario",
    "scenario": "ftcarm run {0}",
    "sweep": "ftcarm sweep {0}",
}


def file_kind(data: Any) -> str | None:
    """``"arm"``, ``"scenario"`` or ``"sweep"`` from the top-level keys; None if unclear."""
    if not isinstance(data, Mapping):
        return None
    kinds = {kind for kind, keys in _KIND_KEYS.items() if any(k in data for k in keys)}
    if isinstance(data.get("controllers"), Mapping):  # a sweep spec lists controller names
        kinds.add("scenario")
    return kinds.pop() if len(kinds) == 1 else None


def expect_kind(source: str, data: Any, kind: str) -> None:
    """Refuse a data file of another kind in one line: a scenario where an arm is expected..."""
    found = file_kind(data)
    if found is None or found == kind:
        return
    name = source.removesuffix(" (built-in)")
    use = _KIND_USE[found].format(shlex.quote(name), toml_string(name))
    msg = f"this is {_KIND_NAMES[found]}, not {_KIND_NAMES[kind]} ({use})"
    raise ConfigError(source, "", msg)


_TOML_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def toml_string(text: str) -> str:
    """``text`` as a quoted, escaped TOML basic string, for writing data files."""
    out = []
    for ch in text:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif not ch.isprintable():  # control characters, line and paragraph separators
            out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else f"\\U{ord(ch):08x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(name: str) -> str:
    """``name`` as a TOML key: bare where TOML allows it, else quoted."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else toml_string(name)


def toml_value(v: Any) -> str:
    """A parameter value as TOML: a float that reads back exactly (its repr; inf and nan
    included), an integer, a string, or a list of them."""
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, bool):
        raise TypeError("no boolean parameters")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, int) or type(v).__name__.startswith(("int", "uint")):
        return str(operator.index(v))
    return repr(float(v))


class Reader:
    """Typed access to one table, every error naming ``source`` and the dotted key.

    Call :meth:`done` at the end: a key that nobody read is an unknown key.
    """

    def __init__(self, source: str, table: Mapping[str, Any], prefix: str = "") -> None:
        if not isinstance(table, Mapping):
            raise ConfigError(source, prefix or "<root>", "expected a table")
        self.source = source
        self.table = table
        self.prefix = prefix
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted key of ``name``; a name that is no bare TOML key is shown quoted."""
        if not _PLAIN_NAME.match(name):
            name = toml_string(name)
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, message: str) -> ConfigError:
        return ConfigError(self.source, self.key(name), message)

    def has(self, name: str) -> bool:
        return name in self.table

    def _get(self, name: str, default: Any) -> Any:
        self._seen.add(name)
        if name in self.table:
            return self.table[name]
        if default is _REQUIRED:
            raise self.error(name, "missing required key")
        return default

    def number(
        self,
        name: str,
        default: Any = None,
        *,
        min: float | None = None,
        max: float | None = None,
        positive: bool = False,
        integer: bool = False,
    ) -> float:
        value = self._get(name, _REQUIRED if default is None else default)
        return self._check_number(name, value, min, max, positive, integer)

    def _check_number(self, name, value, lo, hi, positive, integer):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {type(value).__name__} {_show(value)}")
        if integer and not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        if isinstance(value, int) and not -(2**63) <= value < 2**63:
            bits = value.bit_length() + 1  # with the sign; str() may refuse so many digits
            raise self.error(name, f"TOML integers have 64 bits, got one of {bits} bits")
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value!r}")
        if positive and not value > 0:
            raise self.error(name, f"must be > 0, got {value!r}")
        if lo is not None and value < lo:
            raise self.error(name, f"must be >= {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise self.error(name, f"must be <= {hi}, got {value!r}")
        return int(value) if integer else float(value)

    def vector(
        self,
        name: str,
        length: int | None = None,
        default: Any = None,
        *,
        min: float | None = None,
        max: float | None = None,
        positive: bool = False,
    ) -> list[float]:
        """A list of numbers; a scalar is broadcast when ``length`` is given."""
        value = self._get(name, _REQUIRED if default is None else default)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and length is not None:
            value = [value] * length
        if not isinstance(value, list):
            raise self.error(name, f"expected a list of numbers, got {type(value).__name__}")
        if length is not None and len(value) != length:
            raise self.error(name, f"expected {length} numbers, got {len(value)}")
        return [
            self._check_number(f"{name}[{i + 1}]", v, min, max, positive, False)
            for i, v in enumerate(value)
        ]

    def string(self, name: str, default: Any = None, choices: Iterable[str] | None = None) -> str:
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {type(value).__name__} {_show(value)}")
        if choices is not None:
            options = list(choices)
            if value not in options:
                raise self.error(name, f"must be one of {', '.join(options)}; got {_show(value)}")
        return value

    def table_list(self, name: str, default: Any = None) -> list[Reader]:
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
            raise self.error(name, "expected an array of tables ([[...]])")
        return [Reader(self.source, v, self.key(f"{name}[{i + 1}]")) for i, v in enumerate(value)]

    def sub(self, name: str, required: bool = False) -> Reader:
        value = self._get(name, _REQUIRED if required else {})
        if not isinstance(value, Mapping):
            raise self.error(name, "expected a table")
        return Reader(self.source, value, self.key(name))

    def raw(self, name: str, default: Any = None) -> Any:
        return self._get(name, default)

    def done(self) -> None:
        unknown = [k for k in self.table if k not in self._seen]
        if unknown:
            known = ", ".join(sorted(self._seen))
            raise self.error(unknown[0], f"unknown key (known here: {known})")


def _show(value: Any, limit: int = 80) -> str:
    """``repr(value)`` for a message: shortened, and never failing on huge integers."""
    try:
        text = repr(value)
    except ValueError:  # more digits than sys.get_int_max_str_digits()
        text = f"<{type(value).__name__} too large to show>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


_REQUIRED = object()
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_-]+(\[\d+\])*\Z")  # a bare key, or one with [i]
