"""What a component says about itself: one frozen spec per controller and per fault kind.

A component module declares its ``SPEC`` once (:class:`ControllerSpec`, :class:`FaultSpec`),
and everything else reads it through the registry (:func:`ftcarm.components.controller_spec`,
:func:`ftcarm.components.fault_spec`): the scenario reader, the docs (``ftcarm controller
show``), the names and colours of the tables and figures, the logged signals' CSV columns,
which signal is the estimate D̂ of the lumped uncertainty, the gain rule, the size budgets;
for a fault its effect, its order of application and the diagnosis signature it leaves.
:func:`check_controller` and :func:`check_fault` check a spec when the registry loads it
(a :class:`SpecError` naming the module and the field); :func:`check_registry` checks what
the specs must agree on together.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcarm.components.layout import Layout

ROLES = {
    "estimate": "the controller's estimate D̂ of the lumped uncertainty d (eq. 2)",
    "sliding": "the sliding variable s",
}
"""What a logged signal may stand for; each role is one signal name across the registry."""

TERMS = ("G", "MCG")
"""What a controller may need of the nominal arm each sample (docs/components.md)."""

EFFECTS = ("force", "actuator", "command", "sensor", "plant")
"""Where a fault kind acts (docs/components.md)."""

DIAGNOSIS_CLASSES = ("friction", "efficiency", "bias")
"""The signatures :mod:`ftcarm.analysis.diagnosis` fits to a residual (docs/diagnosis.md); a fault
kind's ``diagnosis`` is one of them, or empty for a kind that leaves none of them."""

COLOUR = re.compile(
    r"^(tab:(blue|orange|green|red|purple|brown|pink|gray|olive|cyan)|#[0-9a-fA-F]{6})$"
)
NAME = re.compile(r"^[a-z][a-z0-9_]*$")


class SpecError(ValueError):
    """A malformed component spec: ``module: field: what is wrong``."""

    def __init__(self, module: str, key: str, msg: str) -> None:
        super().__init__(f"{module}: SPEC.{key}: {msg}" if key else f"{module}: {msg}")


@dataclass(frozen=True)
class Signal:
    """A per-joint signal a controller logs each sample: its ``name`` (the log's name and CSV
    column stem, ``d_hat_Nm_j1``), its ``unit`` as column names write it (ASCII: ``Nm``,
    ``rad_s``), a one-line ``doc`` and its ``role`` (:data:`ROLES`; empty: none)."""

    name: str
    unit: str
    doc: str
    role: str = ""


@dataclass(frozen=True)
class ControllerLayout:
    """The three vectors a controller's compiled law reads and writes, each declared once
    (:class:`ftcarm.components.layout.Layout`): its packed ``params``, its ``state`` (the initial
    state is zero; the law reads the current one and writes the next) and its scratch ``work``.
    A field's neurons ``m`` are the state's (:meth:`neurons_from`): the params' where the
    state has none."""

    params: Layout
    state: Layout
    work: Layout

    @property
    def layouts(self) -> tuple[Layout, Layout, Layout]:
        return (self.params, self.state, self.work)

    def neurons_from(self) -> str:
        """Which vector the generated unpacking reads ``m`` off: ``"state"``, ``"params"``,
        or ``""`` where no field has neurons."""
        if self.state.has_neurons:
            return "state"
        return "params" if self.params.has_neurons else ""


PAPER_JOINTS = 4  # the paper arm's joints, for which the controllers' default gains are


