"""Results folders: ftcarm writes, replaces and deletes only the files it owns.

A folder that ftcarm writes results into holds ``manifest.json``, which marks
the folder as a run's or a sweep's and, for a run, lists every file it wrote
(and when). Those files are ftcarm's; everything else in the folder is the
user's and is never replaced, deleted, moved or hidden:

- A folder with other files in it is written into; the other files stay as
  they are. If one of them has the name of an output (a ``summary.json`` that
  no ftcarm run wrote), the run is refused with one line before anything is
  written.
- Outputs are written into a hidden staging folder inside the results folder
  (``.ftcarm-staging-<pid>-…``) and renamed into place one by one, the manifest
  last, when everything is written: a failed or interrupted run leaves the
  outputs of the last run as they were. A staging folder left by a process that
  was killed is removed by the next run into the same folder.
- A path that is a file, or that cannot be created or written, is one line
  naming the path (:class:`OutputError`, exit status 2 in the CLI).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from ftcarm.errors import ConfigError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: results folders are not locked
    fcntl = None  # type: ignore[assignment]

MANIFEST = "manifest.json"
STAGING_PREFIX = ".ftcarm-staging-"


class OutputError(ConfigError):
    """A results path that cannot be used: a file, unwritable, or holding someone else's files."""

    def __init__(self, path: str | Path, message: str) -> None:
        super().__init__(path, "", message)


def os_error(path: str | Path, exc: OSError) -> OutputError:
    """One line for an OS error on writing results: the path and the reason."""
    where = exc.filename or path
    return OutputError(where, f"cannot write: {exc.strerror or exc}")


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The folder's manifest, ``None`` if it has none (or there is no such folder); {} if it is
    unreadable or not ftcarm's."""
    path = folder / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def manifest_kind(manifest: dict[str, Any] | None) -> str | None:
    """``"run"``, ``"sweep"``, or None for a folder no ftcarm command has written."""
    if not manifest:
        return None
    if "spec_hash" in manifest:  # sweep manifests, since the first sweep format
        return "sweep"
    tool = manifest.get("ftcarm")
    return tool.get("kind") if isinstance(tool, dict) else None


def prepare(
    folder: Path, kind: str, outputs: Iterable[str], owned: Iterable[str] = (), create: bool = True
) -> None:
    """Make ``folder`` ready for ``kind``'s ``outputs``, or refuse with one line.

    ``owned``: names this folder's manifest says ftcarm wrote; an output whose name
    exists and is not owned is someone else's file, and the run is refused.
    ``create=False`` checks without creating anything (before a long run).
    """
    if folder.exists() and not folder.is_dir():
        raise OutputError(folder, "is a file, not a folder; choose another --out")
    if not folder.exists():
        if create:
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise os_error(folder, exc) from None
        else:
            parent = next(p for p in folder.absolute().parents if p.exists())
            if not parent.is_dir():
                raise OutputError(parent, "is a file, not a folder; choose another --out")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputError(parent, "cannot create the results folder: permission denied")
            return
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(folder, "cannot write: permission denied")
    manifest = read_manifest(folder)
    found = manifest_kind(manifest)
    if manifest is not None and found != kind:
        what = f"a {found}'s results folder" if found else f"a {MANIFEST} that ftcarm did not write"
        raise OutputError(folder, f"holds {what}; choose another --out for this {kind}")
    ours = set(owned)
    for name in outputs:
        if name not in ours and (folder / name).exists():
            raise OutputError(
                folder / name,
                "exists and was not written by ftcarm; move it or choose another --out "
                "(ftcarm never replaces files it does not own)",
            )
    clean_stale(folder)


_CLAIMED: set[Path] = set()  # folders this process holds (claim is re-entrant)


@contextlib.contextmanager
def claim(folder: Path) -> Iterator[None]:
    """Hold ``folder`` for this process while a command computes and writes its results:
    a second ftcarm command writing into the same folder at the same time is refused with
    one line at its start, instead of the last writer silently winning.

    The lock is an advisory ``flock`` on the folder itself (no file is created; the kernel
    drops it when the process ends, however it ends). A folder that does not exist yet is
    created for the lock and removed again, with the parents created for it, if nothing
    was written into it. Re-entrant within a process; a no-op where ``fcntl`` is missing
    (Windows).
    """
    folder = Path(folder)
    key = folder.absolute()
    if key in _CLAIMED:
        yield
        return
    if folder.exists() and not folder.is_dir():
        raise OutputError(folder, "is a file, not a folder; choose another --out")
    created = [p for p in [key, *key.parents] if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY)
    except OSError as exc:
        _remove_empty(created)
        raise os_error(folder, exc) from None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise OutputError(
                    folder, "another ftcarm command is writing results into this folder now; "
                    "wait for it to finish or choose another --out",
                ) from None  # fmt: skip
        _CLAIMED.add(key)
        try:
            yield
        finally:
            _CLAIMED.discard(key)
    finally:
        os.close(fd)  # releases the lock
        _remove_empty(created)


