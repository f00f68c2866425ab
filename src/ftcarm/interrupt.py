"""Ctrl-C for the ``ftcarm`` command: a KeyboardInterrupt where it can end the command
(:class:`Sigint`), also where Python or Numba would lose it. Imports nothing heavy: the
command installs it before it imports NumPy or Numba (:func:`ftcarm.cli.main`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C: a KeyboardInterrupt, or an error that one caused. Python
    3.11 wraps an exception raised while a class is created (in ``__set_name__``, during an
    import: seen in Numba's) in a RuntimeError whose cause is the KeyboardInterrupt."""
    seen = 0
    while exc is not None and seen < 16:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__, seen + 1  # type: ignore[assignment]
    return False


class Sigint:
    """The command's SIGINT handling: a KeyboardInterrupt, as Python's own, where it can
    end the command. Three places lose it, and there it is held back and sent again every
    :data:`RESEND_S` until it lands outside them:

    - while this thread compiles with Numba (holds its compiler lock; a first run compiles
      the functions the reference and the diagnosis call in the main thread): raised in
      there it is lost in a C callback or leaves a half-compiled function ("RuntimeError:
      no compiled object yet"). Said at once on stderr, since a compile takes seconds.
    - inside a callback Python cannot raise from (a weakref callback, ``__del__``, a
      ctypes callback): Python reports it as "Exception ignored" and the command would
      run on; :func:`sys.unraisablehook` catches it instead.
    - inside an import (:func:`_importing`): an imported module may catch what it becomes.
      The command's imports take well under a second each, so it stops within one.

    Installed only in the main thread, over Python's default handler (and where threads
    can be sent signals: POSIX); restored after."""

    RESEND_S = 0.05
    STALE_S = 0.2  # a resent SIGINT this soon after the held one was raised is that one's
    AGAIN_S = 1.5
    """A KeyboardInterrupt raised and still not ending the command this long after is
    raised again (every ``AGAIN_S``): some code swallowed it (seen twice in the fresh-clone
    suite: a SIGINT 0.1 s into the start-up, and the run went on to its end). Every
    ftcarm handler of a KeyboardInterrupt re-raises it and ends the command within a
    second (a kernel stopped, a pool terminated, a temporary file removed), so a second
    one only lands where the first was lost."""

    def __init__(self) -> None:
        self.lock = threading.RLock()  # RLock: the handler may run inside itself
        self.held = False
        self.raised_at = -1.0
        self.said = False
        self.before: Any = None
        self.hook_before: Any = None
        self.active = False
        self.watching = False

    def __enter__(self) -> Sigint:
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler
                and hasattr(signal, "pthread_kill")):  # fmt: skip
            self.before = signal.signal(signal.SIGINT, self)
            self.hook_before, sys.unraisablehook = sys.unraisablehook, self._unraisable
            self.active = True
        return self

    def __exit__(self, *exc: object) -> None:
        with self.lock:  # first: neither thread sends one once the handler is Python's again
            self.held = False  # ends the resending thread
            self.active = False  # and the watching one
        if self.before is not None:
            signal.signal(signal.SIGINT, self.before)
            sys.unraisablehook = self.hook_before

    def __call__(self, signum: int, frame: Any) -> None:
        with self.lock:
            compiling = _compiling()
            if compiling or _importing(frame):
                if compiling and not self.said:  # os.write: print() may be what this interrupted
                    self.said = True
                    os.write(2, b"ftcarm: interrupted; stopping when this compile ends\n")
                self._hold()
                return
            if self.held:
                self.held = False
                self.raised_at = time.monotonic()
            elif time.monotonic() - self.raised_at < self.STALE_S:
                return
            else:
                self.raised_at = time.monotonic()
            self._watch()
        raise KeyboardInterrupt

    def _unraisable(self, unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            self._hold()  # lost where it was raised: again, from outside
        else:
            self.hook_before(unraisable)

    def _hold(self) -> None:
        with self.lock:
            if not self.held:
                self.held = True
                threading.Thread(target=self._resend, name="ftcarm-sigint", daemon=True,
                                 args=(threading.main_thread().ident,)).start()  # fmt: skip

    def _watch(self) -> None:
        """Raise it again every :data:`AGAIN_S` while the command still runs."""
        if self.watching or not self.active:
            return
        self.watching = True
        threading.Thread(target=self._again, name="ftcarm-sigint-again", daemon=True,
                         args=(threading.main_thread().ident,)).start()  # fmt: skip

    def _again(self, main: int) -> None:
        while True:
            time.sleep(self.AGAIN_S)
            with self.lock:
                if not self.active:
                    self.watching = False
                    return
                if not self.held:  # (a held one is being resent already)
                    signal.pthread_kill(main, signal.SIGINT)

    def _resend(self, main: int) -> None:
        while True:
            time.sleep(self.RESEND_S)
            with self.lock:
                if not self.held:
                    return
                signal.pthread_kill(main, signal.SIGINT)  # wakes a blocking call too


def _importing(frame: Any) -> bool:
    """Whether ``frame`` runs inside an import (a module's top level). Raised there, a
    KeyboardInterrupt can be lost: Python 3.11 wraps one raised while a class is created
    (in ``__set_name__``) in a RuntimeError, which the importing code may catch and go on
    (seen importing Numba: the run then went to its end, Ctrl-C ignored)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _compiling() -> bool:
    """Whether this thread holds Numba's compiler lock (Numba not imported: no)."""
    lock = sys.modules.get("numba.core.compiler_lock")
    try:
        return lock is not None and bool(lock.global_compiler_lock.is_locked())
    except AttributeError:  # pragma: no cover - another Numba version
        return False