def paper_defaults(name: str, params: type, gains: Sequence[str]) -> Callable[[int], Any]:
    """Controller ``name``'s ``default_params`` when its defaults are gains for the paper arm:
    ``params()`` for its :data:`PAPER_JOINTS` joints; for any other arm a ValueError that
    names the ``gains`` to give (or to derive: ``gain_rule``)."""
    give = ", ".join(gains[:-1]) + f" and {gains[-1]}" if len(gains) > 1 else gains[0]

    def default_params(n: int) -> Any:
        if n != PAPER_JOINTS:
            raise ValueError(f"{name} has default gains for the {PAPER_JOINTS}-joint paper "
                             f"arm only; give {give} for this {n}-joint arm")  # fmt: skip
        return params()

    default_params.__doc__ = f"{params.__name__}() for the paper arm ({PAPER_JOINTS} joints)."
    return default_params


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """Everything about one controller (docs/components.md, "A controller").

    ``step`` is the compiled law; it reads its parameters, state and scratch as named views
    of the vectors ``layout`` declares (:class:`ControllerLayout`), unpacked by generated
    code (:mod:`ftcarm.codegen.assemble`); ``pack`` gives ``params``' values by field name
    (:meth:`packed`: the flat vector); the initial state is zero, sized by the neurons
    (:meth:`initial_state`); ``state`` says in words what the state holds;
    ``gain_rule`` derives ``rule_keys`` for any arm (:mod:`ftcarm.components.controllers.rules`);
    ``size_key`` is the dotted parameter that sets its network's neurons (the run-size
    budgets of :mod:`ftcarm.limits`); ``label`` and ``colour`` are how tables and figures
    show it (empty: its name, a spare colour); ``paper_rmse_deg`` its row of the paper's
    Table 2, if it is one of the paper's controllers.
    """

    name: str
    summary: str
    equations: str
    params: type
    default_params: Callable[[int], Any]
    terms: str
    step: Callable[..., Any]
    layout: ControllerLayout
    pack: Callable[..., Any]
    signals: tuple[Signal, ...] = ()
    state: str = "none"
    gain_rule: Callable[[Any], Any] | None = None
    rule_keys: tuple[str, ...] = ()
    size_key: str = ""
    label: str = ""
    colour: str = ""
    paper_rmse_deg: tuple[float, ...] | None = None

    @property
    def display(self) -> str:
        """Its name in tables and figures: the label, or the name."""
        return self.label or self.name

    @property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals)

    def role(self, role: str) -> str | None:
        """The name of its signal with ``role`` (:data:`ROLES`), None without one."""
        return next((s.name for s in self.signals if s.role == role), None)

    def neurons(self, params: Any) -> int:
        """The neurons ``params`` set (``size_key``; 0 without a network)."""
        obj = params
        for key in self.size_key.split(".") if self.size_key else ():
            obj = getattr(obj, field_name(obj, key)) if obj is not None else None
        return int(obj) if self.size_key and obj is not None else 0

    def packed(self, params: Any, ctx: Any) -> np.ndarray:
        """``params`` as the flat vector the law reads (``layout.params``, from :attr:`pack`)."""
        return self.layout.params.pack(self.pack(params, ctx), ctx.n)

    def initial_state(self, params: Any, ctx: Any) -> np.ndarray:
        """The initial state, flat: zero, of ``layout.state``'s size for ``params``' neurons."""
        return self.layout.state.zeros(ctx.n, self.neurons(params))

    def state_view(self, x: np.ndarray, n: int) -> np.ndarray:
        """The state as a person reads it: a state of one field in that field's shape (Ŵ as
        (m, n) for smc_rbf), any other flat."""
        fields = self.layout.state.fields
        if len(fields) != 1:
            return x
        return x.reshape(fields[0].dims(n, self.layout.state.neurons(x.size, n)))


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """Everything about one fault kind (docs/components.md, "A fault kind").

    ``effect`` (:data:`EFFECTS`) says where ``law`` acts (None for ``"plant"``: the loop
    switches to a loaded arm); ``levels`` are the per-joint fields the law reads, in order;
    ``scaled`` the fields ``faults.KIND.scale`` multiplies; ``state`` the floats of memory per
    instance and joint; ``timed``: its law also takes the instance's age ``t - onset`` (s),
    for a fault that evolves while it acts (gear wear); ``order`` its place among the kinds
    (the loop applies the kinds of an effect in increasing order: the registry lists them
    so); ``diagnosis`` the signature class it leaves (:data:`DIAGNOSIS_CLASSES`, empty:
    none); ``mark`` how a person reads an instance in figures (None: its kind);
    ``at_most_one``: a scenario holds one instance at most.
    """

    name: str
    summary: str
    equations: str
    params: type
    effect: str
    order: int
    law: Callable[..., Any] | None = None
    levels: tuple[str, ...] = ()
    scaled: tuple[str, ...] = ()
    state: int = 0
    timed: bool = False
    diagnosis: str = ""
    mark: Callable[[Any], str] | None = None
    at_most_one: bool = False

    def label(self, fault: Any) -> str:
        """How figures name instance ``fault``: ``mark(fault)``, or the kind."""
        return self.mark(fault) if self.mark is not None else self.name


