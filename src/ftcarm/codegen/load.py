"""The kernel modules of a run's parts, generated on first use, cached on disk and
loaded once per process (:func:`kernels`).

Each module is named by a hash of its parts and of the sources it is written from or
calls into (:func:`module_path`), so a warm process imports it without running SymPy and
a changed source never reuses an old file. ``FTCARM_CODEGEN=0`` selects the generic
kernels instead of generated dynamics (tests compare the two).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
import types
from importlib.metadata import version
from pathlib import Path
from typing import Any

from ftcarm import components
from ftcarm.codegen.assemble import Parts, law_module, module_source
from ftcarm.codegen.cache import import_file, kernels_dir, record, write_module
from ftcarm.codegen.structure import TreeStructure, model_structure
from ftcarm.codegen.tree_plant import tree_dynamics_name, tree_dynamics_source

_SOURCES = tuple(
    f"ftcarm.codegen.{m}"
    for m in (
        "structure",
        "graph",
        "emit",
        "symbolic",
        "tree_plant",
        "arm_terms",
        "fault_hooks",
        "provided",
        "rosenbrock",
        "lanes",
        "template",
        "assemble",
        "cache",
        "load",
    )
)
_SOURCES += (
    "ftcarm.codegen.integrators",
    "ftcarm.dynamics.dh",
    "ftcarm.dynamics.rnea",
    "ftcarm.dynamics.spatial",
    "ftcarm.model.kernel_data",
    "ftcarm.components.layout",
)
"""The modules a kernel module is written from or calls into, whatever its parts: their
sources are part of its name (read from their files: nothing is imported for it)."""

_MODULES: dict[tuple[Parts, bool], types.ModuleType] = {}


def kernels(parts: Parts) -> types.ModuleType:
    """The loop-kernel module written from ``parts`` (generated and cached on first use).

    Its entry points: ``run_chunk`` (runs in lockstep, one per lane; a single run is a
    chunk of one), ``controller_sample``, ``plant_sample`` and ``plant_hold`` (from Python).
    """
    key = (parts, parts.generated)  # FTCARM_CODEGEN=0 may change between calls
    mod = _MODULES.get(key)
    if mod is None:
        mod = _load(parts)
        _MODULES[key] = mod
    return mod


def controller_kernels(
    arm: Any,
    component: types.ModuleType,
    fault_kinds: tuple[str, ...] = (),
    integrator: str = "rosw2",
) -> types.ModuleType:
    """The module whose ``controller_sample`` runs ``component`` on ``arm`` from Python.

    The step does not depend on the fault kinds and the integrator; they name the module
    it is compiled in. A scenario's own (:func:`ftcarm.components.faults.kinds_present`, its
    integrator) make it the module a one-lane ``simulate`` of that scenario runs, where the
    plant is the nominal arm: one module fewer to generate and compile."""
    st = model_structure(arm)
    parts = Parts(st, st, law_module(component), fault_kinds, integrator, 1, made_for=arm.name)
    return kernels(parts)


def is_cached(fn: Any) -> bool:
    """Whether the compiled function ``fn`` has code: compiled in this process, or in
    Numba's on-disk cache (its index file: a private attribute, hence the guard)."""
    if fn.signatures:
        return True
    try:
        return os.path.exists(fn._cache._cache_file._index_path)
    except AttributeError:  # pragma: no cover - another Numba version
        return False


def module_path(parts: Parts) -> Path:
    """Where the generated module of ``parts`` is (or will be) written."""
    return kernels_dir() / f"ftcarm_kernels_{_key(parts)}.py"


def is_compiled(parts: Parts) -> bool:
    """Whether the module of ``parts`` is generated and its loop (``run_chunk``) compiled,
    in this process or in Numba's cache (:func:`is_cached`). A module not yet generated is
    not generated here (no SymPy): it is not compiled."""
    mod = _MODULES.get((parts, parts.generated))
    if mod is None:
        if not module_path(parts).exists():
            return False
        mod = kernels(parts)  # loads the file; compiles nothing
    return is_cached(mod.run_chunk)


def _key(parts: Parts) -> str:
    """Names the generated file by everything its text and its compiled code depend on:
    the parts, the sources of the modules it is written from or calls into (the loop
    template, this generator, the dynamics, the components), SymPy's version. A warm
    process finds the file without running SymPy, and a changed source never reuses an
    old file (Numba's cache of a function does not notice a change in a callee's module).
    """
    return _key_of(parts, parts.generated)


@functools.lru_cache(maxsize=64)
def _key_of(parts: Parts, generated: bool) -> str:
    """:func:`_key`, computed once per module and process (:func:`is_compiled` asks too)."""
    step = importlib.import_module(parts.controller).SPEC.step
    names = [*_SOURCES, parts.controller, step.__module__]
    names += [components.fault(k).__name__ for k in parts.faults]
    sources = tuple(_source(name) for name in names)
    # the modules' names too: Numba's cache records the loop's argument types by them
    key = (version("sympy"), repr(parts), generated, *names, *sources)
    return hashlib.sha256(repr(key).encode()).hexdigest()[:20]


@functools.cache
def _source(module: str) -> str:
    """The source of ``module``, read from its file."""
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    return Path(spec.origin).read_text(encoding="utf-8")


def _load(parts: Parts) -> types.ModuleType:
    name = f"ftcarm_kernels_{_key(parts)}"
    if name in sys.modules:
        return sys.modules[name]
    if parts.kind == "tree" and parts.generated:
        tree_dynamics_module(parts.plant, parts.made_for)  # the module imports it by name
    path = kernels_dir() / f"{name}.py"
    if not path.exists():  # said beforehand, with its compile (announce_compile)
        path = write_module(module_source(parts), path)
        record(name, parts.record())
    return import_file(name, path)


def tree_dynamics_module(st: TreeStructure, made_for: str = "") -> types.ModuleType:
    """The module of ``st``'s generated dynamics (:func:`tree_dynamics_source`), written
    to the kernel folder on first use (recorded in the index as generated for the arm
    ``made_for``) and loaded under :func:`tree_dynamics_name`."""
    name = tree_dynamics_name(st)
    if name in sys.modules:
        return sys.modules[name]
    path = kernels_dir() / f"{name}.py"
    if not path.exists():
        path = write_module(tree_dynamics_source(st), path)
        record(
            name, {"module": "tree dynamics", "arm": made_for, "structure": "tree", "joints": st.n}
        )
    return import_file(name, path)
