"""Bounds on every size a file or flag sets, checked before anything is allocated.

Two budgets, both settings in the environment:

- ``FTCARM_MAX_MEMORY``: bytes that one command may allocate for logs, references,
  network weights and result tables (a number, or with a suffix ``K``, ``M``, ``G``,
  ``T``: ``FTCARM_MAX_MEMORY=40G``). Default: half of this machine's memory.
- ``FTCARM_MAX_RUN_SECONDS``: the estimated time of one simulation run. Default
  3600 s. The estimate is :func:`run_seconds`, a cost model measured on the
  project's 2-core machine (docs/performance.md), deliberately on the slow side.

Over a budget: a :class:`~ftcarm.errors.ConfigError` naming the file, the key, the
value, the limit and the variable that raises it.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from ftcarm.errors import ConfigError

MEMORY_ENV = "FTCARM_MAX_MEMORY"
SECONDS_ENV = "FTCARM_MAX_RUN_SECONDS"
DEFAULT_RUN_SECONDS = 3600.0

# Cost model of one run (s), from benchmarks/bench_sim.py on the 2-core AMD EPYC
# machine: a plant step of the 4-joint arm takes 0.75 us (~n^2 work), a network
# neuron 3.3 ns per joint and sample. Doubled, so that slower machines stay inside.
PLANT_STEP_S_PER_JOINT2 = 2 * 0.75e-6 / 16
NEURON_S_PER_JOINT = 2 * 3.3e-9
SAMPLE_S = 2 * 0.5e-6  # controller sample overhead besides the network

# Bytes per sample and joint held for one run: six logs, the reference's q, dq, ddq
# (computed twice on the way), t.
REFERENCE_BYTES_PER_SAMPLE_JOINT = 8 * (3 * 2 + 1)
LOG_BYTES_PER_SAMPLE_JOINT = 8 * 6 + REFERENCE_BYTES_PER_SAMPLE_JOINT
NEURON_BYTES_PER_JOINT = 8 * 6  # centres (2), weights (2 copies), H, workspace
RESULT_ROW_BYTES = 2048  # a sweep results row (about 60 float columns) and its bookkeeping

_SUFFIX = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def _physical_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8 * 2**30


def max_memory() -> int:
    """The memory budget in bytes (``FTCARM_MAX_MEMORY``, default half the machine's)."""
    text = os.environ.get(MEMORY_ENV, "").strip()
    if not text:
        return _physical_memory() // 2
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([KMGT]?)(?:i?B)?", text, flags=re.IGNORECASE)
    if m is None:
        raise ConfigError(MEMORY_ENV, "", f"expected bytes such as 8G or 500M, got {text!r}")
    return int(float(m.group(1)) * _SUFFIX[m.group(2).upper()])


def max_run_seconds() -> float:
    """The time budget of one run in seconds (``FTCARM_MAX_RUN_SECONDS``, default 3600)."""
    text = os.environ.get(SECONDS_ENV, "").strip()
    if not text:
        return DEFAULT_RUN_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise ConfigError(SECONDS_ENV, "", f"expected a number of seconds > 0, got {text!r}")
    return value


def _bytes(x: float) -> str:
    for unit, size in (("TB", 2**40), ("GB", 2**30), ("MB", 2**20), ("KB", 2**10)):
        if x >= size:
            return f"{x / size:.3g} {unit}"
    return f"{x:.0f} B"


@dataclass(frozen=True)
class RunSize:
    """The sizes of one run that its cost depends on."""

    samples: int
    joints: int
    substeps: int = 1
    neurons: int = 0

    def seconds(self) -> float:
        """Estimated run time (s) of :func:`ftcarm.simulate` (the cost model above)."""
        per_sample = (
            self.substeps * self.joints**2 * PLANT_STEP_S_PER_JOINT2
            + self.neurons * self.joints * NEURON_S_PER_JOINT
            + SAMPLE_S
        )
        return float(self.samples) * per_sample

    def bytes(self) -> float:
        """Memory (bytes) that one run's logs, reference and network take."""
        return (
            float(self.samples) * self.joints * LOG_BYTES_PER_SAMPLE_JOINT
            + float(self.neurons) * self.joints * NEURON_BYTES_PER_JOINT
        )


def within(size: RunSize, runs_held: int = 1) -> bool:
    """Whether a run of ``size`` (``runs_held`` kept at once) fits both budgets."""
    return size.bytes() * runs_held <= max_memory() and size.seconds() <= max_run_seconds()


def check_run(
    source: str, key: str, value: object, size: RunSize, runs_held: int = 1, run: str = ""
) -> None:
    """Raise a ConfigError on ``key`` if a run of ``size`` (``runs_held`` of them kept in
    memory at once) exceeds the time or the memory budget. The message gives every size
    of the run (``run``: which one, such as a controller's name)."""
    what = f"{run}: " if run else ""
    need = size.bytes() * runs_held
    have = max_memory()
    if need > have:
        held = f" for {runs_held} runs kept at once" if runs_held > 1 else ""
        raise ConfigError(
            source, key,
            f"{value!r} needs about {_bytes(need)} of memory{held} ({what}{size.samples:.4g} "
            f"samples x {size.joints} joints, {size.neurons} neurons); the limit is "
            f"{_bytes(have)} (set {MEMORY_ENV} to raise it)",
        )  # fmt: skip
    secs = size.seconds()
    limit = max_run_seconds()
    if secs > limit:
        raise ConfigError(
            source, key,
            f"{value!r} makes a run of about {secs:.3g} s ({what}{size.samples:.4g} samples x "
            f"{size.substeps} plant steps each, {size.joints} joints, {size.neurons} neurons); "
            f"the limit is {limit:g} s per run (set {SECONDS_ENV} to raise it)",
        )  # fmt: skip


def check_reference(source: str, key: str, value: object, samples: int, joints: int) -> None:
    """Raise a ConfigError on ``key`` if the joint reference of ``samples`` samples alone
    exceeds the memory budget. A scenario computes it (for gains derived from the arm)
    while it is being read, before the sizes of its controllers are known: this checks
    what is then allocated, and :func:`check_run` the whole run once every size is known."""
    need = float(samples) * joints * REFERENCE_BYTES_PER_SAMPLE_JOINT
    have = max_memory()
    if need > have:
        raise ConfigError(
            source, key,
            f"{value!r} makes a reference of {samples:.4g} samples x {joints} joints, about "
            f"{_bytes(need)} of memory before the run itself; the limit is {_bytes(have)} "
            f"(set {MEMORY_ENV} to raise it)",
        )  # fmt: skip


def check_rows(source: str, key: str, runs: int, controllers: int) -> None:
    """Raise a ConfigError on ``key`` if a sweep of ``runs`` runs would not fit in memory."""
    need = float(runs) * max(controllers, 1) * RESULT_ROW_BYTES
    have = max_memory()
    if need > have:
        raise ConfigError(
            source, key,
            f"{runs} runs need about {_bytes(need)} of memory for their results; the limit is "
            f"{_bytes(have)}, about {int(have // (max(controllers, 1) * RESULT_ROW_BYTES))} runs "
            f"(set {MEMORY_ENV} to raise it, or split the sweep)",
        )  # fmt: skip
