"""Controllers: components found by name (:data:`ftcarm.components.CONTROLLERS`), their
default parameters, and the names of smc's parameters. A controller as a step function
from Python is :func:`ftcarm.sim.controller.make_controller`; ``ftcarm controller list`` prints
every controller with its equations.
"""

from __future__ import annotations

from typing import Any

from ftcarm import components
from ftcarm.components.controllers.smc import (
    CENTER_LAYOUTS,
    LAWS,
    TABLE1_ETA,
    TABLE1_K,
    TABLE1_LAMBDA,
    RBFParams,
    SMCParams,
    rbf_centers,
)

__all__ = [
    "CENTER_LAYOUTS", "LAWS", "REGISTRY", "TABLE1_ETA", "TABLE1_K", "TABLE1_LAMBDA",
    "RBFParams", "SMCParams", "default_params", "rbf_centers",
]  # fmt: skip


def default_params(name: str, n: int = 4) -> Any:
    """Controller ``name``'s default parameters for an ``n``-joint arm."""
    return components.controller(name).default_params(n)


REGISTRY: dict[str, Any] = {name: default_params(name) for name in components.CONTROLLERS}
"""Controller names, each with its default parameters for the paper arm."""
