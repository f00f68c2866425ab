"""What long work tells the user on stderr: one-line notes and progress.

On a terminal progress is a tqdm bar, shown only for work that lasts longer
than :data:`BAR_DELAY` seconds; otherwise (a log file, a pipe, CI) a plain line
every :data:`LINE_EVERY` seconds, and a last one when the work is done. The clock of
a :class:`Progress` runs only while the work itself does: a run's bar starts when its
compiled loop starts, not while its kernels compile (:meth:`Progress.start`,
:meth:`Progress.pause`). ``ftcarm --quiet`` (:func:`set_quiet`) silences both; errors
are printed regardless. Library callers get nothing unless they ask:
:func:`ftcarm.simulate` shows no progress by default.

One command says some things once (:func:`note_once`): the CLI runs each command
inside :func:`command`, and a note on a topic already given in this command (the one
line that says which kernels compile) is not given again.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import Any

BAR_DELAY = 1.0  # s of work before a bar appears on a terminal
LINE_EVERY = 10.0  # s between two plain progress lines when stderr is not a terminal

_quiet = False
_given: set[str] | None = None  # topics noted in the current command; None: outside one


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def quiet() -> bool:
    return _quiet


def note(message: str) -> None:
    """One line on stderr (``ftcarm: message``), unless quiet."""
    if not _quiet:
        print(f"ftcarm: {message}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def command() -> Iterator[None]:
    """``with command():`` one CLI command, inside which :func:`note_once` gives each
    topic once (the previous state comes back after: main() may run again in-process)."""
    global _given
    before, _given = _given, set()
    try:
        yield
    finally:
        _given = before


def note_once(topic: str, message: str) -> bool:
    """:func:`note` ``message``, unless a note on ``topic`` was given earlier in this
    command (:func:`command`; outside a command every call notes). Returns whether the
    topic is now said (also when quiet: quiet is not a reason to say it later)."""
    if _given is not None:
        if topic in _given:
            return False
        _given.add(topic)
    note(message)
    return True


class Progress:
    """Progress of ``total`` units of work: ``with Progress(total, "smc") as p: p.set(done)``.

    ``started=False``: the clock (and a terminal bar) waits for :meth:`start`, so that
    set-up before the work (compiling its kernels) is not counted as the work's time;
    :meth:`pause` stops the clock again until the next :meth:`start`.
    """

    def __init__(
        self, total: int, desc: str, unit: str = "sample", enabled: bool = True,
        started: bool = True,
    ) -> None:  # fmt: skip
        self.total = int(total)
        self.desc = desc
        self.unit = unit
        self.enabled = enabled and not _quiet and self.total > 0
        self.terminal = sys.stderr.isatty()  # a bar; else plain lines
        self.bar: Any = None
        self.count = 0
        self._ran = 0.0  # s the work ran before the current start
        self._since: float | None = None  # when the clock was last started; None: stopped
        self._paused_at = 0.0  # when it was last stopped
        self._last_line = 0.0  # work time of the last plain line
        self._line_count = 0  # units done at the last plain line
        self._lines = 0
        if started:
            self.start()

    def __enter__(self) -> Progress:
        return self

    @property
    def elapsed(self) -> float:
        """Seconds the work has run (the clock stopped between :meth:`pause` and
        :meth:`start`)."""
        now = time.monotonic()
        return self._ran + (now - self._since if self._since is not None else 0.0)

    def start(self) -> None:
        """Start (or restart after :meth:`pause`) the clock; a no-op while it runs."""
        if self._since is not None:
            return
        now = time.monotonic()
        paused, self._since = now - self._paused_at, now
        if not (self.enabled and self.terminal):
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total, desc=self.desc, unit=self.unit, file=sys.stderr,
                delay=BAR_DELAY, dynamic_ncols=True, unit_scale=True, initial=self.count,
            )  # fmt: skip
        else:  # the bar's elapsed time and rate leave out the pause
            self.bar.start_t += paused
            self.bar.last_print_t += paused

    def pause(self) -> None:
        """Stop the clock (work that is not the work: compiling the next kernels)."""
        if self._since is not None:
            self._paused_at = time.monotonic()
            self._ran += self._paused_at - self._since
            self._since = None

    def set(self, count: int) -> None:
        """Report ``count`` units done so far."""
        count = min(int(count), self.total)
        if not self.enabled or count <= self.count:
            return
        if self.bar is not None:
            self.bar.update(count - self.count)
        self.count = count
        if not self.terminal and self.elapsed - self._last_line >= LINE_EVERY:
            self._line()

    def update(self, n: int) -> None:
        self.set(self.count + n)

    def _line(self) -> None:
        elapsed = self.elapsed
        self._last_line = elapsed
        self._line_count = self.count
        self._lines += 1
        pct = 100.0 * self.count / self.total
        note(f"{self.desc}: {pct:.0f}% ({self.count} of {self.total} {self.unit}s, "
             f"{elapsed:.0f} s)")  # fmt: skip

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if self.bar is not None:
            self.bar.close()
        elif exc_type is None and self._lines and self.count > self._line_count:
            self._line()  # the plain lines end where the work ended, not 10 s before
