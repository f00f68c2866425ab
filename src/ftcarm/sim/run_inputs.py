"""A run's inputs for the compiled loop, and its result: from a scenario to the kernel's
arrays (:mod:`ftcarm.model.kernel_data`) and from its outputs to a :class:`SimResult`.

Shared by :mod:`ftcarm.sim.simulator` (whole runs) and :mod:`ftcarm.sim.stepping` (a run
stepped from Python), so that both build a run, and read it back, the same way.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm import codegen, components, limits
from ftcarm.codegen import integrators
from ftcarm.components import faults
from ftcarm.components.reference import JointReference, joint_reference
from ftcarm.model.kernel_data import (
    ControllerModel,
    FaultArrays,
    Outputs,
    PlantModel,
    Reference,
    Settings,
    outputs,
    stack_arms,
)
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import arm_tuple
from ftcarm.sim.result import STATUS_TEXT, SimResult, sample_count, torque_limits

Array = NDArray[np.float64]


@functools.lru_cache(maxsize=64)
def reference_cached(
    arm: ArmModel, reference: Any, ts: float, n_samples: int
) -> tuple[JointReference, tuple[Array, Array]]:
    """The joint reference and its per-joint range (for spread RBF centres), computed once
    for the runs of a sweep that share them."""
    t = np.arange(n_samples) * ts
    ref = joint_reference(arm, reference, t)
    return ref, (ref.q.min(axis=0), ref.q.max(axis=0))


def plant_arms(arm: ArmModel, fault_list: Any) -> list[tuple[Array, ...]]:
    """The plant's arm as the kernels take it, and with a payload fault also the loaded arm
    (:func:`ftcarm.components.faults.payload.with_payload`): the loop switches to it while it
    acts."""
    from ftcarm.components.faults.payload import loaded_arm

    loaded = loaded_arm(arm, fault_list)
    return [arm_tuple(arm)] + ([] if loaded is None else [arm_tuple(loaded)])


@dataclass
class RunInputs:
    """One run's inputs for the compiled loop, as one-run models (run axis of 1)."""

    plant: PlantModel
    ctrl: ControllerModel
    sim: Settings
    ref: JointReference
    component: Any  # the controller's module
    fault_kinds: tuple[str, ...]
    fault_names: tuple[str, ...]
    integrator: str
    limits: tuple[float, float]
    arm_name: str = ""  # what its kernel module is generated for (the cache's index)

    @property
    def ts(self) -> float:
        return float(self.sim.ts[0])

    @property
    def n_samples(self) -> int:
        return int(self.sim.n_samples[0])

    @property
    def substeps(self) -> int:
        return int(self.sim.substeps[0])

    @property
    def size(self) -> limits.RunSize:
        """What the run's cost depends on (:mod:`ftcarm.limits`)."""
        n = self.ref.q.shape[1]
        neurons = self.component.SPEC.layout.state.neurons(self.ctrl.state0.shape[1], n)
        return limits.RunSize(self.n_samples, n, self.substeps, neurons)

    @functools.cached_property
    def structure(self) -> tuple[Any, Any]:
        """The plant's and the nominal arm's structures: which generated kernels run this."""
        return (codegen.arm_structure(self.plant.arm), codegen.arm_structure(self.ctrl.nom))

    def parts(self, lanes: int = 1) -> codegen.Parts:
        """What the kernel module for this run is written from."""
        plant, nominal = self.structure
        return codegen.Parts(plant, nominal, codegen.law_module(self.component), self.fault_kinds,
                             self.integrator, lanes, made_for=self.arm_name)  # fmt: skip

    def group_key(self, lanes: bool = False) -> tuple:
        """Runs with equal keys can share one kernel call (array shapes match; their
        event lists are padded to one length, :func:`stack_models`); in lanes (lockstep)
        also the sample time, the samples and the substeps."""
        key = (
            self.parts(),
            self.ctrl.params.shape[1],
            self.ctrl.state0.shape[1],
            tuple(f.onset.shape[1] for f in self.plant.faults),
        )
        return (*key, self.ts, self.n_samples, self.substeps) if lanes else key


def run_inputs(scenario: Any, controller: str) -> RunInputs:
    sc = scenario
    params = sc.controller_params(controller)
    sim = sc.simulation
    ts = sim.sample_time
    n_samples = sample_count(sim.duration, ts)
    nominal: ArmModel = sc.arm
    ref, q_range = reference_cached(nominal, sc.reference, ts, n_samples)
    n = nominal.n
    kinds = faults.kinds_present(sc.faults)
    fault_arrays, events = faults.pack(sc.faults, n, ts, kinds)
    comp = components.controller_of(params)
    ctx = components.Context(n, q_range, sc.seed, ts)
    names = faults.instance_names(sc.faults)
    q0, dq0 = sc.initial.state(ref.q[0], n)
    return RunInputs(
        plant=PlantModel(stack_arms(plant_arms(sc.plant_arm, sc.faults)), fault_arrays, events,
                         torque_limits(sc)[None, :]),
        ctrl=ControllerModel(stack_arms([arm_tuple(nominal)]),
                             comp.SPEC.packed(params, ctx)[None, :],
                             comp.SPEC.initial_state(params, ctx)[None, :]),
        sim=Settings(np.array([ts]), np.array([n_samples]), np.array([sim.substeps]),
                     np.array([sim.max_speed]), np.array([sim.max_error]), q0[None, :],
                     dq0[None, :]),
        ref=ref, component=comp, fault_kinds=kinds, fault_names=names,
        integrator=sim.integrator, limits=(sim.max_speed, sim.max_error), arm_name=nominal.name,
    )  # fmt: skip


