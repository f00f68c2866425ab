"""What a generated kernel module provides to the loop template, declared once: each name,
with its signature or its type.

The template (:mod:`ftcarm.codegen.template`) imports these declarations, so that it reads
and lints as ordinary Python. They are placeholders: nothing runs them.
:func:`ftcarm.codegen.template.instantiate` compiles the template's functions in a
generated module's namespace, where these names mean that module's definitions, after
:func:`missing` has held the module to this list.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np

NJ = 0
"""Joints (a compile-time constant: every joint loop has a fixed trip count)."""
NL = 0
"""Lanes: runs side by side in lockstep (1: a single run)."""
NS = 0
"""Stages of the plant integrator."""
TA = np.zeros((0, 0))
"""The integrator's transformed tableau (:data:`ftcarm.codegen.integrators.TABLEAUS`): stage
weights a,"""
TC = np.zeros((0, 0))
"""the stage couplings c,"""
TM = np.zeros(0)
"""the solution weights m"""
GAMMA = 0.0
"""and gamma."""
FAULT_STATE = 0
"""Floats of memory per fault instance and joint (at least 1)."""

CONSTANTS: dict[str, type] = {"NJ": int, "NL": int, "NS": int, "TA": np.ndarray,
                              "TC": np.ndarray, "TM": np.ndarray, "GAMMA": float,
                              "FAULT_STATE": int}  # fmt: skip


def _placeholder() -> NotImplementedError:
    return NotImplementedError("a declaration of the loop template: a kernel module defines it")


def plant_dynamics(arm, runs, q, dq, M, h, ws):
    """M(q) into ``M[:, :, ln]`` and ``h = C(q, dq) dq + G(q)`` into ``h[:, ln]`` for every
    lane ``ln``, of row ``runs[ln]`` of the plant's arm arrays."""
    raise _placeholder()


def make_dynamics_workspace():
    """The scratch :func:`plant_dynamics` takes as ``ws``."""
    raise _placeholder()


def arm_values(arms, b):
    """Run ``b``'s arm as the tuple :func:`nominal_terms` takes."""
    raise _placeholder()


def nominal_terms(nom, q, dq, M, C, G, ws):
    """What the controller needs of its nominal arm (M, C, G, or G alone) at ``q, dq``."""
    raise _placeholder()


def make_nominal_workspace():
    """The scratch :func:`nominal_terms` takes as ``ws``."""
    raise _placeholder()


def controller_step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals, w):
    """The controller component's compiled law (its spec's ``step``) on the flat vectors
    ``p``, ``x``, ``x_next`` and ``w``, unpacked as its spec's ``layout`` declares."""
    raise _placeholder()


def controller_workspace(p, state_size):
    """The scratch floats :func:`controller_step` needs as ``w`` (``layout.work``)."""
    raise _placeholder()


def fault_instances(faults):
    """The number of fault instances of a run."""
    raise _placeholder()


def fault_activity(plant, b, t, act, ln):
    """``act[ln, g] = onset_g <= t < end_g`` for every fault instance g of run b."""
    raise _placeholder()


def fault_force(faults, b, act, ln, r, q, dq):
    """The active fault forces on joint r and their slope in dq, ``(f, slope)``."""
    raise _placeholder()


def fault_actuator(faults, b, act, ln, r, t, tau, fst):
    """The torque joint r's actuator applies at t for the tau its drive delivers."""
    raise _placeholder()


def fault_command(faults, b, act, ln, r, t, tau, fst):
    """The command joint r's drive receives at t for the controller's tau."""
    raise _placeholder()


def fault_sensor(faults, b, act, ln, r, t, q, dq, k, fst):
    """What the controller measures of joint r at sample k for its true q, dq."""
    raise _placeholder()


def fault_loaded(faults, act, ln):
    """Whether a plant fault (a payload) acts on lane ``ln``: the plant runs its loaded arm."""
    raise _placeholder()


FUNCTIONS: tuple[Callable[..., Any], ...] = (
    plant_dynamics, make_dynamics_workspace, arm_values, nominal_terms, make_nominal_workspace,
    controller_step, controller_workspace, fault_instances, fault_activity, fault_force,
    fault_actuator, fault_command, fault_sensor, fault_loaded,
)  # fmt: skip
"""The functions a kernel module defines (or imports), each as its placeholder here."""

NAMES = (*CONSTANTS, *(f.__name__ for f in FUNCTIONS))
"""Every name a kernel module provides to the template."""


def _arity(fn: Any) -> int | None:
    """The number of parameters of a function or a Numba dispatcher (its ``py_func``)."""
    try:
        return len(inspect.signature(getattr(fn, "py_func", fn)).parameters)
    except (TypeError, ValueError):
        return None


def missing(namespace: dict[str, Any]) -> list[str]:
    """What ``namespace`` (a kernel module's) lacks of :data:`NAMES`, one phrase each: a
    name not defined, a constant of another type, a function of another arity (the
    template calls them positionally). Empty when it provides them all."""
    out = []
    for name, kind in CONSTANTS.items():
        if name not in namespace:
            out.append(f"no {name}")
        elif not isinstance(namespace[name], kind):
            out.append(f"{name} is a {type(namespace[name]).__name__}, not a {kind.__name__}")
    for stub in FUNCTIONS:
        name = stub.__name__
        if name not in namespace:
            out.append(f"no {name}")
            continue
        want, got = _arity(stub), _arity(namespace[name])
        if got != want:
            out.append(f"{name} takes {got} arguments, not {want}")
    return out
