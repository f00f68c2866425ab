"""One error type for bad input, so the CLI can print one line and exit 2."""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """Bad input in a data file (arm, scenario, sweep spec).

    ``source`` names the file (or a built-in name), ``key`` the offending key
    as a dotted path such as ``joints[2].mass``; ``str(err)`` is the one line
    the CLI prints.
    """

    def __init__(self, source: str | Path, key: str, message: str) -> None:
        self.source = str(source)
        self.key = key
        self.message = message
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        super().__init__(where + message)


class SimulationError(RuntimeError):
    """A run that could not be completed (diverged, non-finite state)."""
