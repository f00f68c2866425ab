"""A kernel module's text from its parts (:class:`Parts`): constants, the components'
compiled pieces, the arm's dynamics and the fault hooks, then one call that compiles the
loop template's functions in the module (:func:`ftcarm.codegen.template.instantiate`).

Why a generated *module* and not a generated function passed to the loop kernels:
Numba cannot cache a kernel that takes a jitted function as an argument across
processes (the cache key holds the dispatcher's address, numba#2956), and a warm
``ftcarm run`` must not recompile. So the loop template (:mod:`ftcarm.codegen.template`)
is compiled with the module's names, beside the generated dynamics whose definitions it
calls (Numba resolves globals at compile time).
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
import types
from typing import Any

import numpy as np

from ftcarm.codegen import integrators
from ftcarm.codegen.arm_terms import (
    ARM_VALUES,
    NOMINAL_TERMS,
    TREE_NOMINAL_TERMS,
    TREE_PLANT_DYNAMICS,
    per_lane_dynamics,
)
from ftcarm.codegen.fault_hooks import faults_source, law_imports
from ftcarm.codegen.structure import CODEGEN_VERSION, Structure, TreeStructure, enabled
from ftcarm.codegen.symbolic import (
    CONTROLLER_MAX_OPS,
    controller_source,
    dynamics_source,
    plant_ops,
)
from ftcarm.codegen.tree_plant import tree_dynamics_name


def law_module(component: types.ModuleType) -> str:
    """The module whose spec's ``step``, ``layout`` and ``terms`` a controller component
    runs: the component itself, or the one it takes its compiled law from (``smc_rbf`` runs
    ``smc``'s, at m > 0 neurons). Kernels are keyed by it, so controllers sharing a law
    share one generated module and one compile."""
    spec = component.SPEC
    name = spec.step.__module__
    law = getattr(sys.modules[name], "SPEC", None)
    if law is None or _law(law) != _law(spec):
        return component.__name__  # the same step with other terms: a module of its own
    return name


def _law(spec: Any) -> tuple[Any, ...]:
    """What of a controller's spec its kernel module is written from."""
    return (spec.step, spec.layout, spec.terms)


def law_source(spec: Any, n: int) -> str:
    """The kernel module's ``controller_step`` and ``controller_workspace`` for controller
    ``spec`` on ``n`` joints: the flat vectors unpacked into the named views its law reads
    (``spec.layout``, the offsets as literals), then the law."""
    lay = spec.layout
    imports = ", ".join(x.name for x in lay.layouts)
    m_of = {"state": ("x.shape[0]", "state_size"), "params": ("p.shape[0]", "p.shape[0]"),
            "": ("", "")}[lay.neurons_from()]  # fmt: skip
    source = lay.state if lay.neurons_from() == "state" else lay.params

    def neurons(size: str) -> str:
        return f"    m = {source.neurons_source(size, n)}\n" if size else ""

    views = {
        "pv": lay.params.unpack_source("p", n),
        "xv": lay.state.unpack_source("x", n),
        "xnv": lay.state.unpack_source("x_next", n),
        "wv": lay.work.unpack_source("w", n),
    }
    return (
        f"\nfrom {spec.step.__module__} import {spec.step.__name__} as controller_law\n"
        f"from ftcarm.components.layout import {imports}\n"
        "\n\n@njit(cache=True, inline='always')\n"
        "def controller_step(p, x, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, x_next, signals,\n"
        "                    w):\n"
        '    """The controller\'s law on the named views of its vectors (SPEC.layout)."""\n'
        + neurons(m_of[0])
        + "".join(f"    {k} = {v}\n" for k, v in views.items())
        + "    controller_law(pv, xv, ts, t, q, dq, qd, dqd, ddqd, M, C, G, tau, xnv, signals,\n"
        "                   wv)\n"
        "\n\n@njit(cache=True, inline='always')\n"
        "def controller_workspace(p, state_size):\n"
        '    """The scratch floats the law takes as ``w`` (SPEC.layout.work)."""\n'
        + neurons(m_of[1])
        + f"    return {lay.work.size_source(n)}\n"
    )


@dataclasses.dataclass(frozen=True)
class Parts:
    """Everything a generated kernel module is written from.

    The plant and the nominal arm are both DH arms (:class:`Structure`) or both tree arms
    (:class:`TreeStructure`); :attr:`kind` says which.
    """

    plant: Structure | TreeStructure
    nominal: Structure | TreeStructure
    controller: str  # the module defining the controller's compiled STEP (law_module)
    faults: tuple[str, ...]  # fault kinds present, registry order
    integrator: str  # a name in ftcarm.codegen.integrators.TABLEAUS (an old one reads as its new)
    lanes: int  # NL
    made_for: str = dataclasses.field(default="", compare=False, repr=False)
    """The arm the module is generated for, as the cache's index records it: not one of its
    parts (arms of one structure share a module), so neither compared nor hashed."""

    def __post_init__(self) -> None:
        if type(self.plant) is not type(self.nominal) or self.plant.n != self.nominal.n:
            raise ValueError("the plant and the nominal arm must be of one kind and size")
        # normalised here, so that an old name and its new one are one module
        written = f'Parts(integrator="{self.integrator}")'
        object.__setattr__(
            self, "integrator", integrators.integrator_name(self.integrator, written)
        )

    @property
    def kind(self) -> str:
        """``"dh"`` (generated or generic DH kernels) or ``"tree"`` (generated plant
        dynamics or :mod:`ftcarm.dynamics.rnea`'s; the nominal terms by
        :mod:`ftcarm.dynamics.rnea`)."""
        return "tree" if isinstance(self.plant, TreeStructure) else "dh"

    @property
    def generated(self) -> bool:
        """Whether the plant's dynamics are generated (and, for a DH arm, the nominal arm
        has its generated controller terms available; a tree arm's stay generic)."""
        if self.kind == "tree":
            return enabled(self.plant)
        return enabled(self.plant) and enabled(self.nominal)

    def record(self) -> dict[str, Any]:
        """What the module is generated for, as the cache's index keeps it."""
        return {"module": "kernels", "arm": self.made_for, "structure": self.kind,
                "joints": self.plant.n,
                "controller": self.controller.rsplit(".", 1)[-1], "faults": list(self.faults),
                "integrator": self.integrator, "lanes": self.lanes,
                "dynamics": "generated" if self.generated else "generic"}  # fmt: skip


def _array(x: Any) -> str:
    return "np.array(" + repr(np.asarray(x, dtype=float).tolist()) + ")"


def module_source(parts: Parts) -> str:
    """The whole generated module, from its parts: constants, the components' compiled
    pieces, the arm's dynamics, the fault hooks and the call that compiles the loop
    template's functions in it."""
    spec = importlib.import_module(parts.controller).SPEC
    ta, tc, tm, gamma = integrators.TABLEAUS[parts.integrator]
    n = parts.plant.n
    head = [
        f'"""ftcarm kernels: a {n}-joint arm, controller {parts.controller.rsplit(".", 1)[-1]},'
        f" faults {', '.join(parts.faults) or 'none'}, {parts.integrator}, {parts.lanes} lane(s);",
        f'generated by ftcarm.codegen (version {CODEGEN_VERSION})."""',
        "",
        "import numpy as np",
        "from numba import njit",
        "",
        "from ftcarm.dynamics.dh import (controller_terms_ws, gravity_ws, make_workspace,",
        "                              mass_and_bias_ws)",
        "from ftcarm.dynamics.rnea import controller_terms_ws as tree_controller_terms_ws",
        "from ftcarm.dynamics.rnea import make_workspace as tree_make_workspace",
        "from ftcarm.dynamics.rnea import mass_and_bias_ws as tree_mass_and_bias_ws",
        "from ftcarm.dynamics.rnea import rnea_ws as tree_rnea_ws",
        "from ftcarm.codegen.template import instantiate",
    ]
    if parts.kind == "tree" and parts.generated:
        head.append(f"from {tree_dynamics_name(parts.plant)} import lane_dynamics as "
                    "tree_lane_dynamics")  # fmt: skip
    head += law_imports(parts.faults)
    head += [
        "",
        f"NJ = {n}",
        f"NL = {parts.lanes}",
        f"NS = {tm.shape[0]}",
        f"TA = {_array(ta)}",
        f"TC = {_array(tc)}",
        f"TM = {_array(tm)}",
        f"GAMMA = {float(gamma)!r}",
    ]
    src = "\n".join(head) + "\n"
    src += "\n\n# ---- the arm's values of a run" + ARM_VALUES[parts.kind]
    if parts.kind == "tree":
        if parts.generated:
            src += "\n\n# ---- generated plant dynamics" + TREE_PLANT_DYNAMICS.format(
                name=tree_dynamics_name(parts.plant)
            )
        else:
            src += "\n\n# ---- tree arm dynamics: ftcarm.dynamics.rnea's recursive kernels"
            src += per_lane_dynamics(
                "CRBA and RNEA (ftcarm.dynamics.rnea)",
                "tree_mass_and_bias_ws",
                "tree_make_workspace",
                9,
            )
        src += "\n\n# ---- what the controller needs of its arm" + TREE_NOMINAL_TERMS[spec.terms]
    else:
        if parts.generated:
            src += "\n\n# ---- generated plant dynamics" + dynamics_source(parts.plant)
        else:
            src += "\n\n# ---- plant dynamics: ftcarm.dynamics.dh' generic kernels"
            src += per_lane_dynamics("ftcarm.dynamics.dh' generic kernels", "mass_and_bias_ws",
                                      "make_workspace", 6)  # fmt: skip
        if (spec.terms == "MCG" and parts.generated
                and plant_ops(parts.nominal) <= CONTROLLER_MAX_OPS):  # fmt: skip
            src += "\n\n# ---- generated controller terms" + controller_source(parts.nominal)
        src += "\n\n# ---- what the controller needs of its arm" + NOMINAL_TERMS[spec.terms]
    src += "\n\n# ---- the controller's law and its layout" + law_source(spec, n)
    src += "\n\n# ---- faults" + faults_source(parts.faults)
    src += (
        "\n\n# ---- the loop: ftcarm.codegen.template's PIECES (run_chunk, controller_sample,\n"
        "# plant_sample, plant_hold and what they call), compiled here with this module's names\n\n"
        "instantiate(globals(), njit)\n"
    )
    return src
