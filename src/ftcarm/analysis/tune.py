"""``ftcarm tune``: a controller's gains tuned with Optuna against a stated objective.

The protocol (docs/comparison.md), the same for every controller so that their tuned
gains come from the same effort:

- **Search space**: one multiplier per tunable gain field of the controller (every
  numeric, non-integer field bounded below by 0 and not declared ``tune=False``, such as
  the RBF centres' ``spread``: per-joint gains scale together), drawn
  log-uniformly in :data:`SCALE_RANGE` around the gains the scenario gives it (its
  defaults, or its default-gain rule's). The first trial is the untuned gains (all 1).
- **Tuning draws**: ``draws`` fault scenarios from a sweep spec's parameter distributions
  (``paper-robustness`` for the paper scenario) at the spec's seed plus
  :data:`TUNE_SEED_OFFSET`, so they are independent of the spec's own (evaluation)
  draws; without a spec, the scenario itself.
- **Objective**: the mean over the draws of ``Σ_k w_k · m_k``, ``m_k`` a whole-run metric
  of docs/metrics.md averaged over the joints, the weights ``w_k`` from ``--objective``
  (default :data:`DEFAULT_OBJECTIVE`: RMSE in degrees plus 1e-4 per N·m/s of TV(τ),
  i.e. 0.5 for the paper SMC's ~5000 N·m/s of chattering); a draw that fails costs
  :data:`FAILED_COST`.
- **Sampler**: Optuna's TPE, seeded; the study lives in the output folder (``study.db``,
  SQLite) and a second call with the same settings continues it up to ``--trials``.

Writes ``tuned.toml`` (a ``[controllers.NAME]`` table with the best gains: paste it into
a scenario) and ``tune.json`` (the settings, every trial's objective, the best scales).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components, outdir
from ftcarm.analysis.sweep_load import load_sweep
from ftcarm.analysis.sweep_spec import canonical, run_scenario
from ftcarm.components.metrics import METRICS
from ftcarm.config.scenario import Scenario
from ftcarm.errors import ConfigError

SCALE_RANGE = (0.1, 10.0)
DEFAULT_OBJECTIVE = {"rmse_deg": 1.0, "tv_rate": 1e-4}
OBJECTIVE_KEYS = tuple(m.key for m in METRICS)
FAILED_COST = 1e3
TUNE_SEED_OFFSET = 1_000_003
MAX_TRIALS = 100_000
MAX_DRAWS = 10_000
STUDY = "study.db"
OUTPUTS = (STUDY, "tuned.toml", "tune.json")
INSTALL_HINT = "tuning needs Optuna: pip install 'ftcarm[tune]'"


def parse_objective(text: str | None) -> dict[str, float]:
    """``"rmse_deg=1,tv_rate=1e-4"`` as weights by metric; refused with one line, naming
    ``--objective``, for an unknown metric or a weight that is negative or not a number."""
    if text is None:
        return dict(DEFAULT_OBJECTIVE)
    weights: dict[str, float] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if key not in OBJECTIVE_KEYS:
            known = ", ".join(OBJECTIVE_KEYS)
            raise ConfigError("--objective", key, f"unknown metric; known: {known}")
        try:
            w = float(value) if sep else 1.0
        except ValueError:
            msg = f"weight {value.strip()!r} is not a number"
            raise ConfigError("--objective", key, msg) from None
        if not (math.isfinite(w) and w >= 0):
            raise ConfigError("--objective", key, f"weight must be finite and >= 0, got {w:g}")
        weights[key] = w
    if not any(weights.values()):
        raise ConfigError("--objective", "", "needs at least one metric with a weight > 0")
    return weights


def tunable(params: Any) -> list[str]:
    """The dotted paths of ``params``' tunable fields (module docstring)."""
    out = []
    for path, f in components.numeric_fields(params).items():
        md = f.metadata
        bounded = md["positive"] or (md["min"] is not None and md["min"] >= 0)
        if md["tune"] and bounded and not md["integer"]:
            out.append(path)
    return out


