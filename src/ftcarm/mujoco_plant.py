"""MuJoCo as a second plant: the same sampled closed loop on an independent physics engine.

``simulate_mujoco(scenario, controller) -> SimResult`` runs the sampled-data loop of
:func:`ftcarm.simulator.simulate` (docs/paper.md §3.6) with MuJoCo integrating the plant:

    tau_k       = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)      t_k = k Ts
    tau(t)      = tau_k  for t in [t_k, t_{k+1})                        (zero-order hold)
    plant       M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = actuators(t, tau(t))

with a fault acting for ``onset <= t < end`` and a hold interval that contains an onset or
end split there, as in :func:`ftcarm.oracles.radau.simulate_radau`. The controller is the
same compiled law (:class:`ftcarm.controllers.Controller`); the faults are evaluated from
each component's law (:class:`ftcarm.oracles.radau.Faults`). MuJoCo computes M, C dq and
G itself, from an MJCF model generated from the arm (:func:`mjcf`); nothing of the
built-in plant (:mod:`ftcarm._loop`, :mod:`ftcarm._rnea`, :mod:`ftcarm._dynamics`) runs.

How the torque and the faults enter MuJoCo (docs/mujoco.md): the applied torque
``actuators(t, tau_k)`` (efficiency, bias) goes into ``qfrc_applied`` directly (the model
has no actuators); a fault force ``f(q, dq)`` (friction, slope up to 2000 N·m·s/rad on the
paper arm) is added to ``qfrc_passive`` in MuJoCo's passive callback at every stage of
its RK4 step (``method="rk4"``, the default, step 1e-4 s), so the 4th-order method
integrates the scenario's ODE; :data:`METHODS` lists the alternatives measured.

``mujoco`` is an optional dependency (``pip install 'ftcarm[mujoco]'``).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _loop
from .arm import Arm
from .controllers import Controller
from .errors import ConfigError
from .faults import instance_names, kinds_present
from .faults.payload import loaded_arm
from .oracles.radau import Faults
from .reference import joint_reference
from .result import STATUS_TEXT, SimResult, sample_count, torque_limits
from .tree import ArmModel, from_dh

Array = NDArray[np.float64]

METHODS = {"rk4": "mjINT_RK4", "implicitfast": "mjINT_IMPLICITFAST", "held": "mjINT_RK4"}
"""How the plant is integrated and the fault forces enter it (docs/mujoco.md):

- ``"rk4"`` (default): MuJoCo's RK4; the fault forces are passive forces, computed in
  MuJoCo's ``mjcb_passive`` callback at every stage, so they are part of the ODE the
  4th-order method integrates. Explicit: the step must stay below ~2.8 / max eig(M⁻¹ D)
  (0.23 ms on the paper arm with friction, 0.84 ms on ur5-faults).
- ``"implicitfast"``: MuJoCo's implicitfast (semi-implicit Euler, 1st order); the force
  is linearised at the start of each step, its slope D into ``dof_damping`` (implicit),
  the remainder ``D dq_n - f(dq_n)`` into ``qfrc_applied``: no stiffness step limit.
- ``"held"``: RK4 with ``f(q_n, dq_n)`` held in ``qfrc_applied`` over each step (1st order
  in the force, explicit); kept for the comparison in docs/mujoco.md.
"""
INSTALL_HINT = "the MuJoCo engine needs the `mujoco` package: pip install 'ftcarm[mujoco]'"
DEFAULT_TIMESTEP = 1e-4
"""MuJoCo's step (s) when none is given (docs/mujoco.md: accuracy against cost)."""


def import_mujoco(source: str = "ftcarm.mujoco_plant") -> Any:
    """The ``mujoco`` module, or a one-line :class:`~ftcarm.errors.ConfigError` naming
    ``source`` and ``plant.engine`` (the CLI prints it and exits 2)."""
    try:
        import mujoco
    except ImportError:
        raise ConfigError(source, "plant.engine", INSTALL_HINT) from None
    return mujoco


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v: Any) -> str:
    return " ".join(_num(x) for x in v)


def _quat(R: Array) -> Array:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0.0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def tree_of(arm: Arm | ArmModel) -> ArmModel:
    """The arm as a kinematic tree (a DH arm through :func:`ftcarm.tree.from_dh`, exact)."""
    return arm if isinstance(arm, ArmModel) else from_dh(arm)