def field_name(obj: Any, key: str) -> str:
    """The field of dataclass ``obj`` whose TOML key is ``key`` (``lambda`` -> ``lam``)."""
    for f in dataclasses.fields(obj):
        if (f.metadata.get("key") or f.name) == key:
            return f.name
    raise KeyError(key)


def _fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def _text(where: str, key: str, value: Any) -> None:
    if not isinstance(value, str) or not value.strip():
        raise SpecError(where, key, f"expected a non-empty text, got {value!r}")


def _common(where: str, spec: Any, name: str, cls: type) -> None:
    if not isinstance(spec, cls):
        raise SpecError(where, "", f"SPEC must be a {cls.__name__}, got {type(spec).__name__}")
    if spec.name != name:
        raise SpecError(where, "name", f"{spec.name!r}, but the registry lists it as {name!r}")
    if not NAME.match(name):
        raise SpecError(where, "name", f"{name!r} is not a lower-case identifier")
    _text(where, "summary", spec.summary)
    _text(where, "equations", spec.equations)
    if not (isinstance(spec.params, type) and dataclasses.is_dataclass(spec.params)):
        raise SpecError(where, "params", f"expected a parameter dataclass, got {spec.params!r}")


def check_controller(where: str, name: str, spec: Any) -> ControllerSpec:
    """``spec`` if it is a well-formed controller spec registered as ``name``; else a
    :class:`SpecError` naming ``where`` (its module) and the field."""
    _common(where, spec, name, ControllerSpec)
    for key in ("default_params", "step", "pack"):
        if not callable(getattr(spec, key)):
            raise SpecError(where, key, "expected a function")
    _check_layout(where, spec.layout)
    if spec.terms not in TERMS:
        raise SpecError(where, "terms", f"expected one of {', '.join(TERMS)}, got {spec.terms!r}")
    seen: set[str] = set()
    roles: set[str] = set()
    for s in spec.signals:
        if not isinstance(s, Signal):
            raise SpecError(where, "signals", f"expected Signal entries, got {s!r}")
        if not NAME.match(s.name) or s.name in seen:
            raise SpecError(where, "signals", f"{s.name!r}: not an identifier, or given twice")
        if s.role and (s.role not in ROLES or s.role in roles):
            raise SpecError(where, "signals", f"{s.name!r}: role {s.role!r} unknown or given "
                            f"twice (roles: {', '.join(ROLES)})")  # fmt: skip
        _text(where, f"signals[{s.name}].unit", s.unit)
        seen.add(s.name)
        roles.add(s.role)
    _text(where, "state", spec.state)
    if (spec.gain_rule is None) != (not spec.rule_keys):
        raise SpecError(where, "rule_keys", "a gain rule and the keys it sets come together")
    if spec.gain_rule is not None and not callable(spec.gain_rule):
        raise SpecError(where, "gain_rule", "expected a function")
    if spec.colour and not COLOUR.match(spec.colour):
        raise SpecError(where, "colour", f"expected tab:NAME or #rrggbb, got {spec.colour!r}")
    if spec.paper_rmse_deg is not None and not all(
        isinstance(x, float) and x > 0 for x in spec.paper_rmse_deg
    ):
        raise SpecError(where, "paper_rmse_deg", "expected positive floats, one per joint")
    return spec


def _check_layout(where: str, layout: Any) -> None:
    if not isinstance(layout, ControllerLayout):
        raise SpecError(where, "layout", f"expected a ControllerLayout, got {layout!r}")
    for key, lay in zip(("params", "state", "work"), layout.layouts, strict=True):
        if not isinstance(lay, Layout):
            raise SpecError(where, f"layout.{key}", f"expected a Layout, got {lay!r}")
        if key != "params" and not lay.writable:
            raise SpecError(where, f"layout.{key}", "the law writes it: declare it writable")
    names = [lay.name for lay in layout.layouts]
    if len(set(names)) != 3:
        raise SpecError(where, "layout", f"three layouts of one name: {names}")
    if layout.work.has_neurons and not layout.neurons_from():
        raise SpecError(where, "layout.work", "neurons m, but neither params nor state has any")


