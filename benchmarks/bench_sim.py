"""Time the paper run: a plain Python + Pinocchio baseline against ftcarm's compiled loop.

    python benchmarks/bench_sim.py [--quick] [--batch N] [--repeat R] [--json PATH]

Everything below runs in one process and prints one report:

(a) baseline: a plain Python loop, Pinocchio dynamics (``crba``,
    ``nonLinearEffects``, ``computeCoriolisMatrix``,
    ``computeGeneralizedGravity``) and NumPy. Plant: semi-implicit Euler with
    implicit friction at h = 1 ms, i.e. per step solve
    ``M (v+ - v)/h = alpha tau - nle(q, v) - b v+ - c tanh(v+/psi)`` for v+ by
    Newton (Jacobian ``M/h + diag(b + c/psi sech^2)``), then ``q+ = q + h v+``.
    Controller (SMC / SMC-RBFNN in NumPy on the Pinocchio M, C, G, consistent
    law, forward Euler) every Ts = 0.01 s, zero-order hold; the paper's faults.
    One full 30 s run per controller (``--quick``: 3 s, extrapolated x10).
(b) ftcarm: ``simulate(paper, controller)`` after warm-up, best of R; also the
    compiled ``run_loop`` alone, and the run predicted from its parts.
(c) ftcarm: ``simulate_batch`` of N paper-like scenarios (alpha ~ U(0.2, 1),
    friction scale on b and c ~ U(0.5, 2), friction onset ~ U(5, 15),
    efficiency onset ~ U(15, 25)) for smc_rbf: wall time, runs/s, threads.
(d) ``make_controller(kind, arm).step`` called from Python: µs per call.

plus a floor estimate (the arithmetic of one plant step and one controller
step, counted by running the kernels' Python sources on counting floats,
against what this machine does per second, measured with Numba loops) and the
RMSE of the baseline against ftcarm's for the same scenario.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import importlib
import json
import math
import os
import platform
import sys
import time
import types
from collections.abc import Callable, Iterator
from typing import Any, ClassVar

import numba
import numpy as np
from _timing import best_of, best_us
from numba import njit

from ftcarm import _codegen
from ftcarm import _dynamics as _generic_dynamics
from ftcarm import _loop as _generic_loop
from ftcarm.controllers import LAWS, make_controller
from ftcarm.faults import Efficiency, Friction, fault_arrays
from ftcarm.metrics import rmse
from ftcarm.oracles.pinocchio_model import pinocchio_arm
from ftcarm.reference import joint_reference
from ftcarm.scenario import Scenario, load_scenario
from ftcarm.simulator import simulate, simulate_batch

CONTROLLERS = ("smc", "smc_rbf")

# The kernels the simulator runs for the paper arm: its generated module
# (ftcarm._codegen; the generic ftcarm._loop with FTCARM_CODEGEN=0). Bound in main()
# before anything below compiles: Numba resolves these globals at compile time.
_loop: Any = _generic_loop
_dynamics: Any = _generic_dynamics


def use_kernels_of(sc: Scenario) -> types.ModuleType:
    """Point this benchmark's compiled parts at the kernels that run ``sc``."""
    global _loop, _dynamics
    sim_mod = importlib.import_module("ftcarm.simulator")
    mod = _codegen.kernels(*sim_mod._inputs(sc, "smc").structure)
    _loop = _dynamics = mod
    return mod


# ---------------------------------------------------------------- (a) the baseline


@dataclasses.dataclass
class BaselineRun:
    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    wall_s: float
    plant_steps: int
    newton_iterations: float  # mean per plant step


