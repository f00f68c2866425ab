"""A controller component as a step function with explicit state, from Python.

Every controller is used the same way::

    ctrl = make_controller("smc_rbf", arm)   # params: the component's Params; default its own
    state = ctrl.initial_state()
    tau, state, info = ctrl.step(t, q, dq, ref, state)

``ref`` is ``(qd, dqd, ddqd)``; ``info`` holds the controller's signals by name
(``d_hat`` and ``s`` for the sliding-mode ones). The step calls the same compiled law,
with the same nominal-arm terms, as the simulator's loop (the generated module of
:mod:`ftcarm.codegen`), so what a 1 kHz hardware loop would run is what the
simulations ran. ``ftcarm controller list`` prints every controller with its equations.
"""

from __future__ import annotations

import importlib
import re
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, components
from ftcarm.errors import ConfigError
from ftcarm.model.tree import ArmModel

Array = NDArray[np.float64]
_F64 = np.dtype(np.float64)


def arm_tuple(arm: ArmModel) -> tuple[Array, ...]:
    """The arm as the tuple the compiled kernels take (:meth:`ArmModel.kernel_arrays`)."""
    return arm.kernel_arrays()


@dataclass
class Controller:
    """A controller component on a nominal arm, as a step function with explicit state."""

    arm: ArmModel
    params: Any
    sample_time: float = 0.01
    q_range: tuple[Array, Array] | None = None
    seed: int = 0
    # the kernel module the step is compiled in (codegen.controller_kernels): a scenario's
    # fault kinds and integrator share the module its simulate runs
    fault_kinds: tuple[str, ...] = ()
    integrator: str = "rosw2"
    component: types.ModuleType = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.component = components.controller_of(self.params)
        ctx = components.Context(self.arm.n, self.q_range, self.seed, self.sample_time)
        spec = self.component.SPEC
        self.packed = spec.packed(self.params, ctx)
        self._x0 = spec.initial_state(self.params, ctx)
        self._nom = arm_tuple(self.arm)
        mod = codegen.controller_kernels(self.arm, self.component, self.fault_kinds,
                                         self.integrator)  # fmt: skip
        self._step = mod.controller_sample

    @property
    def name(self) -> str:
        return self.params.kind

    @property
    def signal_names(self) -> tuple[str, ...]:
        """The names of the signals :meth:`step` returns (its component's)."""
        return self.component.SPEC.signal_names

    def initial_state(self) -> Array:
        """The initial state, in the component's own shape (Ŵ as (m, n) for smc_rbf)."""
        return self.component.SPEC.state_view(self._x0.copy(), self.arm.n)

    def step(
        self, t: float, q: Any, dq: Any, ref: tuple[Any, Any, Any], state: Array
    ) -> tuple[Array, Array, dict[str, Array]]:
        """``(t, q, dq, (qd, dqd, ddqd), state) -> (tau, state_next, signals)``; no mutation.

        ``q``, ``dq`` and the reference's three vectors have shape (n,); ``state`` is what
        :meth:`initial_state` or the previous step returned. A wrong shape or a NaN or
        infinite value is a ValueError naming the argument (the compiled law would turn it
        into NaN torques without a word).
        """
        n = self.arm.n
        signals = self.component.SPEC.signal_names
        try:
            qd, dqd, ddqd = ref
        except (TypeError, ValueError):
            raise ValueError("ref: expected a tuple (qd, dqd, ddqd) of three vectors") from None
        shape = (n,)
        q, dq = _vector("q", q, shape), _vector("dq", dq, shape)
        qd, dqd, ddqd = (
            _vector("qd", qd, shape),
            _vector("dqd", dqd, shape),
            _vector("ddqd", ddqd, shape),
        )
        state = _vector("state", state, None)
        if state.size != self._x0.size:
            raise ValueError(f"state: expected {self._x0.size} values (initial_state()'s shape), "
                             f"got shape {state.shape}")  # fmt: skip
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"t: expected a number, got {type(t).__name__}") from None
        tau = np.empty(n)
        sig = np.empty((len(signals), n))
        x = state.ravel()
        x_next = np.empty_like(x)
        bad = self._step(self._nom, self.packed, x, float(self.sample_time), t, q, dq, qd, dqd,
                         ddqd, tau, x_next, sig)  # fmt: skip
        if bad:  # the compiled step found a non-finite input and computed nothing
            name = ("t", "q", "dq", "qd", "dqd", "ddqd", "state")[bad - 1]
            value = np.ravel((t, q, dq, qd, dqd, ddqd, x)[bad - 1])
            raise ValueError(f"{name}: must be finite, got {value[~np.isfinite(value)][0]}")
        return tau, x_next.reshape(state.shape), {s: sig[i] for i, s in enumerate(signals)}


class PythonController(Protocol):
    """A controller of your own, in Python, for ``ftcarm.simulate(scenario, controller=obj)``.

    ``step(t, q, dq, ref, state) -> (tau, state_next)`` is called once per sample ``t_k``
    with the joint positions and velocities as the controller measures them (sensor
    faults applied; the arrays are copies, shape (n,)), ``ref = (qd, dqd, ddqd)`` the
    reference sample and the state it returned last; ``tau`` (n,) is held over the sample
    interval (actuator faults and torque limits act on it after). ``initial_state()``,
    if the object has it, gives the first state (else ``None``). ``name``, if it has one,
    names the run (else the class name).
    """

    def step(
        self, t: float, q: Array, dq: Array, ref: tuple[Array, Array, Array], state: Any
    ) -> tuple[Any, Any]: ...