def scaled(params: Any, scales: dict[str, float]) -> Any:
    """``params`` with each field at a dotted path multiplied by its scale."""
    by_head: dict[str, dict[str, float]] = {}
    direct: dict[str, float] = {}
    for path, s in scales.items():
        head, _, rest = path.partition(".")
        if rest:
            by_head.setdefault(head, {})[rest] = s
        else:
            direct[head] = s
    changes = {}
    for f in dataclasses.fields(params):
        key = components.toml_key(f)
        v = getattr(params, f.name)
        if key in direct:
            changes[f.name] = tuple(x * direct[key] for x in v) if isinstance(v, tuple) \
                else v * direct[key]  # fmt: skip
        elif key in by_head and v is not None:
            changes[f.name] = scaled(v, by_head[key])
    return dataclasses.replace(params, **changes)


def tuning_draws(scenario: Scenario, controller: str, spec_name: str | None, draws: int,
                 ) -> list[Scenario]:  # fmt: skip
    """The tuning scenarios: ``draws`` runs of the sweep spec's distributions at its seed
    plus :data:`TUNE_SEED_OFFSET`, applied to ``scenario`` (or the scenario itself)."""
    only = dataclasses.replace(scenario, controllers={controller: scenario.controllers[controller]})
    if spec_name is None:
        return [only]
    spec = load_sweep(spec_name)
    spec = spec.replace(base=only, controllers=(controller,), seed=spec.seed + TUNE_SEED_OFFSET)
    return [
        dataclasses.replace(run_scenario(spec, i), name=f"{scenario.name}-tune#{i}")
        for i in range(draws)
    ]


def cost(results: list[Any], weights: dict[str, float]) -> float:
    """The objective over the draws' results (module docstring)."""
    total = 0.0
    for res in results:
        if not res.success:
            total += FAILED_COST
            continue
        m = res.metrics()["overall"]
        for key, w in weights.items():
            if w:
                values = m.get(key, [0.0] * res.q.shape[1])  # saturated: 0 without limits
                total += w * float(np.mean(values))
    return total / len(results)


@dataclasses.dataclass
class TuneResult:
    controller: str
    default_cost: float
    best_cost: float
    best_scales: dict[str, float]
    best_params: Any
    trials: int
    folder: Path


def _identity(scenario: Scenario, controller: str, spec: str | None, draws: int,
              weights: dict[str, float], seed: int) -> dict[str, Any]:  # fmt: skip
    from ftcarm import __version__

    return {"scenario": canonical(dataclasses.replace(scenario, controllers={
                controller: scenario.controllers[controller]})),
            "controller": controller, "spec": spec, "draws": draws, "objective": weights,
            "seed": seed, "scale_range": list(SCALE_RANGE), "ftcarm": __version__}  # fmt: skip


def _check_folder(folder: Path, identity: dict[str, Any], fresh: bool) -> None:
    """The folder must be free for a study, or hold this study (or ``fresh``: restart it)."""
    manifest = outdir.read_manifest(folder)
    owned = OUTPUTS if outdir.manifest_kind(manifest) == "tune" else ()
    outdir.prepare(folder, "tune", OUTPUTS, owned)
    if manifest and owned and manifest.get("identity") != identity:
        if not fresh:
            raise ConfigError(folder, "", "holds a study of other settings (scenario, controller, "
                              "draws, objective or seed); pass --fresh to discard it, or choose "
                              "another --out")  # fmt: skip
    if fresh:
        for name in OUTPUTS:
            (folder / name).unlink(missing_ok=True)
    text = json.dumps({"ftcarm": {"kind": "tune"}, "identity": identity,
                       "files": list(OUTPUTS)}, indent=2)  # fmt: skip
    outdir.write_atomically(folder / outdir.MANIFEST, text + "\n")