def run_size(scenario: Any, controller: str) -> limits.RunSize:
    """The sizes that a run of ``controller`` on ``scenario`` costs by (:mod:`ftcarm.limits`)."""
    return run_inputs(scenario, controller).size


def run_message(controller: str, status: int, k_fail: int, joint: int, inp: RunInputs) -> str:
    if status == integrators.OK:
        return f"completed {inp.n_samples} samples"
    return (
        f"{controller}: {STATUS_TEXT[int(status)]} at t = {k_fail * inp.ts:.4g} s, "
        f"joint {joint + 1} (|dq| > {inp.limits[0]:g} rad/s or |q - q_ref| > "
        f"{inp.limits[1]:g} rad or a non-finite value)"
    )


def result_of(sc: Any, controller: str, inp: RunInputs, out: Outputs, j: int) -> SimResult:
    k = inp.n_samples
    names = inp.component.SPEC.signal_names
    signals = {name: out.signals[j, :k, i] for i, name in enumerate(names)}
    st = int(out.status[j])
    return SimResult(
        scenario=sc.name, controller=controller, t=inp.ref.t, q=out.q[j, :k], dq=out.dq[j, :k],
        q_ref=inp.ref.q, dq_ref=inp.ref.dq, tau=out.tau[j, :k], d=out.d[j, :k],
        signals=signals, state_final=out.state[j], success=st == integrators.OK,
        message=run_message(controller, st, int(out.fail_k[j]), int(out.fail_joint[j]), inp),
        phases=sc.phases(), status=STATUS_TEXT[st], fault_active=out.faults[j, :k],
        fault_names=inp.fault_names, torque_limit=limit_or_none(inp.plant.tau_max[0]),
        q_meas=out.q_meas[j, :k] if out.q_meas.shape[1] else None,
        dq_meas=out.dq_meas[j, :k] if out.dq_meas.shape[1] else None,
    )  # fmt: skip


def limit_or_none(tau_max: Array) -> Array | None:
    return None if np.all(np.isinf(tau_max)) else np.array(tau_max)


def cat_runs(arrays: list[Array]) -> Array:
    return np.ascontiguousarray(np.concatenate(arrays, axis=0))


def references(batch: list[RunInputs]) -> Reference:
    """The distinct references of a batch, padded to the longest, and each run's index.

    Runs of one sweep usually share one (cached) reference: passing it once
    instead of once per run saves copying and memory (3 x 96 MB for 1000 paper runs).
    """
    index: dict[int, int] = {}
    refs: list[JointReference] = []
    ref = np.empty(len(batch), dtype=np.int64)
    for j, b in enumerate(batch):
        ref[j] = index.setdefault(id(b.ref), len(refs))
        if ref[j] == len(refs):
            refs.append(b.ref)
    N = max(b.n_samples for b in batch)
    out = []
    for name in ("q", "dq", "ddq"):
        arr = np.full((len(refs), N, refs[0].q.shape[1]), np.nan)
        for r, jr in enumerate(refs):
            x = getattr(jr, name)
            arr[r, : x.shape[0]] = x[:N]
        out.append(arr)
    return Reference(out[0], out[1], out[2], ref)


def stack_models(batch: list[RunInputs]) -> tuple[PlantModel, ControllerModel, Settings]:
    """The one-run models of ``batch`` (same group) stacked along the run axis."""
    first = batch[0]
    cls = type(first.plant.arm)  # ArmArrays or TreeArmArrays: one kind per group
    rows = first.plant.arm[0].shape[0]  # 2 with a payload: row b empty, row B + b loaded
    arm = cls(*(cat_runs([b.plant.arm[k][r : r + 1] for r in range(rows) for b in batch])
                for k in range(len(cls._fields))))  # fmt: skip
    nom = cls(*(cat_runs([b.ctrl.nom[k] for b in batch]) for k in range(len(cls._fields))))
    fa = tuple(
        FaultArrays(*(cat_runs([b.plant.faults[c][k] for b in batch]) for k in range(4)))
        for c in range(len(first.plant.faults))
    )
    # every onset and end, inf-padded to the most any run has (inf never splits a hold)
    E = max(b.plant.events.shape[1] for b in batch)
    events = cat_runs([np.pad(b.plant.events, ((0, 0), (0, E - b.plant.events.shape[1])),
                              constant_values=np.inf) for b in batch])  # fmt: skip
    plant = PlantModel(arm, fa, events, cat_runs([b.plant.tau_max for b in batch]))
    ctrl = ControllerModel(nom, cat_runs([b.ctrl.params for b in batch]),
                           cat_runs([b.ctrl.state0 for b in batch]))  # fmt: skip
    sim = Settings(*(cat_runs([b.sim[k] for b in batch]) for k in range(len(Settings._fields))))
    return plant, ctrl, sim


def output_buffers(batch: list[RunInputs], plant: PlantModel, ctrl: ControllerModel) -> Outputs:
    """The kernel's output buffers for the runs of ``batch`` (one group), stacked as
    :func:`stack_models` gives ``plant`` and ``ctrl``: the longest run's samples, the
    controller's signals, every fault instance, q and dq as measured where a sensor fault
    is present."""
    first = batch[0]
    N = max(b.n_samples for b in batch)
    instances = sum(f.onset.shape[1] for f in plant.faults)
    sensed = any(components.fault_spec(k).effect == "sensor" for k in first.fault_kinds)
    return outputs(len(batch), N, first.ref.q.shape[1], len(first.component.SPEC.signal_names),
                   instances, ctrl.state0.shape[1], sensed)  # fmt: skip