def mjcf(arm: Arm | ArmModel, timestep: float = DEFAULT_TIMESTEP) -> str:
    """An MJCF model of ``arm``: one body per joint, nested as the tree.

    Body i's frame is joint i's frame: ``pos``/``quat`` are the joint's placement in its
    parent's frame at q = 0, the hinge sits at the body origin about the joint's axis, and
    ``<inertial>`` gives the mass, the centre of mass and ``fullinertia`` (MuJoCo's order
    ``ixx iyy izz ixy ixz iyz``, the tree's own) about it, in that frame. Armature as the
    tree gives it, no joint damping (the faults set ``dof_damping`` per step), no geoms,
    no contacts, no actuators (the torque is written into ``qfrc_applied``). Gravity is
    the arm's. Numbers are written with ``repr``, exact.
    """
    model = tree_of(arm)
    children: dict[int, list[int]] = {}
    for i, j in enumerate(model.joints):
        children.setdefault(j.parent, []).append(i)

    def body(i: int, depth: int) -> list[str]:
        j = model.joints[i]
        pad = "  " * depth
        lines = [
            f'{pad}<body name="b{i}" pos="{_vec(j.translation)}" quat="{_vec(_quat(j.rotation))}">',
            f'{pad}  <inertial pos="{_vec(j.com)}" mass="{_num(j.mass)}" '
            f'fullinertia="{_vec(j.inertia)}"/>',
            f'{pad}  <joint name="j{i}" type="hinge" pos="0 0 0" axis="{_vec(j.axis)}" '
            f'armature="{_num(j.armature)}" damping="0" limited="false"/>',
        ]
        for c in children.get(i, []):
            lines += body(c, depth + 1)
        return [*lines, f"{pad}</body>"]

    world = [line for r in children.get(-1, []) for line in body(r, 2)]
    return "\n".join([
        f'<mujoco model="{model.name}">',
        '  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false" '
        'boundmass="0" boundinertia="0"/>',
        f'  <option timestep="{_num(timestep)}" gravity="{_vec(model.gravity_vector)}" '
        'integrator="implicitfast">',
        '    <flag contact="disable" constraint="disable"/>',
        "  </option>",
        "  <worldbody>",
        *world,
        "  </worldbody>",
        "</mujoco>",
    ])  # fmt: skip


def build(arm: Arm | ArmModel, timestep: float = DEFAULT_TIMESTEP) -> tuple[Any, Any]:
    """``(MjModel, MjData)`` of :func:`mjcf`; MuJoCo's dof order is the tree's joint order."""
    mujoco = import_mujoco()
    m = mujoco.MjModel.from_xml_string(mjcf(arm, timestep))
    if m.nv != arm.n:
        raise RuntimeError(f"MuJoCo model has {m.nv} dofs, the arm {arm.n}")
    return m, mujoco.MjData(m)


def dynamics(m: Any, d: Any, q: Array, dq: Array) -> tuple[Array, Array]:
    """MuJoCo's mass matrix (``mj_fullM``) and bias forces ``qfrc_bias`` = C(q, dq) dq + G(q)
    at one state (``mj_forward`` at ``qfrc_applied`` = 0)."""
    mujoco = import_mujoco()
    d.qpos[:] = q
    d.qvel[:] = dq
    mujoco.mj_forward(m, d)
    return full_mass_matrix(m, d), d.qfrc_bias.copy()


def full_mass_matrix(m: Any, d: Any) -> Array:
    """The dense mass matrix of the last ``mj_forward`` (``mj_fullM``: ``(m, d, dst)`` in
    MuJoCo 4, ``(m, dst, qM)`` in older releases)."""
    mujoco = import_mujoco()
    M = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, M)
    except TypeError:
        mujoco.mj_fullM(m, M, d.qM)
    return M