def baseline_control(pin: Any, nm: Any, nd: Any, gains: Any, net: Any, ts: float,
                     q: np.ndarray, dq: np.ndarray, qd: np.ndarray, dqd: np.ndarray,
                     ddqd: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The baseline's controller, written plainly: eqs. (10), (13)-(15), (21) and the adaptation
    law with NumPy and Pinocchio's nominal M, C, G. ``gains`` is ``(lambda, k, eta)``; ``net``
    is ``(mu1, mu2, 1/b², law sign, Delta, rho)``, or None for plain SMC. Returns
    ``(tau, W_next)``."""
    lam, kk, eta = gains
    M = pin.crba(nm, nd, q)
    M = np.triu(M) + np.triu(M, 1).T
    C = pin.computeCoriolisMatrix(nm, nd, q, dq)
    G = pin.computeGeneralizedGravity(nm, nd, q)
    e, de = q - qd, dq - dqd
    s = de + lam * e
    tau = M @ (ddqd - lam * de) + C @ (dqd - lam * e) - kk * s + G - eta * np.sign(s)
    if net is None:
        return tau, W
    mu1, mu2, inv_b2, law, gain, leak = net
    H = np.exp(-(np.sum((q - mu1) ** 2, axis=1) + np.sum((qd - mu2) ** 2, axis=1)) * inv_b2)
    tau = tau + W.T @ H
    W = W - ts * gain * (law * np.outer(H, s) + leak * np.linalg.norm(s) * W)
    return tau, W


def _controller_setup(params: Any, n: int) -> tuple[Any, Any, np.ndarray]:
    """``(gains, net, W0)`` for :func:`baseline_control`: Table 1's values, paper centres."""
    gains = tuple(np.asarray(x, dtype=float) for x in (params.lam, params.k, params.eta))
    rbf = params.rbf
    if rbf is None:
        return gains, None, np.zeros((0, n))
    mu = np.full((rbf.neurons, n), rbf.center_value)
    net = (mu, mu, 1.0 / rbf.width**2, LAWS[rbf.law], rbf.gain, rbf.leakage)
    return gains, net, np.zeros((rbf.neurons, n))


def baseline_run(sc: Scenario, controller: str, duration: float, h: float = 1e-3) -> BaselineRun:
    """The closed loop as one would first write it: Python, NumPy, Pinocchio."""
    import pinocchio as pin

    plant, nom = pinocchio_arm(sc.plant_arm), pinocchio_arm(sc.arm)
    pm, pd, nm, nd = plant.model, plant.data, nom.model, nom.data
    ts = sc.simulation.sample_time
    n_samples = round(duration / ts) + 1
    steps_per_sample = round(ts / h)
    t = np.arange(n_samples) * ts
    ref = joint_reference(sc.arm, sc.reference, t)  # input data, outside the timing
    fa = fault_arrays(sc.faults, sc.arm.n)
    t_fric, b, c, psi, t_eff, alpha_fault = (
        fa.fric_onset,
        fa.b,
        fa.c,
        fa.psi,
        fa.eff_onset,
        fa.alpha,
    )
    n = sc.arm.n
    gains, net, W = _controller_setup(sc.controllers[controller], n)
    q_log = np.empty((n_samples, n))
    q, v = ref.q[0].copy(), np.zeros(n)
    newton = 0

    t0 = time.perf_counter()
    for k in range(n_samples):
        q_log[k] = q
        if k == n_samples - 1:
            break
        # controller at t_k, Pinocchio's nominal M, C, G
        tau, W = baseline_control(
            pin, nm, nd, gains, net, ts, q, v, ref.q[k], ref.dq[k], ref.ddq[k], W
        )
        # plant over [t_k, t_k + Ts): semi-implicit Euler, implicit friction by Newton
        tk = k * ts
        fric_on = tk >= t_fric
        tau_eff = alpha_fault * tau if tk >= t_eff else tau
        for _ in range(steps_per_sample):
            Mq = pin.crba(pm, pd, q)
            Mq = np.triu(Mq) + np.triu(Mq, 1).T
            rhs = tau_eff - pin.nonLinearEffects(pm, pd, q, v)
            Mh = Mq / h
            if not fric_on:  # linear in v+: one solve is exact
                v_new = v + np.linalg.solve(Mh, rhs)
                newton += 1
            else:
                v_new = v.copy()
                for _it in range(8):
                    th = np.tanh(v_new / psi)
                    g = Mh @ (v_new - v) - rhs + b * v_new + c * th
                    Jn = Mh + np.diag(b + c / psi * (1.0 - th * th))
                    dv = np.linalg.solve(Jn, g)
                    v_new = v_new - dv
                    newton += 1
                    if np.max(np.abs(dv)) < 1e-12:
                        break
            v = v_new
            q = q + h * v
    wall = time.perf_counter() - t0
    steps = (n_samples - 1) * steps_per_sample
    return BaselineRun(t, q_log, ref.q, wall, steps, newton / max(steps, 1))


def baseline_controller_us(sc: Scenario, kind: str) -> float:
    """µs per call of the baseline's NumPy + Pinocchio controller step."""
    import pinocchio as pin

    nom = pinocchio_arm(sc.arm)
    n = sc.arm.n
    gains, net, W = _controller_setup(sc.controllers[kind], n)
    rng = np.random.default_rng(0)
    q, dq, qd, dqd, ddqd = (rng.uniform(-1, 1, n) for _ in range(5))
    ts = sc.simulation.sample_time
    return best_us(
        lambda: baseline_control(pin, nom.model, nom.data, gains, net, ts, q, dq, qd, dqd, ddqd, W)
    )


# ---------------------------------------------------------------- (c) the scenarios


def robustness_scenarios(sc: Scenario, count: int, seed: int = 0) -> list[Scenario]:
    """Paper-like scenarios with random fault levels and onsets (the robustness sweep)."""
    rng = np.random.default_rng(seed)
    fric = next(f for f in sc.faults if isinstance(f, Friction))
    eff = next(f for f in sc.faults if isinstance(f, Efficiency))
    n = sc.arm.n
    out = []
    for i in range(count):
        alpha = rng.uniform(0.2, 1.0)
        scale = rng.uniform(0.5, 2.0)
        t_fric = rng.uniform(5.0, 15.0)
        t_eff = rng.uniform(15.0, 25.0)
        faults = (
            dataclasses.replace(
                fric,
                viscous=tuple(scale * x for x in np.broadcast_to(fric.viscous, n)),
                coulomb=tuple(scale * x for x in np.broadcast_to(fric.coulomb, n)),
                onset=t_fric,
            ),
            dataclasses.replace(eff, alpha=(alpha,) * n, onset=t_eff),
        )
        out.append(sc.replace(name=f"{sc.name}-sweep-{i}", faults=faults))
    return out


# ---------------------------------------------------------------- machine rates


@njit(cache=False)
def _chain(n: int, x: float) -> float:
    """One dependent chain a = a*x + y: latency-bound scalar arithmetic (2 flops/iter)."""
    a = 1.0
    for _ in range(n):
        a = a * x + 1e-7
    return a


@njit(cache=False)
def _chains8(n: int, x: float) -> float:
    """Eight independent chains: the scalar (or SLP-vector) throughput (16 flops/iter)."""
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 1.0
    for _ in range(n):
        a0 = a0 * x + 1e-7
        a1 = a1 * x + 2e-7
        a2 = a2 * x + 3e-7
        a3 = a3 * x + 4e-7
        a4 = a4 * x + 5e-7
        a5 = a5 * x + 6e-7
        a6 = a6 * x + 7e-7
        a7 = a7 * x + 8e-7
    return a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7


@njit(cache=False)
def _simd(reps: int, a: np.ndarray, x: float) -> float:
    """a[i] = a[i]*x + y over a short array: auto-vectorized mul+add (2 flops/element)."""
    for _ in range(reps):
        for i in range(a.shape[0]):
            a[i] = a[i] * x + 1e-7
    return a[0]


@njit(cache=False)
def _fn_rate(kind: int, xs: np.ndarray, reps: int) -> float:
    acc = 0.0
    for _ in range(reps):
        for x in xs:
            if kind == 0:
                acc += np.tanh(x)
            elif kind == 1:
                acc += np.exp(x)
            elif kind == 2:
                acc += np.sin(x)
            elif kind == 3:
                acc += np.cos(x)
            elif kind == 4:
                acc += np.sqrt(x)
            else:
                acc += 1.0 / x
    return acc


MEASURED = {
    "plant_step_friction": "ros2_step_friction_on",
    "plant_step_no_friction": "ros2_step_friction_off",
}
FUNCS = ("tanh", "exp", "sin", "cos", "sqrt", "div")


def machine_rates() -> dict[str, float]:
    """Operations per second on one core, from compiled Numba loops."""
    out = {}
    for name, fn, flops in (("chain", _chain, 2), ("chains8", _chains8, 16)):
        fn(10, 0.999)
        n = 5_000_000
        dt = best_of(lambda fn=fn, n=n: fn(n, 0.999), 9)
        out[f"flops_{name}"] = flops * n / dt
    a = np.ones(256)
    _simd(1, a, 0.999)
    dt = best_of(lambda: _simd(20_000, a, 0.999), 9)
    out["flops_simd"] = 2 * a.size * 20_000 / dt
    xs = np.linspace(0.1, 1.3, 4096)
    for i, name in enumerate(FUNCS):
        _fn_rate(i, xs, 1)
        reps = 100
        dt = best_of(lambda i=i, reps=reps: _fn_rate(i, xs, reps), 9)
        out[name] = xs.size * reps / dt
    return out


# ---------------------------------------------------------------- operation count


class Counted:
    """A float that counts the arithmetic done on it (for :func:`op_counts`)."""

    __slots__ = ("v",)
    counts: ClassVar[collections.Counter[str]] = collections.Counter()

    def __init__(self, v: float) -> None:
        self.v = float(v)

    @staticmethod
    def _v(x: Any) -> float:
        return x.v if isinstance(x, Counted) else float(x)

    def _op(self, kind: str, value: float) -> Counted:
        Counted.counts[kind] += 1
        return Counted(value)

    def __add__(self, o: Any) -> Counted:
        return self._op("add", self.v + self._v(o))

    __radd__ = __add__

    def __sub__(self, o: Any) -> Counted:
        return self._op("add", self.v - self._v(o))

    def __rsub__(self, o: Any) -> Counted:
        return self._op("add", self._v(o) - self.v)

    def __mul__(self, o: Any) -> Counted:
        return self._op("mul", self.v * self._v(o))

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> Counted:
        return self._op("div", self.v / self._v(o))

    def __rtruediv__(self, o: Any) -> Counted:
        return self._op("div", self._v(o) / self.v)

    def __neg__(self) -> Counted:
        return Counted(-self.v)

    def __abs__(self) -> Counted:
        return Counted(abs(self.v))

    def _cmp(self, o: Any, fn: Callable[[float, float], bool]) -> bool:
        Counted.counts["cmp"] += 1
        return fn(self.v, self._v(o))

    def __lt__(self, o: Any) -> bool:
        return self._cmp(o, float.__lt__)

    def __le__(self, o: Any) -> bool:
        return self._cmp(o, float.__le__)

    def __gt__(self, o: Any) -> bool:
        return self._cmp(o, float.__gt__)

    def __ge__(self, o: Any) -> bool:
        return self._cmp(o, float.__ge__)

    def __float__(self) -> float:
        return self.v


def _counting_numpy() -> types.SimpleNamespace:
    def fn(name: str, f: Callable[[float], float]) -> Callable[[Any], Counted]:
        def call(x: Any) -> Counted:
            Counted.counts[name] += 1
            return Counted(f(Counted._v(x)))

        return call

    def empty(shape: Any, *_: Any) -> np.ndarray:
        a = np.empty(shape, dtype=object)
        a.fill(Counted(0.0))
        return a

    shim = types.SimpleNamespace(**{k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
    shim.empty = shim.zeros = empty
    shim.empty_like = lambda a: empty(a.shape)
    for name, f in (("tanh", math.tanh), ("exp", math.exp), ("sqrt", math.sqrt)):
        setattr(shim, name, fn(name, f))
    shim.sin, shim.cos = fn("sin", math.sin), fn("cos", math.cos)
    return shim


@contextlib.contextmanager
def _python_kernels() -> Iterator[None]:
    """Swap every compiled kernel of the kernel modules for its Python source."""
    saved = []
    shim = _counting_numpy()
    mods = {id(m): m for m in (_loop, _dynamics, _generic_loop, _generic_dynamics)}
    for mod in mods.values():
        for name, obj in list(vars(mod).items()):
            if hasattr(obj, "py_func"):
                saved.append((mod, name, obj))
                setattr(mod, name, obj.py_func)
        saved.append((mod, "np", mod.np))
        mod.np = shim
    try:
        yield
    finally:
        for mod, name, obj in saved:
            setattr(mod, name, obj)


def _obj(a: Any) -> Any:
    if isinstance(a, tuple):
        return tuple(_obj(x) for x in a)
    if isinstance(a, np.ndarray):
        out = np.empty(a.shape, dtype=object)
        for idx in np.ndindex(a.shape):
            out[idx] = Counted(a[idx])
        return out
    if isinstance(a, float):
        return Counted(a)
    return a


def op_counts(sc: Scenario) -> dict[str, dict[str, int]]:
    """Arithmetic of one ROS2 plant step (friction on / off) and one controller sample."""
    from ftcarm.controllers import arm_tuple, controller_arrays
    from ftcarm.faults import fault_arrays

    n = sc.arm.n
    rng = np.random.default_rng(1)
    q, dq, tau = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-20, 20, n)
    fa = fault_arrays(sc.faults, n)
    ta, tc, tm, gamma = _loop.TABLEAUS["ros2"]
    plant = arm_tuple(sc.plant_arm)
    out: dict[str, dict[str, int]] = {}
    with _python_kernels():
        for label, on in (("plant_step_friction", True), ("plant_step_no_friction", False)):
            Counted.counts.clear()
            rws = _loop.make_rosenbrock_workspace(n, 2)
            _loop.rosenbrock_step_ws(
                _obj(plant), _obj(q), _obj(dq), _obj(tau), _obj(fa.b), _obj(fa.c), _obj(fa.psi),
                on, Counted(1e-3), _obj(np.zeros(n)), _obj(np.zeros(n)), rws,
                _obj(ta), _obj(tc), _obj(tm), Counted(gamma),
            )  # fmt: skip
            out[label] = dict(Counted.counts)
        Counted.counts.clear()
        M, hb = _obj(np.zeros((n, n))), _obj(np.zeros(n))
        _dynamics.mass_and_bias_ws(*_obj(plant), _obj(q), _obj(dq), M, hb,
                                   _dynamics.make_workspace(n))  # fmt: skip
        out["mass_and_bias_ws"] = dict(Counted.counts)
        for kind in CONTROLLERS:
            ca = controller_arrays(sc.controllers[kind], n)
            Counted.counts.clear()
            m = ca.mu1.shape[0]
            cws = _loop.make_controller_workspace(n, m)
            _loop.smc_rbf_step_ws(
                _obj(arm_tuple(sc.arm)), _obj(ca.lam), _obj(ca.k), _obj(ca.eta), _obj(ca.mu1.T),
                _obj(ca.mu2.T), Counted(ca.width), Counted(ca.gain), Counted(ca.leak),
                Counted(ca.law_sign), Counted(0.01), _obj(q), _obj(dq), _obj(q * 0.9),
                _obj(dq * 0.9), _obj(dq), _obj(np.ones((m, n))), _obj(np.zeros(n)),
                _obj(np.zeros(n)), _obj(np.zeros(n)), _obj(np.zeros((m, n))), cws,
            )  # fmt: skip
            out[f"controller_{kind}"] = dict(Counted.counts)
    return out


def floor_seconds(counts: dict[str, int], rates: dict[str, float]) -> float:
    """Throughput bound: flops at the independent-chain rate plus each function at its rate."""
    flops = counts.get("add", 0) + counts.get("mul", 0)
    t = flops / rates["flops_chains8"]
    for name in ("tanh", "exp", "sin", "cos", "sqrt", "div"):
        t += counts.get(name, 0) / rates[name]
    return t


# ---------------------------------------------------------------- compiled parts


@njit(cache=False)
def _time_plant(plant, Q, DQ, TAU, fb, fc, fpsi, fric_on, h, ta, tc, tm, gamma):
    n = Q.shape[1]
    rws = _loop.make_rosenbrock_workspace(n, tm.shape[0])
    qn, dqn = np.empty(n), np.empty(n)
    acc = 0.0
    for k in range(Q.shape[0]):
        _loop.rosenbrock_step_ws(plant, Q[k], DQ[k], TAU[k], fb, fc, fpsi, fric_on, h, qn, dqn,
                                 rws, ta, tc, tm, gamma)  # fmt: skip
        acc += qn[0]
    return acc


@njit(cache=False)
def _time_mass_bias(plant, Q, DQ):
    n = Q.shape[1]
    ws = _dynamics.make_workspace(n)
    M, h = np.empty((n, n)), np.empty(n)
    acc = 0.0
    for k in range(Q.shape[0]):
        dh, mass, com, inertia, armature, gvec = plant
        _dynamics.mass_and_bias_ws(dh, mass, com, inertia, armature, gvec, Q[k], DQ[k], M, h, ws)
        acc += M[0, 0] + h[0]
    return acc


@njit(cache=False)
def _time_terms(nom, Q, DQ):
    n = Q.shape[1]
    ws = _dynamics.make_workspace(n)
    M, C, G = np.empty((n, n)), np.empty((n, n)), np.empty(n)
    acc = 0.0
    for k in range(Q.shape[0]):
        dh, mass, com, inertia, armature, gvec = nom
        _dynamics.controller_terms_ws(dh, mass, com, inertia, armature, gvec, Q[k], DQ[k], M, C,
                                      G, ws)  # fmt: skip
        acc += C[0, 1]
    return acc


@njit(cache=False)
def _time_controller(nom, lam, kg, eta, mu1, mu2, width, gain, leak, sign, ts, Q, DQ, QD, DQD,
                     DDQD):  # fmt: skip
    n = Q.shape[1]
    m = mu1.shape[1]
    cws = _loop.make_controller_workspace(n, m)
    W, Wn = np.zeros((m, n)), np.zeros((m, n))
    tau, dh, s = np.empty(n), np.empty(n), np.empty(n)
    acc = 0.0
    for k in range(Q.shape[0]):
        _loop.smc_rbf_step_ws(nom, lam, kg, eta, mu1, mu2, width, gain, leak, sign, ts, Q[k],
                              DQ[k], QD[k], DQD[k], DDQD[k], W, tau, dh, s, Wn, cws)  # fmt: skip
        W[:, :] = Wn
        acc += tau[0]
    return acc


def part_costs(sc: Scenario, logs: Any) -> dict[str, float]:
    """µs per call of each compiled part, inside compiled loops over a run's logged states."""
    from ftcarm.controllers import arm_tuple, controller_arrays
    from ftcarm.faults import fault_arrays

    n = sc.arm.n
    Q, DQ, TAU = (np.ascontiguousarray(logs[k]) for k in ("q", "dq", "tau"))
    QD, DQD = np.ascontiguousarray(logs["q_ref"]), np.ascontiguousarray(logs["dq_ref"])
    DDQD = np.zeros_like(QD)
    fa = fault_arrays(sc.faults, n)
    plant, nom = arm_tuple(sc.plant_arm), arm_tuple(sc.arm)
    tab = _loop.TABLEAUS["ros2"]
    N = Q.shape[0]
    out = {}

    def us(fn: Callable[[], object]) -> float:
        fn()
        return best_of(fn, 15) / N * 1e6

    for on in (True, False):
        out[f"ros2_step_friction_{'on' if on else 'off'}"] = us(
            lambda on=on: _time_plant(plant, Q, DQ, TAU, fa.b, fa.c, fa.psi, on, 1e-3, *tab)
        )
    out["mass_and_bias_ws"] = us(lambda: _time_mass_bias(plant, Q, DQ))
    out["controller_terms_ws"] = us(lambda: _time_terms(nom, Q, DQ))
    for kind in CONTROLLERS:
        ca = controller_arrays(sc.controllers[kind], n)
        mu1, mu2 = (np.ascontiguousarray(c.T) for c in (ca.mu1, ca.mu2))  # (n, m)
        args = (ca.lam, ca.k, ca.eta, mu1, mu2, ca.width, ca.gain, ca.leak, ca.law_sign)
        out[f"controller_{kind}"] = us(
            lambda args=args: _time_controller(nom, *args, 0.01, Q, DQ, QD, DQD, DDQD)
        )
    return out


def run_loop_only(sc: Scenario, controller: str, repeat: int) -> float:
    """Best time (s) of the compiled ``run_loop`` alone (inputs and buffers prepared)."""
    sim_mod = importlib.import_module("ftcarm.simulator")
    inp = sim_mod._inputs(sc, controller)
    n = inp.ref.q.shape[1]
    logs = [np.empty((inp.n_samples, n)) for _ in sim_mod.LOGS]
    *ctrl, W0 = inp.ctrl

    def call() -> object:
        return _loop.run_loop(
            inp.plant, inp.nom, inp.ts, inp.n_samples, inp.substeps,
            inp.ref.q, inp.ref.dq, inp.ref.ddq, inp.ref.q[0].copy(), np.zeros(n),
            *inp.faults, *ctrl, *inp.limits, *_loop.TABLEAUS[inp.integrator], *logs, W0.copy(),
            np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64),  # stop, done
        )  # fmt: skip

    call()
    return best_of(call, repeat)


# ---------------------------------------------------------------- the report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs: a smoke test")
    parser.add_argument("--batch", type=int, default=None, help="scenarios in (c) (default 1000)")
    parser.add_argument("--repeat", type=int, default=None, help="rounds for (b) (best kept)")
    parser.add_argument(
        "--substeps",
        type=int,
        default=None,
        help="plant steps per sample (default: the scenario's)",
    )
    parser.add_argument("--json", help="also write every number to this JSON file")
    parser.add_argument(
        "--cli", action="store_true", help="also time `ftcarm run paper` cold and warm (~30 s)"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    B = args.batch if args.batch is not None else (40 if quick else 1000)
    repeat = args.repeat if args.repeat is not None else (3 if quick else 10)
    base_duration = 3.0 if quick else 30.0
    report: dict[str, Any] = {"quick": quick}
    # (c) builds its scenarios from `sc`, so --substeps applies to the batch too.

    import pinocchio as pin

    sc = load_scenario("paper")
    if args.substeps is not None:
        sc = sc.replace(simulation=dataclasses.replace(sc.simulation, substeps=args.substeps))
    kernels = use_kernels_of(sc)
    T = sc.simulation.duration
    ts = sc.simulation.sample_time
    n_samples = round(T / ts) + 1
    plant_steps = (n_samples - 1) * sc.simulation.substeps
    print("# bench_sim: the paper run, baseline (Python + Pinocchio) vs ftcarm (Numba)")
    print(
        f"# Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
        f", pinocchio {pin.__version__}, {platform.machine()}, {os.cpu_count()} CPUs, "
        f"numba threads {numba.get_num_threads()}, load average {os.getloadavg()[0]:.2f} "
        f"(other processes share these cores: times are best-of)"
    )
    report["substeps"] = sc.simulation.substeps
    report["kernels"] = kernels.__name__
    print(f"# kernels: {kernels.__name__} ({getattr(kernels, '__file__', 'ftcarm._loop')})")
    print(
        f"# paper scenario: {T:g} s, Ts = {ts:g} s ({n_samples} samples), "
        f"{sc.simulation.substeps} {sc.simulation.integrator} plant steps per sample "
        f"({plant_steps} plant steps/run)"
    )
    report["machine"] = {
        "cpus": os.cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "loadavg_start": os.getloadavg()[0],
    }

    # warm up: compile or load every kernel once
    t0 = time.perf_counter()
    ftc = {name: simulate(sc, name) for name in CONTROLLERS}
    simulate_batch(robustness_scenarios(sc, 2, seed=99), "smc_rbf")
    print(f"# warm-up (cache load or compile + first runs): {time.perf_counter() - t0:.2f} s")

    # ---- (a)
    print()
    print("## (a) baseline: Python loop, Pinocchio + NumPy, semi-implicit Euler h = 1 ms")
    if quick:
        print(f"#   --quick: {base_duration:g} s runs, times extrapolated linearly to {T:g} s")
    base: dict[str, BaselineRun] = {}
    base_30: dict[str, float] = {}
    for name in CONTROLLERS:
        r = baseline_run(sc, name, base_duration)
        base[name] = r
        base_30[name] = r.wall_s * T / base_duration
        note = ""
        if base_duration != T:
            note = f" (measured {r.wall_s:.3f} s over {base_duration:g} s)"
        print(
            f"  {name:8s} {base_30[name]:8.3f} s per {T:g} s run{note}; {r.plant_steps} plant "
            f"steps, {r.wall_s / r.plant_steps * 1e6:.1f} µs per plant step incl. controller, "
            f"{r.newton_iterations:.2f} Newton iterations per step"
        )
    report["baseline"] = {
        k: {"s_per_run": base_30[k], "measured_s": v.wall_s, "duration": base_duration,
            "newton_per_step": v.newton_iterations}
        for k, v in base.items()
    }  # fmt: skip

    # ---- (b)
    print()
    print(f"## (b) ftcarm.simulate, one paper run, best of {repeat} after warm-up")
    one: dict[str, float] = {}
    kernel: dict[str, float] = {}
    for name in CONTROLLERS:
        one[name] = best_of(lambda name=name: simulate(sc, name), repeat)
        try:
            kernel[name] = run_loop_only(sc, name, repeat)
        except (AttributeError, TypeError) as exc:  # private API changed under us
            kernel[name] = math.nan
            print(f"  (run_loop alone not timed: {exc})")
        print(
            f"  {name:8s} simulate {one[name] * 1e3:8.2f} ms   run_loop alone "
            f"{kernel[name] * 1e3:8.2f} ms   ratio vs (a): {base_30[name] / one[name]:7.1f}x   "
            f"{1.0 / one[name]:6.1f} runs/s on one core   "
            f"{one[name] / plant_steps * 1e6:.2f} µs per plant step incl. controller"
        )
    report["simulate"] = {
        k: {"s": one[k], "run_loop_s": kernel[k], "ratio_vs_baseline": base_30[k] / one[k]}
        for k in CONTROLLERS
    }

    # parts, and the run they predict
    logs = {
        "q": ftc["smc_rbf"].q, "dq": ftc["smc_rbf"].dq, "tau": ftc["smc_rbf"].tau,
        "q_ref": ftc["smc_rbf"].q_ref, "dq_ref": ftc["smc_rbf"].dq_ref,
    }  # fmt: skip
    parts = part_costs(sc, logs)
    report["parts_us"] = parts
    fric_on_share = (T - 10.0) / T
    ros2_mean = (
        fric_on_share * parts["ros2_step_friction_on"]
        + (1 - fric_on_share) * parts["ros2_step_friction_off"]
    )
    print("  where the time goes (µs per call, compiled loop over the run's states):")
    for key, val in parts.items():
        print(f"    {key:28s} {val:8.3f}")
    for name in CONTROLLERS:
        plant_ms = plant_steps * ros2_mean * 1e-3
        ctrl_ms = n_samples * parts[f"controller_{name}"] * 1e-3
        print(
            f"    predicted {name:8s}: plant {plant_ms:6.1f} ms + controller {ctrl_ms:5.1f} ms = "
            f"{plant_ms + ctrl_ms:6.1f} ms (run_loop measured {kernel[name] * 1e3:.1f} ms; "
            f"plant share {plant_ms / (plant_ms + ctrl_ms):.0%}; of a ROS2 step, "
            f"2 x mass_and_bias = {2 * parts['mass_and_bias_ws'] / ros2_mean:.0%})"
        )

    # ---- floor
    print()
    print("## floor: arithmetic per step (kernels' Python source on counting floats) vs machine")
    rates = machine_rates()
    report["machine"]["rates_per_s"] = rates
    print(
        "  machine, one core: "
        f"{rates['flops_chains8'] / 1e9:.2f} Gflop/s (8 independent mul+add chains), "
        f"{rates['flops_chain'] / 1e9:.2f} Gflop/s (one dependent chain), "
        f"{rates['flops_simd'] / 1e9:.2f} Gflop/s (SIMD, auto-vectorized array loop); per second: "
        + ", ".join(f"{k} {rates[k] / 1e6:.0f}M" for k in FUNCS)
    )
    counts = op_counts(sc)
    report["op_counts"] = counts
    floors = {}
    for key, c in counts.items():
        floors[key] = floor_seconds(c, rates)
        desc = ", ".join(f"{k} {v}" for k, v in sorted(c.items()))
        measured = parts.get(MEASURED.get(key, key), math.nan)
        print(
            f"  {key:24s} {desc}  -> floor {floors[key] * 1e6:.3f} µs, measured {measured:.3f} µs "
            f"({measured / (floors[key] * 1e6):.1f}x)"
        )
    fric_steps = round(plant_steps * fric_on_share)
    for name in CONTROLLERS:
        run_floor = (
            fric_steps * floors["plant_step_friction"]
            + (plant_steps - fric_steps) * floors["plant_step_no_friction"]
            + n_samples * floors[f"controller_{name}"]
        )
        flops = (
            fric_steps * _flops(counts["plant_step_friction"])
            + (plant_steps - fric_steps) * _flops(counts["plant_step_no_friction"])
            + n_samples * _flops(counts[f"controller_{name}"])
        )
        floors[f"run_{name}"] = run_floor
        print(
            f"  one {name} run: {flops / 1e6:.0f} Mflop + functions -> floor {run_floor * 1e3:.1f} "
            f"ms on one core (simulate is {one[name] / run_floor:.1f}x the floor); "
            f"batch floor on {numba.get_num_threads()} threads: "
            f"{numba.get_num_threads() / run_floor:.0f} runs/s "
            f"(up to x{rates['flops_simd'] / rates['flops_chains8']:.1f} on the flops if "
            f"vectorized across runs)"
        )
    report["floor_s"] = floors

    # ---- (c)
    print()
    print(f"## (c) simulate_batch: {B} paper-like scenarios, smc_rbf")
    scen = robustness_scenarios(sc, B, seed=0)
    t0 = time.perf_counter()
    res = simulate_batch(scen, "smc_rbf")
    wall = time.perf_counter() - t0
    ok = int(sum(bool(r.success) for r in res))
    sim_mod = importlib.import_module("ftcarm.simulator")
    t0 = time.perf_counter()
    for s_ in scen:
        sim_mod._inputs(s_, "smc_rbf")
    prep = time.perf_counter() - t0
    per_run = wall / B
    print(
        f"  {B} runs in {wall:.2f} s: {B / wall:.1f} runs/s on {numba.get_num_threads()} numba "
        f"threads ({ok}/{B} succeeded); {per_run * 1e3:.2f} ms wall per run, "
        f"{base_30['smc_rbf'] / per_run:.0f}x one (a) run; Python-side input preparation alone "
        f"{prep:.2f} s ({prep / wall:.0%})"
    )
    threads = numba.get_num_threads()
    sub = scen[: min(B, 50)]
    numba.set_num_threads(1)
    try:
        one_thread = best_of(lambda: simulate_batch(sub, "smc_rbf"), 2)
    finally:
        numba.set_num_threads(threads)
    rate1 = len(sub) / one_thread
    par_eff = (B / wall) / (threads * rate1)
    print(
        f"  the first {len(sub)} on 1 thread: {rate1:.1f} runs/s per core, so {threads} idle "
        f"cores would give ~{threads * rate1:.0f} runs/s; the {threads}-thread batch reached "
        f"{par_eff:.0%} of that (load average now {os.getloadavg()[0]:.2f}: other processes "
        f"take cores, and a static prange split waits for its slowest thread)"
    )
    report["batch"] = {
        "runs": B, "wall_s": wall, "runs_per_s": B / wall, "succeeded": ok,
        "numba_threads": numba.get_num_threads(), "prep_s": prep,
        "ratio_vs_baseline": base_30["smc_rbf"] / per_run, "parallel_efficiency": par_eff,
        "runs_per_s_one_thread": rate1,
    }  # fmt: skip
    del res

    # ---- (d)
    print()
    print("## (d) controller step from Python (what a 1 kHz hardware loop calls)")
    rng = np.random.default_rng(0)
    n = sc.arm.n
    q, dq = ftc["smc_rbf"].q[500], ftc["smc_rbf"].dq[500]
    ref = (ftc["smc_rbf"].q_ref[500], ftc["smc_rbf"].dq_ref[500], rng.normal(size=n) * 0.1)
    report["controller_us"] = {}
    for kind in CONTROLLERS:
        ctrl = make_controller(kind, sc.arm, sc.controllers[kind], sample_time=ts)
        state = ctrl.initial_state()
        us = best_us(lambda ctrl=ctrl, state=state: ctrl.step(0.0, q, dq, ref, state))
        b_us = baseline_controller_us(sc, kind)
        report["controller_us"][kind] = {"ftcarm_step": us, "baseline_numpy_pinocchio": b_us}
        print(
            f"  {kind:8s} make_controller(...).step {us:7.2f} µs per call "
            f"(compiled part {parts[f'controller_{kind}']:.2f} µs; the rest is Python and "
            f"dispatch); baseline NumPy + Pinocchio step {b_us:7.2f} µs"
        )

    # ---- RMSE check
    print()
    print("## RMSE (deg) per joint: baseline (a) vs ftcarm, same scenario")
    if quick:
        print(f"#   --quick: over the first {base_duration:g} s only")
    report["rmse_deg"] = {}
    for name in CONTROLLERS:
        b = base[name]
        f = ftc[name]
        k = b.t.size
        eb = b.q - b.q_ref
        ef = f.q[:k] - f.q_ref[:k]
        rb, rf = rmse(b.t, eb), rmse(b.t, ef)
        dq_max = np.degrees(np.max(np.abs(b.q - f.q[:k]), axis=0))
        report["rmse_deg"][name] = {"baseline": rb.tolist(), "ftcarm": rf.tolist()}
        print(f"  {name:8s} baseline {np.round(rb, 4).tolist()}")
        print(f"  {'':8s} ftcarm   {np.round(rf, 4).tolist()}")
        print(f"  {'':8s} max |q_baseline - q_ftcarm| (deg) {np.round(dq_max, 4).tolist()}")
        if not quick:
            for t0_, t1_ in ((0.0, 10.0), (10.0, 20.0), (20.0, None)):
                pb = rmse(b.t, eb, t0_, t1_)
                pf = rmse(b.t, ef, t0_, t1_)
                print(
                    f"  {'':8s} phase [{t0_:g}, {t1_ if t1_ else T:g}): baseline "
                    f"{np.round(pb, 3).tolist()}  ftcarm {np.round(pf, 3).tolist()}"
                )

    # ---- ftcarm run, end to end
    if args.cli:
        print()
        print("## `ftcarm run paper` end to end (subprocess; figures included)")
        report["cli_s"] = cli_times()
        for label, dt in report["cli_s"].items():
            print(f"  {label:6s} {dt:6.2f} s")

    # ---- summary
    print()
    print("## summary")
    for name in CONTROLLERS:
        ratio = base_30[name] / one[name]
        print(
            f"  {name:8s} one paper run {one[name] * 1e3:.1f} ms, {ratio:.1f}x the baseline "
            f"(target >= 50x: {'met' if ratio >= 50 else 'NOT met'}); floor "
            f"{floors[f'run_{name}'] * 1e3:.1f} ms"
        )
    rps = B / wall
    print(
        f"  batch: {rps:.1f} runs/s on {numba.get_num_threads()} threads (target >= 100: "
        f"{'met' if rps >= 100 else 'NOT met'})"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2, default=float)
        print(f"# wrote {args.json}")
    return 0


def cli_times() -> dict[str, float]:
    """Wall time of ``python -m ftcarm run paper``: fresh caches (Numba's and ftcarm's
    generated kernels, so cold includes code generation and compiling), then the same."""
    import subprocess
    import tempfile

    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as dest:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, FTCARM_CACHE_DIR=cache)
        for i, label in enumerate(("cold", "warm", "warm2")):
            cmd = [sys.executable, "-m", "ftcarm", "run", "paper", "--out", f"{dest}/r{i}"]
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            out[label] = time.perf_counter() - t0
    return out


def _flops(c: dict[str, int]) -> int:
    return c.get("add", 0) + c.get("mul", 0) + c.get("div", 0)


if __name__ == "__main__":
    sys.exit(main())
