"""What the compiled loop takes: constant models and the output buffers, as named tuples.

As in Pinocchio (``Model`` / ``Data``) and MuJoCo (``mjModel`` / ``mjData``), what never
changes during a run is apart from what does:

=================  =====================================================  ===============
tuple              holds                                                  changes
=================  =====================================================  ===============
``PlantModel``     the plant arm, the fault instances packed per kind,    never
                   every onset and end (where hold intervals split)
``ControllerModel``the nominal arm, the controller's packed parameters,   never
                   its initial state (a flat vector)
``Settings``       sample time, samples, substeps, divergence limits      never
``Reference``      the joint reference(s) and which one each run follows  never
``Outputs``        logs, fault activity, final state, status              every sample
=================  =====================================================  ===============

The state of a run (q, q̇, the controller state, workspaces: ``LoopData``) lives inside the kernel,
allocated once per chunk of runs. Every array has a leading run axis ``B``, so one
single run and a batch are the same call. Numba takes named tuples as arguments and
caches kernels over them (they are module-level classes).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class ArmArrays(NamedTuple):
    """An arm's values per run (the structure is baked into the generated code)."""

    dh: Array  # (B, n, 4): a, alpha, d, offset
    mass: Array  # (B, n)
    com: Array  # (B, n, 3)
    inertia: Array  # (B, n, 3, 3)
    armature: Array  # (B, n)
    gvec: Array  # (B, 3)


class TreeArmArrays(NamedTuple):
    """A tree arm's values per run (:class:`ftcarm.model.tree.TreeArrays` with a run axis; the
    kernels of :mod:`ftcarm.dynamics.rnea` take one run's slice)."""

    parents: NDArray[np.int64]  # (B, n): parent joint, -1 for the base
    R: Array  # (B, n, 3, 3): placement of joint frame i in its parent's at q = 0
    p: Array  # (B, n, 3)
    axes: Array  # (B, n, 3)
    mass: Array  # (B, n)
    com: Array  # (B, n, 3)
    inertia: Array  # (B, n, 3, 3)
    armature: Array  # (B, n)
    gravity: Array  # (B, 3)


class FaultArrays(NamedTuple):
    """The instances of one fault kind, per run: I instances, K levels per joint."""

    mask: NDArray[np.bool_]  # (B, I, n): the joints it acts on
    onset: Array  # (B, I): acts for onset <= t < end
    end: Array  # (B, I)
    levels: Array  # (B, I, n, K)


class PlantModel(NamedTuple):
    arm: ArmArrays | TreeArmArrays
    faults: tuple[FaultArrays, ...]  # one per kind present, in the generated module's order
    events: Array  # (B, E): every finite onset and end, inf-padded
    tau_max: Array  # (B, n): actuator torque limits, |applied| <= tau_max (inf: none)


class ControllerModel(NamedTuple):
    nom: ArmArrays | TreeArmArrays
    params: Array  # (B, P): the component's packed parameters
    state0: Array  # (B, X): its initial state


class Settings(NamedTuple):
    ts: Array  # (B,)
    n_samples: NDArray[np.int64]  # (B,)
    substeps: NDArray[np.int64]  # (B,)
    max_speed: Array  # (B,)
    max_error: Array  # (B,)
    q0: Array  # (B, n): where run b starts (the reference's first sample + [initial] q_offset)
    dq0: Array  # (B, n): at what speed ([initial] dq; zero by default)


class Reference(NamedTuple):
    q: Array  # (R, N, n): R distinct references, N the longest run
    dq: Array
    ddq: Array
    index: NDArray[np.int64]  # (B,): run b follows reference index[b]