class _Faults:
    """The scenario's fault instances, from each component's law (:class:`Faults` of the
    Radau oracle), with the force laws evaluated over all joints at once where the law is
    written in NumPy ufuncs (friction's is), joint by joint otherwise."""

    def __init__(self, faults: Any, n: int, ts: float, tau_max: Any = None) -> None:
        self.inner = Faults(faults, n, ts, tau_max)
        self.n = n
        self.events = self.inner.events
        self.onsets = np.array([it[5] for it in self.inner.items])
        self.ends = np.array([it[6] for it in self.inner.items])
        self.vector_ok = True
        self.active_force = False

    def at(self, t: float) -> None:
        self.inner.at(t)
        self.active_force = any(it[1] == "force" for it in self.inner.active)

    def force(self, q: Array, dq: Array) -> tuple[Array, Array]:
        if not self.vector_ok:
            return self.inner.force(q, dq)
        f = np.zeros(self.n)
        slope = np.zeros(self.n)
        try:
            for _, effect, fn, lv, mask, *_rest in self.inner.active:
                if effect == "force":
                    fi, si = fn(lv.T, q, dq)
                    f += np.where(mask, fi, 0.0)
                    slope += np.where(mask, si, 0.0)
        except (TypeError, ValueError):  # a law written for one joint at a time
            self.vector_ok = False
            return self.inner.force(q, dq)
        return f, slope

    def actuator(self, tau: Array) -> Array:
        return self.inner.actuator(tau)

    def command(self, tau: Array) -> Array:
        return self.inner.command(tau)

    def sensor(self, q: Array, dq: Array, k: int) -> tuple[Array, Array]:
        return self.inner.sensor(q, dq, k)