def tune(scenario: Scenario, controller: str, folder: Path, trials: int = 40, draws: int = 8,
         spec: str | None = None, weights: dict[str, float] | None = None, seed: int = 0,
         fresh: bool = False, progress: bool = True) -> TuneResult:  # fmt: skip
    """Tune ``controller`` on ``scenario`` (module docstring); resumable in ``folder``."""
    try:
        import optuna
    except ImportError:
        raise ConfigError("ftcarm tune", "", INSTALL_HINT) from None
    from ftcarm.feedback import Progress
    from ftcarm.sim.simulator import simulate_batch

    if controller not in scenario.controllers:
        known = ", ".join(scenario.controllers)
        raise ConfigError("--controller", controller, f"not in the scenario ({known})")
    if not 1 <= trials <= MAX_TRIALS:
        raise ConfigError("--trials", "", f"must be 1..{MAX_TRIALS}, got {trials}")
    if not 1 <= draws <= MAX_DRAWS:
        raise ConfigError("--draws", "", f"must be 1..{MAX_DRAWS}, got {draws}")
    weights = dict(DEFAULT_OBJECTIVE) if weights is None else weights
    base_params = scenario.controllers[controller]
    paths = tunable(base_params)
    if not paths:
        raise ConfigError("--controller", controller, "has no tunable gains")
    from ftcarm import limits
    from ftcarm.sim.run_inputs import run_size

    size = run_size(scenario, controller)  # every draw is held at once in a trial's batch
    limits.check_run("--draws", "", draws, size, runs_held=draws if spec else 1)
    scenarios = tuning_draws(scenario, controller, spec, draws if spec else 1)
    identity = _identity(scenario, controller, spec, len(scenarios), weights, seed)
    folder = Path(folder)
    _check_folder(folder, identity, fresh)

    def evaluate(params: Any) -> float:
        batch = [dataclasses.replace(s, controllers={controller: params}) for s in scenarios]
        return cost(simulate_batch(batch, controller), weights)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name="ftcarm", storage=f"sqlite:///{folder / STUDY}", load_if_exists=True,
        direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed),
    )  # fmt: skip
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not study.trials:
        study.enqueue_trial({p: 1.0 for p in paths})  # the untuned gains first

    def objective(trial: Any) -> float:
        scales = {p: trial.suggest_float(p, *SCALE_RANGE, log=True) for p in paths}
        return evaluate(scaled(base_params, scales))

    remaining = max(0, trials - len(done))
    start = time.monotonic()
    with Progress(trials, f"tune {controller}", unit="trial", enabled=progress) as bar:
        bar.set(len(done))
        if remaining:
            study.optimize(objective, n_trials=remaining,
                           callbacks=[lambda s, t: bar.update(1)])  # fmt: skip
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    first = min(complete, key=lambda t: t.number)
    best = study.best_trial
    best_params = scaled(base_params, {p: best.params[p] for p in paths})
    best_scales = {p: best.params[p] for p in paths}
    result = TuneResult(controller, float(first.value), float(best.value), best_scales,
                        best_params, len(complete), folder)  # fmt: skip
    _write(result, scenario, identity, complete, time.monotonic() - start)
    return result


def _write(result: TuneResult, scenario: Scenario, identity: dict[str, Any], complete: list,
           seconds: float) -> None:  # fmt: skip
    name = result.controller
    head = [
        f"# Tuned by `ftcarm tune {scenario.name} --controller {name}`: {result.trials} trials,",
        f"# {identity['draws']} tuning draws ({identity['spec'] or 'the scenario itself'}), "
        f"objective {identity['objective']}.",
        f"# Objective: untuned {result.default_cost:.6g}, tuned {result.best_cost:.6g}.",
        f"[controllers.{name}]",
    ]
    if result.best_params.kind != name:
        head.append("type = " + json.dumps(result.best_params.kind))
    lines = head + components.params_toml(result.best_params, f"controllers.{name}")
    outdir.write_atomically(result.folder / "tuned.toml", "\n".join(lines) + "\n")
    data = {"settings": identity, "untuned_cost": result.default_cost,
            "best_cost": result.best_cost, "best_scales": result.best_scales,
            "best_params": components.params_dict(result.best_params),
            "trials": [{"number": t.number, "cost": t.value, "scales": t.params}
                       for t in complete],
            "seconds_this_call": round(seconds, 3)}  # fmt: skip
    outdir.write_atomically(result.folder / "tune.json", json.dumps(data, indent=2) + "\n")