class Outputs(NamedTuple):
    q: Array  # (B, N, n)
    dq: Array
    tau: Array  # commanded torque
    d: Array  # lumped uncertainty, eq. (2)
    q_meas: Array  # (B, N, n) what the controller measured; (B, 0, n) without sensor faults
    dq_meas: Array
    signals: Array  # (B, N, S, n): the controller's own signals (d_hat, s, ...)
    faults: NDArray[np.int8]  # (B, N, I): fault instance g active at t_k
    state: Array  # (B, X): final controller state
    status: NDArray[np.int64]  # (B,)
    fail_k: NDArray[np.int64]
    fail_joint: NDArray[np.int64]


class LoopData(NamedTuple):
    """The loop's state and scratch for one chunk of ``L`` lanes (``n`` joints, ``I`` fault
    instances, ``X`` controller states): allocated by the template's ``loop_data``, used by
    its ``run_lanes`` and ``stepper_*``, which allocate nothing
    (:mod:`ftcarm.codegen.template`)."""

    sws: Any  # the ROSW2 step's workspace (make_step_workspace)
    nws: Any  # the nominal terms' workspace (make_nominal_workspace)
    cw: Array  # the controller step's scratch floats
    q: Array  # (n, L) joint angles of each lane
    dq: Array  # (n, L) joint rates (start at rest)
    qn: Array  # (n, L) the step's results
    dqn: Array
    tau_l: Array  # (n, L) the drive's torque after the command faults and the limit
    tau_app: Array  # (n, L) the torque the actuators apply over the hold segment
    h: Array  # (L,) step size per lane
    act: NDArray[np.bool_]  # (L, I) which fault instances act
    moving: NDArray[np.bool_]  # (L,) lanes integrating the current segment
    ok: NDArray[np.bool_]  # (L,) the step's factorizations succeeded
    alive: NDArray[np.bool_]  # (L,) lanes still running
    seg_start: Array  # (L,) the current hold segment
    seg_end: Array
    fst: Array  # (L, max(I, 1), n, FAULT_STATE) the stateful faults' memory
    qs: Array  # (n,) one lane's true state at a sample
    dqs: Array
    qm: Array  # (n,) what the controller measured
    dqm: Array
    tau: Array  # (n,) the controller's command
    M: Array  # (n, n) the nominal M, C, G
    C: Array
    G: Array  # (n,)
    x: Array  # (L, X) controller state of each lane
    x_next: Array  # (X,)
    runs: NDArray[np.int64]  # (L,) the run of each lane
    arm_runs: NDArray[np.int64]  # (L,) the plant arm's row: + B while a payload acts
    q_meas: Array  # (n, L) what each lane's controller measures at the current sample
    dq_meas: Array
    tau_c: Array  # (n, L) each lane's commanded torque at the current sample


def stack_arms(arms: list[tuple[Array, ...]]) -> ArmArrays | TreeArmArrays:
    """Stack per-run arm tuples along a run axis: DH ``(dh, mass, com, inertia, armature,
    gvec)`` into :class:`ArmArrays`, tree ``(parents, R, p, axes, mass, com, inertia,
    armature, gravity)`` into :class:`TreeArmArrays`."""
    cls = ArmArrays if len(arms[0]) == len(ArmArrays._fields) else TreeArmArrays
    k = len(cls._fields)
    return cls(*(np.ascontiguousarray(np.stack([a[i] for a in arms])) for i in range(k)))


def outputs(
    B: int, N: int, n: int, signals: int, instances: int, state: int, sensed: bool = False
) -> Outputs:
    """Output buffers; not NaN-filled: the kernel writes every sample of a run. ``sensed``:
    sensor faults are present, so the measured q and dq are logged too."""
    Nm = N if sensed else 0
    return Outputs(
        *(np.empty((B, N, n)) for _ in range(4)),
        np.empty((B, Nm, n)),
        np.empty((B, Nm, n)),
        np.empty((B, N, signals, n)),
        np.zeros((B, N, instances), dtype=np.int8),
        np.empty((B, state)),
        *(np.zeros(B, dtype=np.int64) for _ in range(3)),
    )
