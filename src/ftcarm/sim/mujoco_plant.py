"""MuJoCo as a second plant: the same sampled closed loop on an independent physics engine.

``simulate_mujoco(scenario, controller) -> SimResult`` runs the one Python sampled loop
(:func:`ftcarm.sim.sampled_loop.sampled_loop`, the sampled-data semantics of
:func:`ftcarm.sim.simulator.simulate`, docs/integrator.md §2) with :class:`MujocoPlant`
integrating the plant:

    tau_k       = controller(t_k, q(t_k), dq(t_k), ref_k, state_k)      t_k = k Ts
    tau(t)      = tau_k  for t in [t_k, t_{k+1})                        (zero-order hold)
    plant       M(q) q'' + C(q, dq) dq + G(q) + fault forces(t, q, dq) = actuators(t, tau(t))

with a fault acting for ``onset <= t < end`` and a hold interval that contains an onset or
end split there, as for the Radau oracle (:class:`ftcarm.oracles.radau.RadauPlant`, a plant
of the same loop). The controller is the same compiled law
(:class:`ftcarm.sim.controller.Controller`); the faults are evaluated from each component's
law (:class:`ftcarm.sim.sampled_loop.FaultSchedule`). MuJoCo computes M, C dq and
G itself, from an MJCF model generated from the arm (:func:`mjcf`); nothing of the
built-in plant (:mod:`ftcarm.codegen.integrators`, :mod:`ftcarm.dynamics.rnea`,
:mod:`ftcarm.dynamics.dh`) runs.

How the torque and the faults enter MuJoCo (docs/mujoco.md): the applied torque
``actuators(t, tau_k)`` (efficiency, bias) goes into ``qfrc_applied`` directly (the model
has no actuators); a fault force ``f(q, dq)`` (friction, slope up to 2000 N·m·s/rad on the
paper arm) is added to ``qfrc_passive`` in MuJoCo's passive callback at every stage of
its RK4 step (``method="rk4"``, the default, step 1e-4 s), so the 4th-order method
integrates the scenario's ODE; :data:`METHODS` lists the alternatives measured.

``mujoco`` is an optional dependency (``pip install 'ftcarm[mujoco]'``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm.components.faults.payload import loaded_arm
from ftcarm.errors import ConfigError
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import PythonController
from ftcarm.sim.result import SimResult
from ftcarm.sim.sampled_loop import FaultSchedule, sampled_loop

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


def import_mujoco(source: str = "ftcarm.sim.mujoco_plant") -> Any:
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


def mjcf(model: ArmModel, timestep: float = DEFAULT_TIMESTEP) -> str:
    """An MJCF model of the arm ``model``: one body per joint, nested as the tree.

    Body i's frame is joint i's frame: ``pos``/``quat`` are the joint's placement in its
    parent's frame at q = 0, the hinge sits at the body origin about the joint's axis, and
    ``<inertial>`` gives the mass, the centre of mass and ``fullinertia`` (MuJoCo's order
    ``ixx iyy izz ixy ixz iyz``, the tree's own) about it, in that frame. Armature as the
    tree gives it, no joint damping (the faults set ``dof_damping`` per step), no geoms,
    no contacts, no actuators (the torque is written into ``qfrc_applied``). Gravity is
    the arm's. Numbers are written with ``repr``, exact.
    """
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


def build(arm: ArmModel, timestep: float = DEFAULT_TIMESTEP) -> tuple[Any, Any]:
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


class MujocoPlant:
    """The plant for :func:`~ftcarm.sim.sampled_loop.sampled_loop` on MuJoCo: ``arm`` (and a
    payload's ``loaded`` arm, a second model the state is handed to while it acts) as
    :func:`mjcf` models, advanced over each piece of a hold interval in whole steps of at
    most ``timestep`` (default :data:`DEFAULT_TIMESTEP`), the fault forces entering as
    ``method`` says (:data:`METHODS`). ``source`` names what asked for MuJoCo in the
    one-line error without it."""

    def __init__(self, arm: ArmModel, loaded: ArmModel | None = None,
                 timestep: float | None = None, method: str = "rk4",
                 source: str = "ftcarm.sim.mujoco_plant") -> None:  # fmt: skip
        self.mujoco = mujoco = import_mujoco(source)
        self.h_max = DEFAULT_TIMESTEP if timestep is None else float(timestep)
        if not self.h_max > 0.0:
            raise ValueError(f"timestep must be > 0, got {timestep}")
        self.m, self.d = build(arm, self.h_max)
        self.m_load, self.d_load = (self.m, self.d) if loaded is None else build(loaded, self.h_max)
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.method = method
        self.m.opt.integrator = getattr(mujoco.mjtIntegrator, METHODS[method])
        self.m_load.opt.integrator = self.m.opt.integrator
        self.name = f"MuJoCo {mujoco.__version__}, step <= {self.h_max:g} s"
        self.faults = FaultSchedule((), arm.n, 1.0)
        self.active = self.faults.active(0.0)
        self.active_force = False
        self.cur = self.d  # the data of the model integrating now
        self.calls = 0  # passive-callback calls that applied fault forces
        self._callback = self._passive

    def reset(self, q0: Array, dq0: Array, faults: FaultSchedule) -> None:
        for m, d in ((self.m, self.d), (self.m_load, self.d_load)):
            self.mujoco.mj_resetData(m, d)
        self.d.qpos[:] = q0
        self.d.qvel[:] = dq0
        self.d.time = 0.0
        self.cur = self.d
        self.faults = faults

    def state(self) -> tuple[Array, Array]:
        return self.cur.qpos.copy(), self.cur.qvel.copy()

    def advance(self, u: Array, t0: float, t1: float) -> None:
        self.active = self.faults.active(t0)
        self.active_force = self.faults.forced(self.active)
        m, d = (self.m_load, self.d_load) if self.faults.loaded(self.active) else (self.m, self.d)
        if d is not self.cur:  # the payload comes or goes: hand the state over
            d.qpos[:], d.qvel[:], d.time = self.cur.qpos, self.cur.qvel, self.cur.time
            self.cur = d
        calls = self.calls
        previous = self.mujoco.get_mjcb_passive()
        if self.method == "rk4":
            self.mujoco.set_mjcb_passive(self._callback)
        try:
            self._hold(m, d, u, t1 - t0)
        finally:
            self.mujoco.set_mjcb_passive(previous)
        if self.method == "rk4" and self.active_force and self.calls == calls:
            # never silently without the friction
            raise RuntimeError("MuJoCo's passive callback never applied the fault forces")

    def _passive(self, m: Any, d: Any) -> None:
        """MuJoCo's passive callback, at every stage of every step: the fault forces into
        ``qfrc_passive``."""
        if self.active_force and (d is self.d or d is self.d_load):
            f, _ = self.faults.force(self.active, d.qpos, d.qvel)
            d.qfrc_passive -= f
            self.calls += 1

    def _hold(self, m: Any, d: Any, u: Array, span: float) -> None:
        """Advance MuJoCo over ``span`` seconds with the applied torque ``u`` held, in whole
        steps of at most ``h_max``; the fault forces as ``method`` says (:data:`METHODS`)."""
        mujoco = self.mujoco
        steps = max(1, int(np.ceil(span / self.h_max - 1e-9)))
        m.opt.timestep = span / steps
        d.qfrc_applied[:] = u
        if not self.active_force or self.method == "rk4":  # rk4: the forces in the callback
            m.dof_damping[:] = 0.0
            mujoco.mj_step(m, d, steps)
            return
        for _ in range(steps):
            f, slope = self.faults.force(self.active, d.qpos, d.qvel)
            if self.method == "implicitfast":  # f(dq_n) + D (dq_{n+1} - dq_n), D implicit
                m.dof_damping[:] = slope
                d.qfrc_applied[:] = u + slope * d.qvel - f
            else:  # "held": f(dq_n) held over the step, explicit
                d.qfrc_applied[:] = u - f
            mujoco.mj_step(m, d)


def simulate_mujoco(
    scenario: Any,
    controller: str | PythonController = "smc_rbf",
    timestep: float | None = None,
    method: str = "rk4",
    duration: float | None = None,
    progress: bool = False,
) -> SimResult:
    """Run ``scenario`` under ``controller`` (one of its controllers by name, or one of
    the user's own: :class:`~ftcarm.sim.controller.PythonController`) with MuJoCo
    integrating the plant (:class:`MujocoPlant` in :func:`~ftcarm.sim.sampled_loop.sampled_loop`).

    ``timestep`` (s): MuJoCo's step, at most this, each hold interval (or its piece between
    fault events) cut into whole steps; default :data:`DEFAULT_TIMESTEP`. ``duration`` (s)
    overrides the scenario's. Divergence (``max_speed``, ``max_error``) stops the run as
    in the built-in plant. Logs, ``d`` (eq. 2: fault forces - (applied - commanded), at
    t_k+) and the result as :func:`ftcarm.sim.simulator.simulate`'s.
    """
    arm = scenario.plant_arm
    plant = MujocoPlant(arm, loaded_arm(arm, scenario.faults), timestep, method, scenario.source)
    return sampled_loop(scenario, controller, plant, duration=duration, progress=progress)