def _remove_empty(created: list[Path]) -> None:
    """Remove the folders a claim created (deepest first) that are still empty."""
    for p in created:
        try:
            p.rmdir()
        except OSError:
            return  # not empty (results were written), or gone: leave the rest


def clean_stale(folder: Path) -> None:
    """Remove staging folders and temporary files left here by processes no longer alive."""
    for p in folder.glob(f"{STAGING_PREFIX}*"):
        pid = p.name[len(STAGING_PREFIX) :].split("-", 1)[0]
        if pid.isdigit() and not alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - someone else's process
        return True
    return True


class Staging:
    """Files written beside their final place, then renamed into it.

    ``with Staging(folder) as st: write into st.path; st.commit(names)``; leaving
    the block without ``commit`` (an error, Ctrl-C) removes the staging folder
    and changes nothing in ``folder``.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        try:
            self.path = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=folder))
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.path, 0o777 & ~umask)  # mkdtemp makes it 0700; results are ordinary
        except OSError as exc:
            raise os_error(folder, exc) from None

    def __enter__(self) -> Staging:
        return self

    def commit(self, names: Iterable[str], manifest: dict[str, Any] | None = None) -> None:
        """Rename the staged ``names`` into the folder, then write ``manifest`` (if given)."""
        try:
            for name in names:
                os.replace(self.path / name, self.folder / name)
            if manifest is not None:
                tmp = self.path / MANIFEST
                tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
                os.replace(tmp, self.folder / MANIFEST)
        except OSError as exc:
            raise os_error(self.folder, exc) from None

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def run_manifest(previous: dict[str, Any] | None, written: Iterable[str]) -> dict[str, Any]:
    """A run folder's manifest: every file ftcarm wrote here, with the time of the run that
    wrote it. Files of earlier runs that this run did not rewrite stay listed (and on disk)."""
    from ftcarm import __version__

    now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    files = dict((previous or {}).get("files", {}))
    for name in written:
        files[name] = now
    return {"ftcarm": {"kind": "run", "version": __version__}, "files": dict(sorted(files.items()))}


def owned_files(manifest: dict[str, Any] | None) -> dict[str, str]:
    """The files a run's manifest says ftcarm wrote (name -> time of the run)."""
    return dict((manifest or {}).get("files", {}))


def check_run_outputs(folder: Path, outputs: Iterable[str]) -> None:
    """Refuse, before any work and creating nothing, what :func:`write_run_files` would."""
    prepare(folder, "run", outputs, owned_files(read_manifest(folder)), create=False)


def write_run_files(
    folder: Path, outputs: Iterable[str], write: Callable[[Path], object]
) -> list[str]:
    """Write a run's files into ``folder``: ``write(staging)`` puts them into a staging
    folder, then they are renamed in and listed in the manifest; returns their names.

    ``outputs``: every name ``write`` may write, checked against the user's files first.
    """
    with claim(folder):
        prev = read_manifest(folder)
        prepare(folder, "run", outputs, owned_files(prev))
        with Staging(folder) as st:
            try:
                write(st.path)
            except OSError as exc:
                raise os_error(folder, exc) from None
            written = sorted(p.name for p in st.path.iterdir())
            st.commit(written, run_manifest(prev, written))
    return written


TEMPORARY_MARK = ".tmp-"
TEMPORARY_NAME = re.compile(r"\.(?P<name>.+)\.tmp-(?P<pid>\d+)(?:\.\d+|\.png)?")
"""A temporary file of an output ``name``, by process ``pid`` (:func:`temporary_path`;
:func:`ftcarm.analysis.sweep_report.write_summary`'s ``.{name}.tmp-{pid}.png`` and ``…tmp-{pid}``):
a folder's owner can tell those of a process that was killed
(:meth:`ftcarm.analysis.sweep_store.Store.open`)."""


def temporary_path(path: Path) -> Path:
    """The temporary file beside ``path`` that this process and thread write it through,
    ``.{name}.tmp-{pid}.{thread}`` (:data:`TEMPORARY_NAME`)."""
    return path.with_name(f".{path.name}{TEMPORARY_MARK}{os.getpid()}.{threading.get_ident()}")


def replace_atomically(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` the file at :func:`temporary_path`, then rename it to ``path``: a reader
    never sees half a file; a failed write leaves the old one and no temporary (the error
    raised)."""
    tmp = temporary_path(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`replace_atomically`)."""
    replace_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
