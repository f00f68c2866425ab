"""What compiling the kernels costs on this machine, measured, and the one line that says
a command is about to compile (:func:`announce_compile`).

Every module that a process generates and compiles records its time
(:func:`record_compile`, in ``compile-times.jsonl`` beside the kernel folder); the
estimate of a later compile is the median of its kind's last measurements
(:func:`compile_seconds`), or a default measured on the project's machine.
"""

from __future__ import annotations

import json
from pathlib import Path

from ftcarm import feedback
from ftcarm.codegen import Parts, is_compiled, kernels_dir
from ftcarm.outdir import write_atomically

COMPILE_TIMES = "compile-times.jsonl"  # beside the kernel folder: `ftcarm cache clear` keeps it
KEEP_TIMES = 5  # measurements kept per module kind and size; the estimate is their median
MAX_TIMES_BYTES = 16384  # the file is cut back to the kept measurements past this size
# The estimate before this machine has measured its own, kind: (joints, seconds to generate
# and compile one module, as record_compile measures them): medians of three isolated cold
# compiles (empty kernel and Numba caches; `simulate` or a 2-run `simulate_batch` of paper
# and ur5-faults, SMC) on the project's 2-core AMD EPYC VM, 2026-12-21, at load average
# 3-3.7 with a core free (wall = CPU time then); at load 7-9 from other work the same
# compiles took 1.5-3x as long (docs/performance.md). Kinds without a measurement take
# their generated counterpart's.
DEFAULT_COMPILE_SECONDS = {
    "dh": (4, 24.0),
    "dh-lanes": (4, 28.0),
    "tree": (6, 32.0),
    "tree-lanes": (6, 41.0),
}


def compile_kind(parts: Parts) -> tuple[str, int]:
    """What a module's compile time depends on most: its kind (``dh`` or ``tree``, then
    ``-generic`` for the generic dynamics, ``-lanes`` for a batch module) and its joints."""
    kind = parts.kind + ("" if parts.generated else "-generic")
    return kind + ("-lanes" if parts.lanes > 1 else ""), parts.plant.n


def compile_times_path() -> Path:
    return kernels_dir().parent / COMPILE_TIMES


def _stored_times() -> dict[str, list[float]]:
    """The kept measurements, ``"kind/joints" -> seconds`` (the last :data:`KEEP_TIMES`)."""
    try:
        lines = compile_times_path().read_text().splitlines()
    except OSError:
        return {}  # none yet: the defaults serve
    times: dict[str, list[float]] = {}
    for line in lines:
        try:
            entry = json.loads(line)
            times.setdefault(str(entry["kind"]), []).append(float(entry["seconds"]))
        except (ValueError, KeyError, TypeError):
            continue  # a line another version (or a crash) left
    return {kind: values[-KEEP_TIMES:] for kind, values in times.items()}


def record_compile(parts: Parts, seconds: float) -> None:
    """Keep a measured compile time of ``parts``' kind and size for later estimates
    (:func:`compile_seconds`). One line appended in one write, so that two processes
    compiling at once (``ftcarm.sim.ahead``) lose neither; the file is cut back to the kept
    measurements now and then. A cache folder that cannot be written keeps none."""

    def line(kind: str, seconds: float) -> str:
        return json.dumps({"kind": kind, "seconds": round(float(seconds), 2)}) + "\n"

    kind, n = compile_kind(parts)
    path = compile_times_path()
    try:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(line(f"{kind}/{n}", seconds))
        if path.stat().st_size > MAX_TIMES_BYTES:
            kept = sorted(_stored_times().items())
            write_atomically(path, "".join(line(k, x) for k, values in kept for x in values))
    except OSError:
        pass


def compile_seconds(parts: Parts) -> tuple[float, bool]:
    """``(seconds, measured)``: the estimated time to generate and compile the module of
    ``parts``. ``measured``: from this machine's own measurements (:func:`record_compile`;
    the median of the kind's nearest size, scaled by the joints), else from
    :data:`DEFAULT_COMPILE_SECONDS`."""
    kind, n = compile_kind(parts)
    sizes: dict[int, list[float]] = {}
    for key, values in _stored_times().items():
        k, _, m = key.rpartition("/")
        if k == kind and m.isdigit() and int(m) > 0 and values:
            sizes[int(m)] = values
    if sizes:
        m = min(sizes, key=lambda m: (abs(m - n), m))
        values = sorted(sizes[m])
        return values[len(values) // 2] * n / m, True
    default = (
        DEFAULT_COMPILE_SECONDS.get(kind) or DEFAULT_COMPILE_SECONDS[kind.replace("-generic", "")]
    )
    return default[1] * n / default[0], False


def _about(seconds: float) -> str:
    """A duration as an estimate is worth: whole seconds below 10 s, else to 5 s."""
    return f"{max(1, round(seconds))}" if seconds < 10 else f"{5 * round(seconds / 5):.0f}"


_ANNOUNCED: set[Parts] = set()  # modules said to compile in this process


def announce_compile(modules: list[tuple[Parts, list[str]]], arm: str, processes: int = 1) -> bool:
    """Say on stderr, in one line, what is about to compile: the modules of ``modules``
    (each with the controllers that run on it) that are neither compiled
    (:func:`is_compiled`) nor said before, for the arm named ``arm``, with the estimated
    time (:func:`compile_seconds`; ``processes``: compiled on so many cores at once). A
    command says it once (:func:`ftcarm.feedback.note_once`): a later module compiles
    without a second line. Returns whether any of ``modules`` is to be compiled."""
    todo = [(p, names) for p, names in modules if p not in _ANNOUNCED and not is_compiled(p)]
    if not todo:
        return False
    _ANNOUNCED.update(p for p, _ in todo)
    names = ", ".join(dict.fromkeys(name for _, ns in todo for name in ns))
    estimates = [compile_seconds(p) for p, _ in todo]
    secs = [s for s, _ in estimates]
    parallel = processes > 1 and len(secs) > 1
    total = max(max(secs), sum(secs) / min(processes, len(secs))) if parallel else sum(secs)
    where = " on this machine" if all(m for _, m in estimates) else ""
    how = f", in {min(processes, len(secs))} processes" if parallel else ""
    feedback.note_once(
        "compile",
        f"compiling the kernels of {names} for the {todo[0][0].plant.n}-joint arm {arm} "
        f"(about {_about(total)} s{where}{how}, once; cached in {kernels_dir()})",
    )
    return True
