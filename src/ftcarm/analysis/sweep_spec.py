"""What a sweep is: its spec (a base scenario, controllers, parameter distributions) and
what each of its runs is, from the spec and the run's index alone.

- :class:`SweepSpec` and the distributions :class:`Fixed`, :class:`Uniform`,
  :class:`LogUniform`, :class:`Grid` (read from TOML by :mod:`ftcarm.analysis.sweep_load`).
- :func:`run_parameters` and :func:`run_scenario`: run ``index``'s parameter values and
  scenario (docs/sweeps.md); :func:`phase_edges` and :func:`windows`: its metric phases.
- :func:`spec_identity` and :func:`canonical`: what the spec hash covers.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.components.faults import kinds_present
from ftcarm.components.metrics import METRICS, Phase
from ftcarm.config import paths
from ftcarm.config.scenario import Scenario

FORMAT = 3  # of the spec hash and the part files; bump when either changes meaning
# (3: per-joint columns end in _j<k>, rmse_deg_j1 for rmse_deg_1; a [draw]'s two phases)

# --------------------------------------------------------------------------- distributions


@dataclass(frozen=True)
class Fixed:
    """Always ``value``."""

    value: float

    def describe(self) -> str:
        return f"{self.value:g}"


@dataclass(frozen=True)
class Uniform:
    """``U(low, high)``."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def describe(self) -> str:
        return f"U({self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class LogUniform:
    """``exp(U(log low, log high))``: uniform in the logarithm, ``0 < low``."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))

    def describe(self) -> str:
        return f"logU({self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class Grid:
    """One of ``values``: grids combine as a Cartesian product, cycled over the runs."""

    values: tuple[float, ...]

    def describe(self) -> str:
        return "grid [" + ", ".join(f"{v:g}" for v in self.values) + "]"


Distribution = Fixed | Uniform | LogUniform | Grid
DISTRIBUTIONS = ("fixed", "uniform", "loguniform", "grid")


# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: a base scenario and how each run departs from it."""

    name: str
    base: Scenario
    controllers: tuple[str, ...]
    parameters: tuple[tuple[str, Distribution], ...]  # in file order (grids: slowest first)
    runs: int
    seed: int
    chunk: int | None = None  # runs per task; None: chosen from the work and the workers
    description: str = ""
    source: str = "<memory>"
    draw: Any = None  # ftcarm.analysis.fault_draw.FaultDraw: one fault drawn per run ([draw])
    # per controller, the diagnosis thresholds calibrated before the runs (not hashed:
    # derived from the rest; ftcarm.analysis.fault_draw)
    thresholds: Any = None

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.parameters)

    @property
    def grid_size(self) -> int:
        return math.prod(len(d.values) for _, d in self.parameters if isinstance(d, Grid))

    @property
    def n_joints(self) -> int:
        return self.base.arm.n

    @property
    def one_fault(self) -> bool:
        """Whether each run's phases are "before" and "after" its one fault (a ``[draw]``,
        whose runs have one acting fault at most, unless the base scenario fixes its
        ``[metrics] phases``): :func:`phase_edges`."""
        return self.draw is not None and self.base.phase_bounds is None

    @property
    def n_phases(self) -> int:
        """Metric phases in every run (:func:`phase_edges`): columns ``phase1`` .. ``phaseP``."""
        return 2 if self.one_fault else len(phase_edges(self.base)) - 1

    @functools.cached_property
    def hash(self) -> str:
        """16 hex digits of SHA-256 over what determines the results (:func:`spec_identity`)."""
        text = json.dumps(spec_identity(self), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> SweepSpec:
        return dataclasses.replace(self, **changes)


def named_controllers(spec: SweepSpec) -> tuple[str, ...]:
    """The spec's controllers that its base scenario has (not those of your own,
    ``module:attribute``, which have no parameters to sweep)."""
    return tuple(c for c in spec.controllers if c in spec.base.controllers)


def target(spec: SweepSpec, key: str) -> paths.Target:
    """Where parameter ``key`` of ``spec`` acts (:mod:`ftcarm.config.paths`)."""
    return paths.resolve(spec.source, key, spec.base, named_controllers(spec))


# --------------------------------------------------------------------------- runs


def run_parameters(spec: SweepSpec, index: int) -> dict[str, float]:
    """Parameter values of run ``index``; depends only on the spec and ``index``.

    Grids: the Cartesian product of every grid's values, in file order with the
    last grid varying fastest (like :func:`itertools.product`), cycled:
    run ``index`` takes combination ``index mod grid_size``. Random parameters:
    one draw from ``default_rng([seed, index, crc32(name)])``, so adding or
    reordering parameters leaves the other parameters' draws unchanged.
    """
    grids = [(n, d) for n, d in spec.parameters if isinstance(d, Grid)]
    combo: dict[str, float] = {}
    rest = index % spec.grid_size
    for name, d in reversed(grids):
        rest, pos = divmod(rest, len(d.values))
        combo[name] = d.values[pos]
    out: dict[str, float] = {}
    for name, d in spec.parameters:
        if isinstance(d, Fixed):
            out[name] = d.value
        elif isinstance(d, Grid):
            out[name] = combo[name]
        else:
            rng = np.random.default_rng([spec.seed, index, zlib.crc32(name.encode())])
            out[name] = d.draw(rng)
    return out


def run_scenario(spec: SweepSpec, index: int, params: dict[str, float] | None = None) -> Scenario:
    """The base scenario with run ``index``'s parameters applied (in file order), for the
    spec's controllers."""
    p = run_parameters(spec, index) if params is None else params
    # the named ones (with only your own, the base's first: a stepped run's kernel module)
    keep = named_controllers(spec) or tuple(spec.base.controllers)[:1]
    sc = dataclasses.replace(spec.base, controllers={c: spec.base.controllers[c] for c in keep})
    for key, value in p.items():
        sc = paths.apply(sc, target(spec, key), value, named_controllers(spec))
    if spec.draw is not None:
        from ftcarm.analysis.fault_draw import draw, faults_of

        drawn = draw(spec.draw, spec.seed, index, sc.arm.n)
        sc = dataclasses.replace(sc, faults=faults_of(spec.draw, drawn, sc.simulation.duration))
    return dataclasses.replace(sc, name=f"{spec.name}#{index}")


def phase_edges(sc: Scenario, one_fault: bool = False) -> list[float]:
    """Edges of the metric phases ``[0, t1), [t1, t2), ..., [t_last, T]`` (:func:`windows`).

    Like :meth:`Scenario.phases` but with a fixed count, so that every run has
    the same columns: one inner edge per fault kind present (in registry order), at its
    first instance's onset clipped to ``[0, T]``, in time order. Where the
    onsets are distinct and inside ``(0, T)`` the phases are exactly
    ``sc.phases()``; otherwise a window can be empty (its RMSE is NaN).
    ``one_fault`` (:attr:`SweepSpec.one_fault`, a ``[draw]``'s runs): one inner edge, at
    the onset of the run's acting fault (T in a fault-free run: its templates all start
    after the end), so phase 1 is before the fault and phase 2 after it.
    Fixed ``[metrics] phases`` in the base scenario are used as they are.
    """
    T = sc.simulation.duration
    if sc.phase_bounds is not None:
        return [0.0, *(b for b in sc.phase_bounds if 0.0 < b < T), T]
    if one_fault:
        return [0.0, min(max(min((f.onset for f in sc.faults), default=T), 0.0), T), T]
    inner = []
    for kind in kinds_present(sc.faults):
        onsets = [f.onset for f in sc.faults if f.kind == kind]
        if onsets:
            inner.append(min(max(onsets[0], 0.0), T))
    return [0.0, *sorted(inner), T]


def windows(edges: Sequence[float]) -> list[Phase | None]:
    """The phases between ``edges`` (:func:`phase_edges`, ending at T): ``[e_p, e_p+1)``, the
    one that ends at T with its last sample, ``[e_p, T]``; None for an empty one
    (``e_p = e_p+1``: onsets that coincide, an onset at 0 or at T, a fault that does not
    act in the run)."""
    T = edges[-1]
    return [Phase(a, b, closed=b >= T) if b > a else None for a, b in itertools.pairwise(edges)]


def spec_identity(spec: SweepSpec) -> dict[str, Any]:
    """What the spec hash covers: everything that changes a run's result, nothing else."""
    from ftcarm import __version__

    return {
        "format": FORMAT,
        "ftcarm": __version__,
        "scenario": canonical(spec.base),
        "controllers": list(spec.controllers),
        "metrics": [m.key for m in METRICS],  # a new metric is a new column: not resumed into
        "seed": spec.seed,
        "parameters": [[name, type(d).__name__, canonical(d)] for name, d in spec.parameters],
        **({"draw": canonical(spec.draw)} if spec.draw is not None else {}),
    }


_NOT_HASHED = {"name", "description", "source"}


def canonical(obj: Any) -> Any:
    """Plain JSON data for a scenario (dataclasses, tuples, arrays), labels left out."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"__type__": type(obj).__name__}
        for f in dataclasses.fields(obj):
            if f.init and f.name not in _NOT_HASHED:
                out[f.name] = canonical(getattr(obj, f.name))
        return out
    if isinstance(obj, dict):
        return {str(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return canonical(obj.tolist())
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    if isinstance(obj, (float, np.floating)):
        return repr(float(obj))  # exact, and inf/nan as text
    raise TypeError(f"cannot hash a {type(obj).__name__}")  # pragma: no cover