class OwnController:
    """A :class:`PythonController` as the sampled loop calls a :class:`Controller`: its
    torque checked (one ValueError naming the controller), its state kept as it gives it."""

    signal_names: tuple[str, ...] = ()

    def __init__(self, obj: Any, n: int) -> None:
        if not callable(getattr(obj, "step", None)):
            raise TypeError("controller: expected a controller's name or an object with a "
                            "step(t, q, dq, ref, state) method, got "
                            f"{type(obj).__name__}")  # fmt: skip
        self.obj, self.n = obj, n
        self.name = str(getattr(obj, "name", type(obj).__name__))

    def initial_state(self) -> Any:
        init = getattr(self.obj, "initial_state", None)
        return init() if callable(init) else None

    def step(
        self, t: float, q: Array, dq: Array, ref: tuple[Array, Array, Array], state: Any
    ) -> tuple[Array, Any, dict[str, Array]]:
        out = self.obj.step(t, q.copy(), dq.copy(), ref, state)
        try:
            tau, state = out
        except (TypeError, ValueError):
            raise ValueError(f"{self.name}.step: expected (tau, state), got "
                             f"{type(out).__name__}") from None  # fmt: skip
        try:
            tau = np.asarray(tau, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name}.step: tau must be numbers, got "
                             f"{type(tau).__name__}") from None  # fmt: skip
        if tau.shape != (self.n,):
            raise ValueError(f"{self.name}.step: tau of shape {tau.shape}, expected ({self.n},)")
        return tau, state, {}


def _vector(name: str, value: Any, shape: tuple[int, ...] | None) -> Array:
    """``value`` as a contiguous float array of ``shape`` (any shape for None)."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.flags.c_contiguous:
        a = value
    else:
        try:
            a = np.ascontiguousarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected numbers, got {type(value).__name__}") from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def make_controller(
    kind: str, arm: ArmModel, params: Any = None, sample_time: float = 0.01, **kw: Any
) -> Controller:
    """A controller by registry name; ``params`` default to the component's defaults."""
    comp = components.controller(kind)
    params = comp.default_params(arm.n) if params is None else params
    if params.kind != kind:
        raise ValueError(f"parameters of a {params.kind!r} controller given for {kind!r}")
    return Controller(arm, params, sample_time, **kw)


def is_own(name: str) -> bool:
    """Whether a controller named in a file or on the command line is ``module:attribute``,
    one of your own (:func:`load_own`), rather than a controller of the scenario."""
    return ":" in name


OWN_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}")
"""What a controller of one's own may be named: it names its results' files too."""


def load_own(path: str, scenario: Any, flag: str = "--controllers") -> tuple[str, Any]:
    """``module:attribute`` as a controller of your own for ``scenario``: ``(name, obj)``.

    The attribute is an object with ``step(t, q, dq, ref, state)``
    (:class:`PythonController`), or a class or function that, called with the scenario,
    returns one. The module is imported as Python imports it, with the current folder
    first on the path (as ``python -m`` has it: ``my_ctrl.py`` beside you is
    ``my_ctrl:MyController``). Its ``name`` attribute, else the attribute's own name,
    names the run. Every failure is a :class:`~ftcarm.errors.ConfigError` on ``flag``.
    """
    module_name, _, attr = path.partition(":")
    if not module_name or not attr:
        raise ConfigError(flag, path, "expected module:attribute (my_ctrl:MyController)")
    here = str(Path.cwd())
    added = here not in sys.path
    if added:
        sys.path.insert(0, here)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(flag, path, f"cannot import {module_name!r}: {exc}") from None
    except Exception as exc:  # its own code failed while it was imported
        raise ConfigError(flag, path, f"importing {module_name!r} raised "
                          f"{type(exc).__name__}: {exc}") from None  # fmt: skip
    finally:
        if added:
            sys.path.remove(here)
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ConfigError(flag, path, f"module {module_name!r} has no {attr!r}")
        target = getattr(target, part)
    obj = target
    if isinstance(obj, type) or not callable(getattr(obj, "step", None)):
        if not callable(obj):
            raise ConfigError(flag, path, "neither has a step(t, q, dq, ref, state) method "
                              "nor makes an object that has one")  # fmt: skip
        try:
            obj = obj(scenario)
        except Exception as exc:
            raise ConfigError(flag, path, f"{attr}(scenario) raised {type(exc).__name__}: "
                              f"{exc}") from None  # fmt: skip
        if not callable(getattr(obj, "step", None)):
            raise ConfigError(flag, path, f"{attr}(scenario) gave a {type(obj).__name__}, "
                              "which has no step(t, q, dq, ref, state) method")  # fmt: skip
    name = str(getattr(obj, "name", attr.rsplit(".", 1)[-1]))
    if not OWN_NAME.fullmatch(name):
        raise ConfigError(flag, path, f"its name {name!r} is not a file name (letters, digits, "
                          "_ and -, starting with a letter)")  # fmt: skip
    return name, obj


def own_or_named(sc: Any, names: list[str], flag: str = "--controllers") -> dict[str, Any]:
    """Each of ``names`` by the name its results go under: a controller of the scenario by
    its name, or one of your own given as ``module:attribute`` (:func:`load_own`) under
    its own ``name``; a name twice is a ConfigError on ``flag``."""
    out: dict[str, Any] = {}
    for name in names:
        label, ctrl = load_own(name, sc, flag) if is_own(name) else (name, name)
        if label in out:
            raise ConfigError(flag, name, f"names {label!r} twice")
        out[label] = ctrl
    return out
