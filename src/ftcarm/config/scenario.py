"""Scenarios as data: arm, reference, faults, controllers and gains, simulation settings, seed.

``load_scenario("paper" | path)`` reads and validates a TOML file; the paper
scenario ships built in (``ftcarm/scenarios/paper.toml``, printed by
``ftcarm scenario show paper``). Every error names the file and the key.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components, limits
from ftcarm.codegen.integrators import RENAMED, TABLEAUS, integrator_name
from ftcarm.components.controllers import RBFParams, rules
from ftcarm.components.faults import Fault
from ftcarm.components.metrics import Phase
from ftcarm.components.reference import (
    JOINT_KINDS,
    CosineLine,
    JointSine,
    Waypoints,
    check_limits,
    joint_reference,
)
from ftcarm.config.initial import Initial, read_initial
from ftcarm.config.scenario_data import scenario_table
from ftcarm.errors import ConfigError
from ftcarm.model.loader import OptionError, load_arm
from ftcarm.model.toml import Reader, builtin_names, expect_kind, is_file, parse, resolve
from ftcarm.model.tree import ArmModel
from ftcarm.sim.result import sample_count

ENGINES = ("builtin", "mujoco")  # [plant] engine: ftcarm.sim.simulator.simulate dispatches on it


@dataclass(frozen=True)
class Simulation:
    duration: float = 30.0  # s
    sample_time: float = 0.01  # Ts, s
    substeps: int = 10  # plant steps per hold interval (docs/integrator.md §6)
    integrator: str = (
        "rosw2"  # a name in ftcarm.codegen.integrators.TABLEAUS (an old one reads as its new)
    )
    max_speed: float = 100.0  # rad/s: faster is a diverged run
    max_error: float = 2 * np.pi  # rad: a larger tracking error is a diverged run

    def __post_init__(self) -> None:
        written = f'Simulation(integrator="{self.integrator}")'
        object.__setattr__(self, "integrator", integrator_name(self.integrator, written))


@dataclass(frozen=True)
class Scenario:
    name: str
    arm: ArmModel  # the controller's nominal model
    reference: CosineLine | JointSine | Waypoints
    faults: tuple[Fault, ...]
    controllers: dict[str, Any]  # name -> a controller component's parameters
    simulation: Simulation = Simulation()
    description: str = ""
    seed: int = 0
    mass_scale: float = 1.0  # plant masses and inertias relative to the nominal arm
    engine: str = (
        "builtin"  # the plant: "builtin" (ftcarm.codegen.template) or "mujoco" (docs/mujoco.md)
    )
    # per-joint actuator torque limits, N·m: the plant applies the command clipped to them
    # (None: no limit, as in the paper)
    torque_limit: tuple[float, ...] | None = None
    phase_bounds: tuple[float, ...] | None = None  # None: at the fault onsets
    source: str = "<memory>"
    # controller name -> the gain keys derived by ftcarm.components.controllers.rules, and the
    # rule's numbers (bandwidth, effective inertias) in words
    derived_gains: dict[str, tuple[str, ...]] = field(default_factory=dict)
    gain_rule: str = ""
    # name -> "module:attribute" ([controllers.NAME] object = ...; loaded where they run)
    own_controllers: dict[str, str] = field(default_factory=dict)
    initial: Initial = field(default_factory=Initial)  # [initial]: the start off the reference
    plant_arm: ArmModel = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant_arm", _scaled_arm(self.arm, self.mass_scale))

    def controller_params(self, name: str) -> Any:
        """The parameters of controller ``name``; a KeyError naming the ones it has."""
        if name not in self.controllers:
            known = ", ".join(self.controllers)
            raise KeyError(f"scenario {self.name!r} has no controller {name!r} (it has {known})")
        return self.controllers[name]

    def phases(self) -> tuple[Phase, ...]:
        """Metric windows: ``[0, t1), [t1, t2), ..., [t_last, T]``, at the fault onsets or
        at ``[metrics] phases``. Every window holds at least one controller sample: of two
        onsets with no sample between them (inside one sample interval) only the later one
        starts a window, since the samples after it see both faults (the file's own
        ``phases`` are refused at load in that case)."""
        T, ts = self.simulation.duration, self.simulation.sample_time
        if self.phase_bounds is not None:
            inner = [b for b in self.phase_bounds if 0.0 < b < T]
        else:
            inner = sorted({f.onset for f in self.faults if 0.0 < f.onset < T})
        edges = [0.0]
        for b in inner:
            if len(edges) > 1 and not has_sample(edges[-1], b, ts):
                edges[-1] = b
            else:
                edges.append(b)
        edges.append(T)
        return tuple(
            Phase(edges[i], edges[i + 1], closed=(i == len(edges) - 2))
            for i in range(len(edges) - 1)
        )

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` (field name -> value), validated and normalized as a file
        would be (a scalar given for a per-joint value is one per joint in the copy).

        ``sc.replace(mass_scale=1.2)``, ``sc.replace(simulation=dataclasses.replace(
        sc.simulation, substeps=40))``, ``sc.replace(faults=(...))``: the new scenario is
        checked by the scenario reader itself (its file form,
        :func:`~ftcarm.config.scenario_data.scenario_table`, read back), so a bad value is the
        :class:`~ftcarm.errors.ConfigError` a file with it would give, naming the key
        (``plant.mass_scale: must be > 0, got -1.0``); the reference is checked again for
        reachability when the arm, the reference or the simulation settings change. An
        unknown field name is a ConfigError too.
        """
        source = f"Scenario.replace on {self.source}"
        fields = {f.name for f in dataclasses.fields(self) if f.init}
        for key in changes:
            if key not in fields:
                known = ", ".join(sorted(fields))
                raise ConfigError(source, key, f"not a Scenario field (known: {known})")
        try:
            if "mass_scale" in changes:  # before the scaled plant arm is built
                plant = Reader(source, {"mass_scale": changes["mass_scale"]}, "plant")
                _check_plant(plant, changes.get("arm", self.arm),
                             plant.number("mass_scale", positive=True))  # fmt: skip
            new = dataclasses.replace(self, **changes)
            table = scenario_table(new, arm="<in memory>")
        except ConfigError:
            raise
        except (TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(source, next(iter(changes), ""), f"cannot be used: {exc}") from None
        recheck = bool({"arm", "reference", "simulation"} & set(changes))
        read = scenario_from_dict(table, source, arm=new.arm, check_reference=recheck)
        # The values as the reader made them (a scalar for a per-joint gain broadcast, ints
        # as floats), and what a file cannot say: the source, and which gains the rule
        # derived, for the controllers left as they were.
        kept = {c: keys for c, keys in new.derived_gains.items()
                if read.controllers.get(c) == self.controllers.get(c)}  # fmt: skip
        return dataclasses.replace(read, source=new.source, derived_gains=kept,
                                   gain_rule=new.gain_rule if kept else "")  # fmt: skip


def has_sample(t0: float, t1: float, ts: float) -> bool:
    """Whether a controller sample ``k Ts`` lies in ``[t0, t1)`` (with the half-sample
    tolerance of :meth:`ftcarm.components.metrics.Phase.mask`)."""
    eps = 1e-9 * max(1.0, abs(t0), abs(t1))
    first = math.ceil((t0 - eps) / ts) * ts  # the first sample at or after t0
    return first < t1 - eps


def _scaled_arm(arm: ArmModel, scale: float) -> ArmModel:
    """The arm with mass and inertia times ``scale`` (``mass_scale``'s plant), the rest kept."""
    return arm if scale == 1.0 else arm.scaled(scale)


def list_scenarios() -> list[str]:
    return builtin_names("scenarios")


def scenario_text(name_or_path: str | Path) -> str:
    return resolve(name_or_path, "scenarios")[1]


def load_scenario(name_or_path: str | Path = "paper") -> Scenario:
    """Load a scenario by built-in name or from a TOML path; validated."""
    source, text = resolve(name_or_path, "scenarios")
    base = Path(name_or_path).parent if not source.endswith("(built-in)") else None
    return scenario_from_dict(parse(source, text), source, base)


def scenario_from_dict(
    data: dict[str, Any], source: str, base: Path | None = None, *,
    arm: ArmModel | None = None, check_reference: bool = True,
) -> Scenario:  # fmt: skip
    """A scenario from a parsed TOML file (``base``: the folder its relative paths are
    in). ``arm``: an arm already in memory instead of loading the file's ``arm`` key
    (:meth:`Scenario.replace`); ``check_reference=False`` skips the reachability check of
    the reference (one already checked)."""
    expect_kind(source, data, "scenario")
    top = Reader(source, data)
    name = top.string("name")
    check_name(top, "name", name)
    description = top.string("description", "")
    seed = top.number("seed", 0, integer=True, min=0)
    if arm is None:
        arm = _load_arm_for(top, base)
    else:
        top.raw("arm")  # the table's arm key names the arm given (Scenario.replace)

    sim = _simulation(top.sub("simulation"))
    plant = top.sub("plant")
    mass_scale = plant.number("mass_scale", 1.0, positive=True)
    _check_plant(plant, arm, mass_scale)
    engine = plant.string("engine", "builtin", choices=list(ENGINES))
    torque_limit = _torque_limit(plant, arm)
    plant.done()
    reference = _reference(top.sub("reference"), arm)
    initial = read_initial(top.sub("initial"), arm.n, sim)
    fault_tables = top.table_list("faults", [])
    faults = tuple(read_fault(r, arm.n, sim.duration) for r in fault_tables)
    for kind in dict.fromkeys(f.kind for f in faults if components.fault_spec(f.kind).at_most_one):
        loads = [i for i, f in enumerate(faults) if f.kind == kind]
        if len(loads) > 1:
            raise top.error(f"faults[{loads[1] + 1}]", f"at most one {kind} fault per scenario")
    metrics = top.sub("metrics")
    bounds = None
    if metrics.has("phases"):
        bounds = tuple(metrics.vector("phases"))
        for i, b in enumerate(bounds):
            if not 0.0 < b < sim.duration:
                msg = f"{b:g} s is not inside the run (0, {sim.duration:g}) s"
                raise metrics.error(f"phases[{i + 1}]", msg)
            if i and not b > bounds[i - 1]:
                msg = f"phase boundaries must increase, got {b:g} s after {bounds[i - 1]:g} s"
                raise metrics.error(f"phases[{i + 1}]", msg)
            if i and not has_sample(bounds[i - 1], b, sim.sample_time):
                msg = (f"no controller sample in [{bounds[i - 1]:g}, {b:g}) s (Ts = "
                       f"{sim.sample_time:g} s): a phase needs at least one sample")  # fmt: skip
                raise metrics.error(f"phases[{i + 1}]", msg)
    metrics.done()
    ctrl_table = top.sub("controllers", required=True)
    controllers = {}
    derived: dict[str, tuple[str, ...]] = {}
    scale: list[rules.ArmScale] = []  # computed once, when a rule is needed

    def arm_scale() -> rules.ArmScale:
        if not scale:
            samples = sample_count(sim.duration, sim.sample_time)
            limits.check_reference(source, *_samples_key(sim), samples, arm.n)  # allocated next
            scale.append(_arm_scale(source, arm, reference, sim.duration, sim.sample_time))
        return scale[0]

    own: dict[str, str] = {}
    for cname in ctrl_table.table:
        sub = ctrl_table.sub(cname)
        if sub.has("object"):  # one of your own: module:attribute, loaded where it runs
            own[cname] = _own_controller(sub)
            continue
        controllers[cname], keys = _controller(sub, cname, arm, arm_scale)
        if keys:
            derived[cname] = keys
    ctrl_table.done()
    if not controllers:
        raise top.error("controllers", "at least one of ftcarm's controllers is needed"
                        + (" beside your own (to step them)" if own else ""))  # fmt: skip
    top.done()

    sc = Scenario(
        name=name, arm=arm, reference=reference, faults=faults, controllers=controllers,
        simulation=sim, description=description, seed=seed, mass_scale=mass_scale,
        engine=engine, torque_limit=torque_limit, phase_bounds=bounds, source=source,
        derived_gains=derived, gain_rule=scale[0].describe() if derived else "",
        own_controllers=own, initial=initial,
    )  # fmt: skip
    check_size(sc)
    if check_reference:
        _check_reachable(sc)
    return sc


NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def check_name(r: Reader, key: str, name: str) -> None:
    """A scenario's or sweep's ``name`` names its results folder: a safe slug, nothing that
    could lead outside ``results/`` (``..``, ``/``) or hide (a leading dot)."""
    if not NAME_PATTERN.fullmatch(name):
        raise r.error(
            key,
            f"{name!r} is not a valid name: 1-64 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit (it names the results folder)",
        )


def _samples_key(sim: Simulation) -> tuple[str, float]:
    """The key that sets the number of samples: the duration or the sample time, whichever
    is further from its default."""
    d = Simulation()
    if sim.duration / d.duration > d.sample_time / sim.sample_time:
        return "simulation.duration", sim.duration
    return "simulation.sample_time", sim.sample_time


def check_size(sc: Scenario) -> None:
    """Every size the scenario sets, against the memory and time budgets (:mod:`ftcarm.limits`),
    before a run is allocated: one check, once every size is known, of its largest run (the
    controller with the most neurons) with every other controller's logs held beside it. The
    key named is the substeps or the samples, or that controller's neurons if the run
    without its network would fit."""
    sim, d = sc.simulation, Simulation()
    samples = sample_count(sim.duration, sim.sample_time)
    held = len(sc.controllers)  # `ftcarm run` keeps every controller's logs
    sizes = {}
    for name, params in sc.controllers.items():
        m = components.controller_spec(params.kind).neurons(params)
        sizes[name] = limits.RunSize(samples, sc.arm.n, sim.substeps, m)
    name = max(sizes, key=lambda c: sizes[c].seconds())  # the first of equals
    size = sizes[name]
    key, value = ("simulation.substeps", sim.substeps) if sim.substeps > d.substeps else (
        _samples_key(sim))  # fmt: skip
    if size.neurons > RBFParams().neurons and limits.within(
        dataclasses.replace(size, neurons=0), held
    ):
        size_key = components.controller_spec(sc.controllers[name].kind).size_key
        key, value = f"controllers.{name}.{size_key}", size.neurons
    limits.check_run(sc.source, key, value, size, held, run=name)


def _load_arm_for(top: Reader, base: Path | None) -> ArmModel:
    """``arm = "NAME-or-PATH"``, or an ``[arm]`` table: ``file`` (the same), and for a URDF
    file ``base``, ``tip`` (link names) and ``lock = { JOINT = position }``
    (:func:`ftcarm.model.urdf.from_urdf`). A path is relative to the scenario file. What
    :func:`ftcarm.load_arm` returns."""
    r = top.sub("arm") if isinstance(top.raw("arm"), dict) else None
    options: dict[str, Any] = {}
    if r is None:
        file = top.string("arm", "paper")
    else:
        file = r.string("file")
        options = {k: r.string(k) for k in ("base", "tip") if r.has(k)}
        lock = r.sub("lock")
        if r.has("lock"):
            options["lock"] = {k: lock.number(k) for k in lock.table}
        r.done()
    target: str | Path = file
    if base is not None and not Path(file).is_absolute() and is_file(base / file):
        target = base / file
    try:
        return load_arm(target, **options)
    except OptionError as exc:  # a bad option: the scenario's key, the arm file in the message
        assert r is not None  # only an [arm] table has options
        at = r.sub("lock") if exc.option == "lock" else r
        msg = f"{exc.message} ({Path(exc.source).name})"
        raise at.error(exc.entry or exc.option, msg) from None
    except ConfigError as exc:
        if exc.key or is_file(Path(target)):  # an error inside the arm file names that file
            raise
        at, key = (top, "arm") if r is None else (r, "file")
        raise at.error(key, exc.message) from None


TORQUE_LIMIT_HELP = (
    'a number or one per joint (N·m, > 0), "arm" (the arm\'s own effort limits) or "none"'
)


def _torque_limit(r: Reader, arm: ArmModel) -> tuple[float, ...] | None:
    """``[plant] torque_limit``: the actuators' torque limits, or None (the default: the
    paper's plant has none)."""
    value = r.raw("torque_limit")  # read even when absent: a known key of [plant]
    if value is None:
        return None
    if isinstance(value, str):
        if value == "none":
            return None
        if value != "arm":
            raise r.error("torque_limit", f"expected {TORQUE_LIMIT_HELP}; got {value!r}")
        effort = arm.limits()["effort"]
        missing = [i + 1 for i in range(arm.n) if not np.isfinite(effort[i])]
        if missing:
            joints = ", ".join(map(str, missing))
            raise r.error("torque_limit", f'"arm": the arm gives no effort limit for joint(s) '
                          f"{joints}; give the limits as numbers")  # fmt: skip
        return tuple(float(x) for x in effort)
    if not isinstance(value, (int, float, list)) or isinstance(value, bool):
        raise r.error("torque_limit", f"expected {TORQUE_LIMIT_HELP}; got {type(value).__name__}")
    if not isinstance(value, list):
        return (r.number("torque_limit", positive=True),) * arm.n
    return tuple(r.vector("torque_limit", arm.n, positive=True))


def _check_plant(r: Reader, arm: ArmModel, mass_scale: float) -> None:
    """The scaled plant arm must be valid; the error names ``mass_scale``, not the arm file."""
    try:
        _scaled_arm(arm, mass_scale)
    except ConfigError as exc:
        msg = f"{mass_scale:g} makes the plant arm invalid ({exc.key}: {exc.message})"
        raise r.error("mass_scale", msg) from None


def _simulation(r: Reader) -> Simulation:
    d = Simulation()
    duration = r.number("duration", d.duration, positive=True)
    ts = r.number("sample_time", d.sample_time, positive=True)
    if ts > duration:
        raise r.error("sample_time", f"must not exceed the duration ({duration:g} s)")
    steps = duration / ts
    key = "duration" if duration / d.duration > d.sample_time / ts else "sample_time"
    if not steps < 1e15:  # far over any budget; round() and the checks below need a finite count
        raise r.error(key, f"duration / sample_time = {steps:.3g} samples is far too many")
    # the budgets: in check_size once every size is known (and check_reference before that)
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise r.error("sample_time", f"duration {duration:g} s is not a whole number of samples")
    sim = Simulation(
        duration=duration,
        sample_time=ts,
        substeps=r.number("substeps", d.substeps, integer=True, min=1),
        integrator=_integrator(r, d.integrator),
        max_speed=r.number("max_speed", d.max_speed, positive=True),
        max_error=r.number("max_error", d.max_error, positive=True),
    )
    r.done()
    return sim


def _integrator(r: Reader, default: str) -> str:
    """``integrator``: a name in :data:`~ftcarm.codegen.integrators.TABLEAUS`; an old name
    (:data:`~ftcarm.codegen.integrators.RENAMED`) reads as its new one, with a note naming the
    file."""
    old = r.raw("integrator")
    if isinstance(old, str) and old in RENAMED:
        return integrator_name(old, f'{r.source}: [{r.prefix}] integrator = "{old}"')
    return r.string("integrator", default, choices=list(TABLEAUS))


def _reference(r: Reader, arm: ArmModel) -> CosineLine | JointSine | Waypoints:
    """``[reference]``: ``kind = "cosine_line"`` (eq. 29, default for an arm read from DH
    (:attr:`~ftcarm.model.tree.ArmModel.default_reference`); the paper
    arm holds ``pitch``, any other arm of 3 or more joints reads ``posture``, ``q0`` and
    ``posture_gain``), ``"joint_sine"`` or ``"waypoints"`` (default for a tree arm); see
    :mod:`ftcarm.components.reference`."""
    kind = r.string("kind", arm.default_reference, choices=["cosine_line", *JOINT_KINDS])
    n = arm.n
    if kind == "joint_sine":
        sine = JointSine(
            center=tuple(r.vector("center", n, 0.0)),
            amplitude=tuple(r.vector("amplitude", n)),
            frequency=tuple(r.vector("frequency", n, min=0.0)),
            phase=tuple(r.vector("phase", n, 0.0)),
        )
        r.done()
        return sine
    if kind == "waypoints":
        times = r.vector("times", min=0.0)
        if not r.has("q"):
            raise r.error("q", "missing required key")
        rows = r.raw("q")
        if not isinstance(rows, list) or len(rows) != len(times) or not times:
            raise r.error("q", f"must be a list of {len(times)} joint vectors, one per time")
        q = []
        for k, row in enumerate(rows):
            if (not isinstance(row, list) or len(row) != n
                    or not all(isinstance(x, int | float) and not isinstance(x, bool)
                               and math.isfinite(x) for x in row)):  # fmt: skip
                raise r.error(f"q[{k + 1}]", f"must be {n} finite numbers (rad), one per joint")
            q.append(tuple(float(x) for x in row))
        for k in range(1, len(times)):
            if not times[k] > times[k - 1]:
                raise r.error(f"times[{k + 1}]", "waypoint times must increase")
        way = Waypoints(times=tuple(times), q=tuple(q))
        r.done()
        return way
    d = CosineLine()
    closed = arm.closed_form_ik
    if not closed and n < 3:
        raise r.error("kind", f"cosine_line needs at least 3 joints; {arm.name!r} has {n}")
    fields: dict[str, Any] = {}
    if closed:  # the paper arm: the tool pitch held, closed form
        fields["pitch"] = r.number("pitch", d.pitch)
    else:  # resolved rates with a null-space posture
        if r.number("pitch", 0.0) != 0.0:  # 0 is accepted: a resolved scenario writes it
            raise r.error("pitch", f"the tool pitch is held only by the paper arm's closed "
                          f"form; {arm.name!r} tracks the tool position alone")  # fmt: skip
        for key in ("posture", "q0"):
            if r.has(key):
                fields[key] = tuple(r.vector(key, n))
        fields["posture_gain"] = r.number("posture_gain", d.posture_gain, min=0.0)
    ref = CosineLine(
        center=tuple(r.vector("center", 3, list(d.center))),
        amplitude=tuple(r.vector("amplitude", 3, list(d.amplitude))),
        frequency=r.number("frequency", d.frequency, min=0.0),
        phase=r.number("phase", d.phase),
        **fields,
    )
    r.done()
    return ref


def read_fault(r: Reader, n: int, duration: float) -> Fault:
    """One ``[[faults]]`` entry: its kind's component reads and checks the rest."""
    kind = r.string("kind", choices=list(components.FAULTS))
    comp = components.fault(kind)
    fault = components.read_params(comp.Params, r, n, _fault_defaults(comp.Params))
    if fault.onset > duration:
        msg = (f"{fault.onset:g} s is after the end of the run ({duration:g} s): "
               "the fault would never act")  # fmt: skip
        raise r.error("onset", msg)
    return fault


def _fault_defaults(cls: type) -> Any:
    """An instance holding each field's default, None for the required ones (read_params'
    ``default``: a required key must then be present)."""
    values = {f.name: (None if f.default is dataclasses.MISSING else f.default)
              for f in dataclasses.fields(cls) if f.init}  # fmt: skip
    obj = object.__new__(cls)
    for k, v in values.items():
        object.__setattr__(obj, k, v)
    return obj


def _own_controller(r: Reader) -> str:
    """``object = "module:attribute"``: one of your own (docs/controllers.md), its form checked."""
    path = r.string("object")
    if not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*", path):
        raise r.error("object", f"expected module:attribute (my_ctrl:MyController), got {path!r}")
    r.done()
    return path


def _controller(r: Reader, name: str, arm: ArmModel, arm_scale: Any) -> tuple[Any, tuple[str, ...]]:
    """One ``[controllers.NAME]`` table: ``type`` (default: NAME) picks the component,
    which reads and checks the rest; also the gain keys derived by the default-gain rule
    (:mod:`ftcarm.components.controllers.rules`: an arm whose ``derive_gains`` is set, or any arm
    without default gains), for
    the keys the table leaves out."""
    n = arm.n
    kind = r.string("type", name if name in components.CONTROLLERS else None,
                    choices=list(components.CONTROLLERS))  # fmt: skip
    comp = components.controller(kind)
    keys: tuple[str, ...] = ()
    try:
        default = comp.default_params(n)
        use_rule = arm.derive_gains
    except ValueError as exc:  # no default gains for this arm: the rule, where it has one
        default = _fault_defaults(comp.Params)
        use_rule = True
        if not rules.rule_keys(kind) and not r.table:
            raise r.error("type", str(exc)) from None
    if use_rule and rules.rule_keys(kind):
        default = rules.derived_params(kind, arm_scale())
        keys = tuple(k for k in rules.rule_keys(kind) if not _has_key(r.table, k))
    return components.read_params(comp.Params, r, n, default), keys


def _has_key(table: dict, path: str) -> bool:
    """Whether TOML ``table`` sets the dotted key ``path`` (``rbf.gain``)."""
    head, _, rest = path.partition(".")
    if not rest:
        return head in table
    sub = table.get(head)
    return isinstance(sub, dict) and _has_key(sub, rest)


def _arm_scale(
    source: str, arm: ArmModel, reference: Any, duration: float, ts: float
) -> rules.ArmScale:
    """The default-gain rule's scale of ``arm`` along the reference."""
    _feasible_reference(source, arm, reference, duration, ts)
    return _arm_scale_cached(arm, reference, duration, ts)


# Both cached for the same arm object and settings (a scenario that Scenario.replace
# changed is read again with its own arm): a tree arm's reference by resolved rates and its
# M at every sample cost ~0.1 s each.
@functools.lru_cache(maxsize=4)
def _arm_scale_cached(arm: Any, reference: Any, duration: float, ts: float) -> rules.ArmScale:
    return rules.arm_scale(arm, _joint_reference(arm, reference, duration, ts).q, ts)


@functools.lru_cache(maxsize=4)
def _joint_reference(arm: Any, reference: Any, duration: float, ts: float) -> Any:
    t = np.arange(sample_count(duration, ts)) * ts
    jref = joint_reference(arm, reference, t)
    check_limits(arm, jref)
    return jref


def _check_reachable(sc: Scenario) -> None:
    """The reference must be reachable, away from singularities and inside the arm's joint
    limits at every sample."""
    _feasible_reference(sc.source, sc.arm, sc.reference, sc.simulation.duration,
                        sc.simulation.sample_time)  # fmt: skip


def _feasible_reference(source: str, arm: Any, reference: Any, duration: float, ts: float) -> Any:
    try:
        return _joint_reference(arm, reference, duration, ts)
    except (ValueError, ConfigError) as exc:
        msg = exc.message if isinstance(exc, ConfigError) else str(exc)
        raise ConfigError(source, "reference", f"trajectory not feasible: {msg}") from None