def simulate_mujoco(
    scenario: Any,
    controller: str = "smc_rbf",
    timestep: float | None = None,
    method: str = "rk4",
    duration: float | None = None,
    progress: bool = False,
) -> SimResult:
    """Run ``scenario`` under ``controller`` with MuJoCo integrating the plant.

    ``timestep`` (s): MuJoCo's step, at most this, each hold interval (or its piece between
    fault events) cut into whole steps; default :data:`DEFAULT_TIMESTEP`. ``duration`` (s)
    overrides the scenario's. Divergence (``max_speed``, ``max_error``) stops the run as
    in the built-in plant. Logs, ``d`` (eq. 2: fault forces - (applied - commanded), at
    t_k+) and the result as :func:`ftcarm.simulator.simulate`'s.
    """
    from .feedback import Progress

    sc = scenario
    mujoco = import_mujoco(sc.source)
    if duration is not None:
        # shortened: a fault after the new end never acts (no file's: not Scenario.replace)
        sim = dataclasses.replace(sc.simulation, duration=duration)
        sc = dataclasses.replace(sc, simulation=sim)
    if controller not in sc.controllers:
        known = ", ".join(sc.controllers)
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r} (it has {known})")
    h_max = DEFAULT_TIMESTEP if timestep is None else float(timestep)
    if not h_max > 0.0:
        raise ValueError(f"timestep must be > 0, got {timestep}")
    sim = sc.simulation
    ts = sim.sample_time
    N = sample_count(sim.duration, ts)
    n = sc.arm.n
    ref = joint_reference(sc.arm, sc.reference, np.arange(N) * ts)
    faults = _Faults(sc.faults, n, ts, torque_limits(sc))
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ctrl = Controller(sc.arm, sc.controllers[controller], ts, q_range=q_range, seed=sc.seed)
    m, d = build(sc.plant_arm, h_max)
    # a payload: a second model of the loaded arm, the state handed over at each switch
    heavy = loaded_arm(sc.plant_arm, sc.faults)
    m_load, d_load = (m, d) if heavy is None else build(heavy, h_max)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    m.opt.integrator = getattr(mujoco.mjtIntegrator, METHODS[method])
    m_load.opt.integrator = m.opt.integrator
    names = ctrl.component.SIGNALS
    logs = {k: np.full((N, n), np.nan) for k in ("q", "dq", "tau", "d", *names)}
    kinds = kinds_present(sc.faults)
    order = [i for k in kinds for i, f in enumerate(sc.faults) if f.kind == k]
    fault_names = instance_names(sc.faults)
    fault_active = np.zeros((N, len(order)), dtype=np.int8)
    x = ctrl.initial_state()
    d.qpos[:] = ref.q[0]
    d.qvel[:] = 0.0
    d.time = 0.0
    q = d.qpos.copy()
    dq = d.qvel.copy()
    cur = d  # the data of the model integrating now
    status, failure = _loop.OK, ""

    calls = [0, 0]  # passive-callback calls with a force fault active; steps that needed one

    def passive(m_: Any, d_: Any) -> None:  # every stage of every step, forces into qfrc_passive
        if faults.active_force and (d_ is d or d_ is d_load):
            f, _ = faults.force(d_.qpos, d_.qvel)
            d_.qfrc_passive -= f
            calls[0] += 1

    previous = mujoco.get_mjcb_passive()
    if method == "rk4":
        mujoco.set_mjcb_passive(passive)
    try:
        with Progress(N, f"{sc.name} {controller} (MuJoCo)", enabled=progress) as bar:
            for k in range(N):
                t = k * ts
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                    status, failure = _loop.NONFINITE, f"at t = {t:.4g} s"
                    break
                if np.any(np.abs(dq) > sim.max_speed) or np.any(
                    np.abs(q - ref.q[k]) > sim.max_error
                ):
                    status = _loop.DIVERGED
                    failure = (f"at t = {t:.4g} s (|dq| > {sim.max_speed:g} rad/s or "
                               f"|q - q_ref| > {sim.max_error:g} rad)")  # fmt: skip
                    break
                faults.at(t)
                qm, dqm = faults.sensor(q, dq, k)
                tau, x, info = ctrl.step(t, qm, dqm, (ref.q[k], ref.dq[k], ref.ddq[k]), x)
                u = faults.command(tau)
                fault_active[k] = (faults.onsets[order] <= t) & (t < faults.ends[order])
                f, _ = faults.force(q, dq)
                dist = f - (faults.actuator(u) - tau)
                for key, val in (("q", q), ("dq", dq), ("tau", tau), ("d", dist), *info.items()):
                    logs[key][k] = val
                if k % 100 == 0:
                    bar.set(k)
                if k == N - 1:
                    break
                t_end = (k + 1) * ts
                cuts = sorted({t, t_end} | {e for e in faults.events if t < e < t_end})
                for a, b in itertools.pairwise(cuts):
                    faults.at(a)
                    calls[1] += faults.active_force
                    mm, dd = (m_load, d_load) if faults.inner.loaded else (m, d)
                    if dd is not cur:  # the payload comes or goes: hand the state over
                        dd.qpos[:], dd.qvel[:], dd.time = cur.qpos, cur.qvel, cur.time
                        cur = dd
                    _hold(mujoco, mm, dd, faults, faults.actuator(u), b - a, h_max, method)
                q = cur.qpos.copy()
                dq = cur.qvel.copy()
            bar.set(N)
    finally:
        mujoco.set_mjcb_passive(previous)
    if method == "rk4" and calls[1] and not calls[0]:  # never silently without the friction
        raise RuntimeError("MuJoCo's passive callback never applied the fault forces")

    ok = status == _loop.OK
    message = (f"completed {N} samples (MuJoCo {mujoco.__version__}, step <= {h_max:g} s)" if ok
               else f"{controller}: {STATUS_TEXT[status]} {failure}")  # fmt: skip
    return SimResult(
        scenario=sc.name, controller=controller, t=ref.t, q_ref=ref.q, dq_ref=ref.dq,
        q=logs["q"], dq=logs["dq"], tau=logs["tau"], d=logs["d"],
        signals={k: logs[k] for k in names}, state_final=np.asarray(x).ravel(), success=ok,
        message=message, phases=sc.phases(), status=STATUS_TEXT[status],
        fault_active=fault_active, fault_names=fault_names,
        torque_limit=None if sc.torque_limit is None else np.array(sc.torque_limit),
    )  # fmt: skip


def _hold(
    mujoco: Any, m: Any, d: Any, faults: _Faults, u: Array, span: float, h_max: float,
    method: str,
) -> None:  # fmt: skip
    """Advance MuJoCo over ``span`` seconds with the applied torque ``u`` held, in whole
    steps of at most ``h_max``; the fault forces as ``method`` says (:data:`METHODS`)."""
    steps = max(1, int(np.ceil(span / h_max - 1e-9)))
    m.opt.timestep = span / steps
    d.qfrc_applied[:] = u
    if not faults.active_force or method == "rk4":  # rk4: the forces in the passive callback
        m.dof_damping[:] = 0.0
        mujoco.mj_step(m, d, steps)
        return
    for _ in range(steps):
        f, slope = faults.force(d.qpos, d.qvel)
        if method == "implicitfast":  # f(dq_n) + D (dq_{n+1} - dq_n), D implicit
            m.dof_damping[:] = slope
            d.qfrc_applied[:] = u + slope * d.qvel - f
        else:  # "held": f(dq_n) held over the step, explicit
            d.qfrc_applied[:] = u - f
        mujoco.mj_step(m, d)