def check_fault(where: str, name: str, spec: Any) -> FaultSpec:
    """``spec`` if it is a well-formed fault spec registered as ``name``; else a
    :class:`SpecError` naming ``where`` (its module) and the field."""
    _common(where, spec, name, FaultSpec)
    if spec.effect not in EFFECTS:
        raise SpecError(where, "effect", f"expected one of {', '.join(EFFECTS)}, "
                        f"got {spec.effect!r}")  # fmt: skip
    if (spec.law is None) != (spec.effect == "plant"):
        raise SpecError(where, "law", "every effect but 'plant' has a compiled law")
    if getattr(spec.params, "kind", None) != name:
        raise SpecError(where, "params", f"{spec.params.__name__}.kind must be {name!r}")
    fields = _fields(spec.params)
    for key in ("levels", "scaled"):  # a level may be a property (encoder_noise's stream)
        bad = [f for f in getattr(spec, key) if f not in fields and not hasattr(spec.params, f)]
        if bad:
            raise SpecError(where, key, f"not fields of {spec.params.__name__}: {', '.join(bad)}")
    if spec.law is not None:  # its first parameters are its levels, by name
        law = getattr(spec.law, "py_func", spec.law)
        first = law.__code__.co_varnames[: len(spec.levels)]
        if first != spec.levels:
            raise SpecError(where, "law", f"its first parameters {first} must be its levels "
                            f"{spec.levels}, in order")  # fmt: skip
    if not isinstance(spec.state, int) or spec.state < 0:
        raise SpecError(where, "state", f"expected a count >= 0, got {spec.state!r}")
    if spec.state and spec.effect == "force":
        raise SpecError(where, "state", "a force law has no state")
    if not isinstance(spec.timed, bool):
        raise SpecError(where, "timed", f"expected true or false, got {spec.timed!r}")
    if spec.timed and spec.effect in ("force", "plant"):
        raise SpecError(where, "timed", f"a {spec.effect} fault has no timed law (the "
                        "integrator's stages pass no time to a force law)")  # fmt: skip
    if not isinstance(spec.order, int) or isinstance(spec.order, bool):
        raise SpecError(where, "order", f"expected an integer, got {spec.order!r}")
    if spec.diagnosis and spec.diagnosis not in DIAGNOSIS_CLASSES:
        raise SpecError(where, "diagnosis", f"expected one of {', '.join(DIAGNOSIS_CLASSES)} "
                        f"or nothing, got {spec.diagnosis!r}")  # fmt: skip
    return spec


def check_registry(controllers: Sequence[ControllerSpec], faults: Sequence[FaultSpec]) -> None:
    """What the specs must agree on together: a signal name has one unit and one role in
    every controller that logs it, a role has one signal name (the CSV's ``d_hat`` columns
    are every controller's D̂), and the fault kinds are listed in their order of
    application (the loop applies them in registry order)."""
    unit: dict[str, tuple[str, str, str]] = {}
    by_role: dict[str, tuple[str, str]] = {}
    for c in controllers:
        for s in c.signals:
            u, r, first = unit.setdefault(s.name, (s.unit, s.role, c.name))
            if (u, r) != (s.unit, s.role):
                raise SpecError(c.name, f"signals[{s.name}]", f"unit {s.unit!r} and role "
                                f"{s.role!r}, but {first} logs it in {u!r} as {r!r}")  # fmt: skip
            if s.role:
                name, first = by_role.setdefault(s.role, (s.name, c.name))
                if name != s.name:
                    raise SpecError(c.name, f"signals[{s.name}]", f"role {s.role!r} is "
                                    f"{name!r} in {first}: one name per role")  # fmt: skip
    for a, b in itertools.pairwise(faults):
        if b.order <= a.order:
            msg = f"{b.order} but listed after {a.name!r} (order {a.order}): the registry lists"
            raise SpecError(b.name, "order", msg + " the kinds by their order")
