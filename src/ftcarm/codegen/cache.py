"""Where generated kernel modules live and how they are written and imported.

The folder ``kernels`` of the user's cache directory (``$FTCARM_CACHE_DIR``, else
``$XDG_CACHE_HOME/ftcarm`` or ``~/.cache/ftcarm``; :func:`kernels_dir`) holds each
generated module, named by a hash of everything its text and compiled code depend on
(:mod:`ftcarm.codegen.load`), and Numba caches it there like any module.
"""

from __future__ import annotations

import datetime
import functools
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import types
from pathlib import Path
from typing import Any

from ftcarm import feedback
from ftcarm.outdir import write_atomically


def cache_dir() -> Path:
    env = os.environ.get("FTCARM_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ftcarm"


def kernels_dir() -> Path:
    """Where the generated modules (and Numba's caches of them) live:
    ``$FTCARM_CACHE_DIR/kernels``, or, if that cannot be written, one fixed folder per
    user in the system's temporary folder (said once on stderr), reused by later runs."""
    return _usable_kernels_dir(str(cache_dir() / "kernels"))


def fallback_kernels_dir() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"ftcarm-{uid}" / "kernels"


@functools.lru_cache(maxsize=8)
def _usable_kernels_dir(wanted: str) -> Path:
    for d in (Path(wanted), fallback_kernels_dir()):
        try:
            d.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=d, prefix=".probe-"):
                pass
        except OSError:
            continue
        if d != Path(wanted):
            feedback.note(
                f"cannot write the kernel cache {wanted}; using {d} instead "
                "(set FTCARM_CACHE_DIR to a writable folder)"
            )
        return d
    raise OSError(f"no writable folder for the generated kernels ({wanted}, {d})")


def cache_summary() -> tuple[Path, int, int]:
    """``(folder, generated modules, bytes on disk including Numba's caches)``."""
    d = kernels_dir()
    if not d.is_dir():
        return d, 0, 0
    modules = len(list(d.glob("ftcarm_kernels_*.py"))) + len(list(d.glob("ftcarm_treedyn_*.py")))
    size = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
    return d, modules, size


def clear_cache() -> int:
    """Delete every generated module and its Numba cache; returns the files removed.

    The next run generates and compiles again (a cold start). Processes that have
    a module loaded keep working.
    """
    d = kernels_dir()
    if not d.is_dir():
        return 0
    count = sum(1 for f in d.rglob("*") if f.is_file())
    shutil.rmtree(d, ignore_errors=True)
    return count


def write_module(src: str, path: Path) -> Path:
    """Write a generated file atomically (concurrent processes never see half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)  # again: `clear_cache` may have removed it
    write_atomically(path, src)
    return path


def import_file(name: str, path: Path) -> types.ModuleType:
    """Import the generated file ``path`` as module ``name`` (in ``sys.modules``)."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------- the index

INDEX = "index.json"  # in the kernel folder: `ftcarm cache clear` removes it with the modules
MAX_RECORDS = 256  # records kept, the oldest dropped first (the file stays under ~100 kB)


def index_path() -> Path:
    return kernels_dir() / INDEX


def read_index() -> dict[str, dict[str, Any]]:
    """Module name -> what it was generated for (:func:`record`), oldest first; empty where
    there is no index or it cannot be read."""
    try:
        data = json.loads(index_path().read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    modules = data.get("modules") if isinstance(data, dict) else None
    if not isinstance(modules, dict):
        return {}
    return {str(k): v for k, v in modules.items() if isinstance(v, dict)}


def record(module: str, made_for: dict[str, Any]) -> None:
    """Write into the index what ``module`` (a file ``<module>.py`` of the kernel folder) was
    generated for, with ftcarm's version and the date; the index is rewritten atomically,
    keeps the records of modules still there, at most :data:`MAX_RECORDS`.

    Two processes generating at the same moment may each write the index without the
    other's new record: that module is then listed without one. A run never fails for the
    index: an error writing it is ignored."""
    folder = kernels_dir()
    records = {k: v for k, v in read_index().items()
               if k != module and (folder / f"{k}.py").exists()}  # fmt: skip
    now = datetime.datetime.now(datetime.timezone.utc)
    version = sys.modules["ftcarm"].__version__  # the package, imported before any module of it
    records[module] = {**made_for, "ftcarm": version,
                       "generated": now.isoformat(timespec="seconds")}  # fmt: skip
    kept = dict(list(records.items())[-MAX_RECORDS:])
    try:
        write_atomically(index_path(), json.dumps({"modules": kept}, indent=1) + "\n")
    except OSError:
        pass


def listing() -> list[tuple[str, dict[str, Any] | None]]:
    """The generated modules in the kernel folder with their records (None where the index
    has none): those with a record in the order they were generated, then the others."""
    folder = kernels_dir()
    if not folder.is_dir():
        return []
    names = sorted(p.stem for pattern in ("ftcarm_kernels_*.py", "ftcarm_treedyn_*.py")
                   for p in folder.glob(pattern))  # fmt: skip
    records = read_index()
    listed = [(k, v) for k, v in records.items() if k in set(names)]
    return listed + [(k, None) for k in names if k not in records]


def describe(rec: dict[str, Any] | None) -> str:
    """One line of what a module was generated for, from its record (:func:`record`)."""
    if rec is None:
        return "(no record: generated before the index was kept, or at once with another)"
    arm = f"{rec['arm']}: " if rec.get("arm") else ""
    what = [f"{rec.get('structure', '?')} arm of {rec.get('joints', '?')} joints"]
    if rec.get("module") == "tree dynamics":
        what.append("its plant dynamics")
    else:
        faults = rec.get("faults") or []
        lanes = rec.get("lanes", 1)
        what += [f"controller {rec.get('controller', '?')}",
                 f"faults {', '.join(faults)}" if faults else "no faults",
                 str(rec.get("integrator", "?")), f"{lanes} lane{'s' if lanes != 1 else ''}",
                 f"{rec.get('dynamics', '?')} dynamics"]  # fmt: skip
    when = str(rec.get("generated", "?"))[:10]
    return f"{arm}{'; '.join(what)} (ftcarm {rec.get('ftcarm', '?')}, {when})"
