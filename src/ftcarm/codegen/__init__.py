"""ftcarm's code generator: per-run kernel modules of straight-line arm dynamics, the
components' compiled laws, fault hooks and the loop template, compiled by Numba and cached.

The generic kernels of :mod:`ftcarm.dynamics.dh` and :mod:`ftcarm.dynamics.rnea` loop over links and
keep frames, Jacobians and inertias in workspace arrays. For one fixed geometry most of
that work multiplies by the zeros and ones of the arm's structure, so the plant's M(q) and
``h = C(q, dq) dq + G(q)`` are generated per arm structure as straight-line code: for a DH
arm through SymPy (:mod:`.symbolic`), for a tree arm by running CRBA and RNEA on an
expression graph (:mod:`.graph`, printed by :mod:`.emit`; :mod:`.tree_plant`). What is baked
in is the *structure* (:mod:`.structure`); the values stay run-time arguments, so
``mass_scale``, payload sweeps and a plant that differs from the nominal arm share one
generated module.

The modules, each one job, importing only those above them in this list (and
:mod:`ftcarm.components`, :mod:`ftcarm.codegen.integrators`, :mod:`ftcarm.model.kernel_data`,
:mod:`ftcarm.errors`,
:mod:`ftcarm.outdir`, :mod:`ftcarm.feedback`):

- :mod:`.structure`: what generated code bakes in of an arm;
- :mod:`.graph`, :mod:`.emit`: the expression graph and its Numba-Python printer;
- :mod:`.cache`: the kernel folder, its index, atomic writes, imports of generated files;
- :mod:`.symbolic`: a DH arm's dynamics and controller terms through SymPy;
- :mod:`.tree_plant`: a tree arm's dynamics through the graph;
- :mod:`.arm_terms`, :mod:`.fault_hooks`: the fixed arm pieces and the fault hooks;
- :mod:`.provided`, :mod:`.template`: what a kernel module provides to the loop, and the
  loop itself, compiled in each kernel module (:func:`.template.instantiate`);
- :mod:`.assemble`: one kernel module's text from its :class:`Parts`;
- :mod:`.load`: the module of a run's parts, generated once, named by a hash.
"""

from __future__ import annotations

from ftcarm.codegen.assemble import Parts, law_module, module_source
from ftcarm.codegen.cache import cache_dir, cache_summary, clear_cache, kernels_dir
from ftcarm.codegen.fault_hooks import fault_law, fault_state_size, faults_source
from ftcarm.codegen.load import (
    controller_kernels,
    is_cached,
    is_compiled,
    kernels,
    module_path,
    tree_dynamics_module,
)
from ftcarm.codegen.structure import (
    MAX_JOINTS,
    Structure,
    TreeStructure,
    arm_structure,
    enabled,
    model_structure,
    structure_of,
    tree_structure_of,
)
from ftcarm.codegen.symbolic import (
    CONTROLLER_MAX_OPS,
    controller_source,
    dynamics_source,
    plant_ops,
)
from ftcarm.codegen.tree_plant import tree_dynamics_name, tree_dynamics_source, tree_plant_ops

__all__ = [
    "CONTROLLER_MAX_OPS", "MAX_JOINTS", "Parts", "Structure", "TreeStructure", "arm_structure",
    "cache_dir", "cache_summary", "clear_cache", "controller_kernels", "controller_source",
    "dynamics_source", "enabled", "fault_law", "fault_state_size", "faults_source",
    "is_cached", "is_compiled", "kernels", "kernels_dir", "law_module", "model_structure",
    "module_path", "module_source", "plant_ops", "structure_of", "tree_dynamics_module",
    "tree_dynamics_name", "tree_dynamics_source", "tree_plant_ops", "tree_structure_of",
]  # fmt: skip
