"""What long work tells the user on stderr: one-line notes and progress.

On a terminal progress is a tqdm bar, shown only for work that lasts longer
than :data:`BAR_DELAY` seconds; otherwise (a log file, a pipe, CI) a plain line
every :data:`LINE_EVERY` seconds. ``ftcarm --quiet`` (:func:`set_quiet`)
silences both; errors are printed regardless. Library callers get nothing
unless they ask: :func:`ftcarm.simulate` shows no progress by default.
"""

from __future__ import annotations

import sys
import time
from typing import Any

BAR_DELAY = 1.0  # s of work before a bar appears on a terminal
LINE_EVERY = 10.0  # s between two plain progress lines when stderr is not a terminal

_quiet = False


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def quiet() -> bool:
    return _quiet


def note(message: str) -> None:
    """One line on stderr (``ftcarm: message``), unless quiet."""
    if not _quiet:
        print(f"ftcarm: {message}", file=sys.stderr, flush=True)


class Progress:
    """Progress of ``total`` units of work: ``with Progress(total, "smc") as p: p.set(done)``."""

    def __init__(self, total: int, desc: str, unit: str = "sample", enabled: bool = True) -> None:
        self.total = int(total)
        self.desc = desc
        self.unit = unit
        self.enabled = enabled and not _quiet and self.total > 0
        self.bar: Any = None
        self.count = 0
        self._start = time.monotonic()
        self._last_line = self._start
        if self.enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total, desc=desc, unit=unit, file=sys.stderr, delay=BAR_DELAY,
                dynamic_ncols=True, unit_scale=True,
            )  # fmt: skip

    def __enter__(self) -> Progress:
        return self

    def set(self, count: int) -> None:
        """Report ``count`` units done so far."""
        count = min(int(count), self.total)
        if not self.enabled or count <= self.count:
            return
        if self.bar is not None:
            self.bar.update(count - self.count)
        self.count = count
        now = time.monotonic()
        if self.bar is None and now - self._last_line >= LINE_EVERY:
            self._last_line = now
            pct = 100.0 * count / self.total
            elapsed = now - self._start
            note(f"{self.desc}: {pct:.0f}% ({count} of {self.total} {self.unit}s, {elapsed:.0f} s)")

    def update(self, n: int) -> None:
        self.set(self.count + n)

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.close()
