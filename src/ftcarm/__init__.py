"""ftcarm: fault-tolerant control of robot manipulators.

The public names below are imported on first use (PEP 562): ``import ftcarm`` and the
``ftcarm`` command's start-up stay light (no NumPy or Numba until a name needs them), so
that the command handles a Ctrl-C from its first line (:func:`ftcarm.cli.main`).
``import ftcarm; ftcarm.simulate(...)`` and ``from ftcarm import simulate`` work as usual.
"""

from __future__ import annotations

import importlib

TYPE_CHECKING = False  # typing's own constant, without importing typing at start-up
if TYPE_CHECKING:
    from ftcarm.config.scenario import Scenario, load_scenario
    from ftcarm.errors import ConfigError, SimulationError
    from ftcarm.model.dh import Joint, dh_arm
    from ftcarm.model.loader import load_arm
    from ftcarm.model.tree import ArmModel
    from ftcarm.sim.result import SimResult
    from ftcarm.sim.simulator import simulate, simulate_batch
    from ftcarm.sim.stepping import Simulation

# public name -> the module that defines it
_LAZY = {
    "ConfigError": "errors",
    "SimulationError": "errors",
    "ArmModel": "model.tree",
    "Joint": "model.dh",
    "dh_arm": "model.dh",
    "load_arm": "model.loader",
    "Scenario": "config.scenario",
    "load_scenario": "config.scenario",
    "SimResult": "sim.result",
    "simulate": "sim.simulator",
    "simulate_batch": "sim.simulator",
    "Simulation": "sim.stepping",
}

__all__ = [
    "ArmModel",
    "ConfigError",
    "Joint",
    "Scenario",
    "SimResult",
    "Simulation",
    "SimulationError",
    "dh_arm",
    "load_arm",
    "load_scenario",
    "simulate",
    "simulate_batch",
]
__version__ = "0.1.0"


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # imported once: later uses find it directly
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
