"""Time the paper run: a plain Python + Pinocchio baseline against ftcarm's compiled loop.

    python benchmarks/bench_sim.py [--quick] [--batch N] [--lanes L] [--repeat R] [--json PATH]

Everything below runs in one process and prints one report:

(a) baseline: a plain Python loop, Pinocchio dynamics (``crba``,
    ``nonLinearEffects``, ``computeCoriolisMatrix``,
    ``computeGeneralizedGravity``) and NumPy. Plant: semi-implicit Euler with
    implicit friction at h = 1 ms, i.e. per step solve
    ``M (v+ - v)/h = alpha tau - nle(q, v) - b v+ - c tanh(v+/psi)`` for v+ by
    Newton (Jacobian ``M/h + diag(b + c/psi sech^2)``), then ``q+ = q + h v+``.
    Controller (SMC / SMC-RBFNN in NumPy on the Pinocchio M, C, G, consistent
    law, forward Euler) every Ts = 0.01 s, zero-order hold; the scenario's
    Friction and Efficiency faults (read from ``sc.faults``: one of each at most).
    One full 30 s run per controller (``--quick``: 3 s, extrapolated x10).
(b) ftcarm: ``simulate(paper, controller)`` after warm-up, best of R; also the
    compiled kernel alone (the generated module's ``run_chunk`` for one run, its
    inputs prepared as ``simulator._run_group`` does), and the run predicted from
    its parts (one ROSW2 step, the plant dynamics, the controller's nominal terms and
    one controller sample, each timed in a compiled loop over the run's states).
(c) ftcarm: ``simulate_batch`` of N paper-like scenarios (alpha ~ U(0.2, 1),
    friction scale on b and c ~ U(0.5, 2), friction onset ~ U(5, 15),
    efficiency onset ~ U(15, 25)) for smc_rbf: wall time, runs/s, threads; with
    ``--lanes`` runs per SIMD group (default ``simulator.DEFAULT_LANES``) and with
    ``lanes=0`` (one run per chunk).
(d) ``make_controller(kind, arm).step`` called from Python: µs per call.

plus a floor estimate and the RMSE of the baseline against ftcarm's for the same
scenario. The floor: the arithmetic of one plant step (friction on / off), one plant
dynamics evaluation, the nominal terms and one controller sample, counted by running
the generated kernel module's own Python source (the file Numba compiles:
``mod.__file__``, with the loop template's pieces ``rosenbrock_step``, ``cholesky``,
``cho_solve`` and the hooks ``plant_dynamics``, ``nominal_terms``, ``fault_force``,
the controller component's ``step``) uncompiled, NJ = 4, NL = 1, NS = 2, on NumPy
object arrays of counting floats. Counted: float additions and subtractions
("add"), multiplications, divisions, comparisons and the calls of tanh, exp, sqrt,
sin and cos; not counted: negation, abs, index arithmetic, loads and stores, and
anything the compiler folds away. The floor is those operations at what this machine
does per second on one core (Numba loops: independent mul+add chains, each function).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import json
import math
import os
import platform
import sys
import time
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import numba
import numpy as np
from _timing import best_of, best_us
from numba import njit

from ftcarm import codegen
from ftcarm.components.controllers import LAWS
from ftcarm.components.faults import Efficiency, Friction
from ftcarm.components.metrics import rmse
from ftcarm.components.reference import joint_reference
from ftcarm.config.scenario import Scenario, load_scenario
from ftcarm.model import kernel_data
from ftcarm.oracles.pinocchio_model import pinocchio_arm
from ftcarm.sim import run_inputs, simulator
from ftcarm.sim.controller import make_controller
from ftcarm.sim.simulator import simulate, simulate_batch

CONTROLLERS = ("smc", "smc_rbf")


def kernels_of(sc: Scenario, controller: str, lanes: int = 1) -> types.ModuleType:
    """The generated kernel module that runs ``sc`` under ``controller`` (``lanes`` lanes)."""
    return codegen.kernels(run_inputs.run_inputs(sc, controller).parts(lanes))


# ---------------------------------------------------------------- (a) the baseline


@dataclasses.dataclass
class BaselineRun:
    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    wall_s: float
    plant_steps: int
    newton_iterations: float  # mean per plant step


@dataclasses.dataclass
class BaselineFaults:
    """The scenario's faults as the baseline uses them: per-joint arrays, zero friction and
    alpha = 1 on the joints a fault does not name; onsets and ends in seconds."""

    fric_onset: float
    fric_end: float
    b: np.ndarray
    c: np.ndarray
    psi: np.ndarray
    eff_onset: float
    eff_end: float
    alpha: np.ndarray


def baseline_faults(sc: Scenario) -> BaselineFaults:
    """Read the Friction and Efficiency dataclasses of ``sc.faults`` (one of each at most)."""
    n = sc.arm.n
    fric = [f for f in sc.faults if isinstance(f, Friction)]
    eff = [f for f in sc.faults if isinstance(f, Efficiency)]
    other = [f for f in sc.faults if not isinstance(f, Friction | Efficiency)]
    if len(fric) > 1 or len(eff) > 1 or other:
        raise SystemExit("the baseline handles one Friction and one Efficiency fault at most")
    out = BaselineFaults(math.inf, math.inf, np.zeros(n), np.zeros(n), np.ones(n),
                         math.inf, math.inf, np.ones(n))  # fmt: skip
    if fric:
        f = fric[0]
        m = f.mask(n)
        out.fric_onset, out.fric_end = f.onset, f.end
        out.b = np.where(m, np.broadcast_to(np.asarray(f.viscous, dtype=float), n), 0.0)
        out.c = np.where(m, np.broadcast_to(np.asarray(f.coulomb, dtype=float), n), 0.0)
        out.psi = np.where(m, np.broadcast_to(np.asarray(f.psi, dtype=float), n), 1.0)
    if eff:
        e = eff[0]
        out.eff_onset, out.eff_end = e.onset, e.end
        out.alpha = np.where(e.mask(n), np.broadcast_to(np.asarray(e.alpha, dtype=float), n), 1.0)
    return out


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
    fa = baseline_faults(sc)
    b, c, psi, alpha_fault = fa.b, fa.c, fa.psi, fa.alpha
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
        fric_on = fa.fric_onset <= tk < fa.fric_end
        tau_eff = alpha_fault * tau if fa.eff_onset <= tk < fa.eff_end else tau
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
    "plant_step_friction": "rosw2_step_friction_on",
    "plant_step_no_friction": "rosw2_step_friction_off",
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
    """NumPy, except that float arrays are object arrays of :class:`Counted` and the
    functions the kernels call count themselves."""

    def fn(name: str, f: Callable[[float], float]) -> Callable[[Any], Counted]:
        def call(x: Any) -> Counted:
            Counted.counts[name] += 1
            return Counted(f(Counted._v(x)))

        return call

    def filled(value: float) -> Callable[..., np.ndarray]:
        def make(shape: Any, dtype: Any = float) -> np.ndarray:
            if np.dtype(dtype) != np.float64:  # bool and integer arrays stay real
                return np.full(shape, value, dtype=dtype)
            a = np.empty(shape, dtype=object)
            a.fill(Counted(value))
            return a

        return make

    shim = types.SimpleNamespace(**{k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
    shim.empty = shim.zeros = filled(0.0)
    shim.ones = filled(1.0)
    shim.empty_like = lambda a: shim.empty(a.shape, a.dtype if a.dtype != object else float)
    for name, f in (("tanh", math.tanh), ("exp", math.exp), ("sqrt", math.sqrt),
                    ("sin", math.sin), ("cos", math.cos)):  # fmt: skip
        setattr(shim, name, fn(name, f))
    # controller_sample's input checks: not arithmetic, so not counted
    shim.isfinite = np.vectorize(lambda x: math.isfinite(Counted._v(x)), otypes=[bool])
    return shim


def _identity_njit(*args: Any, **_kw: Any) -> Any:
    """``njit`` for the uncompiled copy: ``@njit(...)`` and ``@njit`` leave the function."""
    if len(args) == 1 and callable(args[0]):
        return args[0]
    return lambda f: f


@contextlib.contextmanager
def _python_kernels(mod: types.ModuleType) -> Iterator[dict[str, Any]]:
    """The generated module ``mod`` as uncompiled Python on counting floats: its source file
    executed anew without Numba (``njit`` is the identity) in a namespace whose ``np`` is
    :func:`_counting_numpy`; the compiled functions it imports (the controller component's
    law, the fault components' forces, :mod:`ftcarm.dynamics.dh`) are swapped for their
    Python sources in their own modules, with the same NumPy, until the block ends."""
    shim = _counting_numpy()
    src = Path(mod.__file__).read_text()
    head = "from numba import njit\n"
    assert head in src, f"{mod.__file__}: no `{head.strip()}` line; update this benchmark"
    ns: dict[str, Any] = {"__name__": f"{mod.__name__}_counting", "njit": _identity_njit}
    exec(compile(src.replace(head, ""), mod.__file__, "exec"), ns)
    saved: list[tuple[Any, str, Any]] = []

    def swap(space: Any, name: str, value: Any) -> None:
        saved.append((space, name, getattr(space, name)))
        setattr(space, name, value)

    seen: set[str] = set()
    todo = [v.py_func.__module__ for v in ns.values() if hasattr(v, "py_func")]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        dep = sys.modules[name]
        for attr, obj in list(vars(dep).items()):
            if hasattr(obj, "py_func"):
                todo.append(obj.py_func.__module__)
                swap(dep, attr, obj.py_func)
        if hasattr(dep, "np"):
            swap(dep, "np", shim)
    for name, obj in list(ns.items()):
        if hasattr(obj, "py_func"):
            ns[name] = obj.py_func
    ns["np"] = shim
    try:
        yield ns
    finally:
        for space, name, obj in reversed(saved):
            setattr(space, name, obj)


def _obj(a: Any) -> Any:
    """Float arrays and floats as counting ones; tuples (named tuples too) element by element."""
    if isinstance(a, tuple):
        items = [_obj(x) for x in a]
        return type(a)(*items) if hasattr(a, "_fields") else tuple(items)
    if isinstance(a, np.ndarray) and a.dtype == np.float64:
        out = np.empty(a.shape, dtype=object)
        for idx in np.ndindex(a.shape):
            out[idx] = Counted(a[idx])
        return out
    if isinstance(a, float):
        return Counted(a)
    return a


def _lane(x: np.ndarray) -> np.ndarray:
    """One run's vector as the lane-major ``(NJ, 1)`` the template takes."""
    return np.ascontiguousarray(np.asarray(x, dtype=float)[:, None])


def op_counts(sc: Scenario) -> dict[str, dict[str, int]]:
    """Arithmetic of one ROSW2 plant step (friction on / off), one plant dynamics evaluation,
    the nominal terms and one controller sample, from the generated modules' Python source."""
    n = sc.arm.n
    rng = np.random.default_rng(1)
    q, dq, tau = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-20, 20, n)
    out: dict[str, dict[str, int]] = {}
    inp = run_inputs.run_inputs(sc, "smc_rbf")
    if sc.simulation.integrator != "rosw2":
        inp = dataclasses.replace(inp, integrator="rosw2")
    fric = [g for g, name in enumerate(inp.fault_names) if name.startswith("friction.")]
    with _python_kernels(codegen.kernels(inp.parts(1))) as K:
        assert (K["NJ"], K["NL"], K["NS"]) == (n, 1, 2), (K["NJ"], K["NL"], K["NS"])
        plant = _obj(inp.plant)
        runs = np.zeros(1, dtype=np.int64)
        for label, on in (("plant_step_friction", True), ("plant_step_no_friction", False)):
            act = np.zeros((1, len(inp.fault_names)), dtype=np.bool_)
            act[0, fric] = on
            Counted.counts.clear()
            K["rosenbrock_step"](
                plant, runs, runs, _obj(_lane(q)), _obj(_lane(dq)), _obj(_lane(tau)), act,
                _obj(np.full(1, 1e-3)), _obj(np.zeros((n, 1))), _obj(np.zeros((n, 1))),
                np.ones(1, dtype=np.bool_), K["make_step_workspace"](),
            )  # fmt: skip
            out[label] = dict(Counted.counts)
        Counted.counts.clear()
        K["plant_dynamics"](plant.arm, runs, _obj(_lane(q)), _obj(_lane(dq)),
                            _obj(np.zeros((n, n, 1))), _obj(np.zeros((n, 1))),
                            K["make_dynamics_workspace"]())  # fmt: skip
        out["plant_dynamics"] = dict(Counted.counts)
    for kind in CONTROLLERS:
        inp = run_inputs.run_inputs(sc, kind)
        nom = _obj(tuple(a[0] for a in inp.ctrl.nom))
        with _python_kernels(codegen.kernels(inp.parts(1))) as K:
            if kind == "smc_rbf":
                Counted.counts.clear()
                K["nominal_terms"](nom, _obj(q), _obj(dq), _obj(np.zeros((n, n))),
                                   _obj(np.zeros((n, n))), _obj(np.zeros(n)),
                                   K["make_nominal_workspace"]())  # fmt: skip
                out["nominal_terms"] = dict(Counted.counts)
            X = inp.ctrl.state0.shape[1]
            S = len(inp.component.SPEC.signal_names)
            Counted.counts.clear()
            K["controller_sample"](
                nom, _obj(inp.ctrl.params[0]), _obj(np.ones(X)), Counted(0.01), 0.0, _obj(q),
                _obj(dq), _obj(q * 0.9), _obj(dq * 0.9), _obj(dq), _obj(np.zeros(n)),
                _obj(np.zeros(X)), _obj(np.zeros((S, n))),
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


def _part_timers(mod: types.ModuleType) -> types.SimpleNamespace:
    """Compiled loops that call one piece of the generated module ``mod`` (NL = 1) per
    logged state of a run, so that nothing is loop-invariant; each returns a checksum.
    Each loop is compiled with ``_nrt=False``, its scratch allocated by a wrapper, as the
    loop template's ``run_lanes`` is: with reference counts the pieces time up to twice
    what they cost in a run (docs/performance.md)."""

    @njit(cache=False, _nrt=False)
    def _plant_steps(plant, act, Q, DQ, TAU, sws, q, dq, tau, qn, dqn, hh, ok, runs):
        N, n = Q.shape
        acc = 0.0
        for k in range(N):
            for i in range(n):
                q[i, 0] = Q[k, i]
                dq[i, 0] = DQ[k, i]
                tau[i, 0] = TAU[k, i]
            ok[0] = True
            mod.rosenbrock_step(plant, runs, runs, q, dq, tau, act, hh, qn, dqn, ok, sws)
            acc += qn[0, 0]
        return acc

    @njit(cache=False)
    def plant_steps(plant, act, Q, DQ, TAU, h):
        n = Q.shape[1]
        return _plant_steps(plant, act, Q, DQ, TAU, mod.make_step_workspace(), np.empty((n, 1)),
                            np.empty((n, 1)), np.empty((n, 1)), np.empty((n, 1)),
                            np.empty((n, 1)), np.full(1, h), np.ones(1, dtype=np.bool_),
                            np.zeros(1, dtype=np.int64))  # fmt: skip

    @njit(cache=False, _nrt=False)
    def _dynamics(plant, Q, DQ, dws, q, dq, M, h, runs):
        N, n = Q.shape
        acc = 0.0
        for k in range(N):
            for i in range(n):
                q[i, 0] = Q[k, i]
                dq[i, 0] = DQ[k, i]
            mod.plant_dynamics(plant.arm, runs, q, dq, M, h, dws)
            acc += M[0, 0, 0] + h[0, 0]
        return acc

    @njit(cache=False)
    def dynamics(plant, Q, DQ):
        n = Q.shape[1]
        return _dynamics(plant, Q, DQ, mod.make_dynamics_workspace(), np.empty((n, 1)),
                         np.empty((n, 1)), np.empty((n, n, 1)), np.empty((n, 1)),
                         np.zeros(1, dtype=np.int64))  # fmt: skip

    @njit(cache=False, _nrt=False)
    def _terms(nom, Q, DQ, nws, M, C, G):
        N = Q.shape[0]
        acc = 0.0
        for k in range(N):
            mod.nominal_terms(nom, Q[k], DQ[k], M, C, G, nws)
            acc += C[0, 1] + G[0]
        return acc

    @njit(cache=False)
    def terms(nom, Q, DQ):
        n = Q.shape[1]
        return _terms(nom, Q, DQ, mod.make_nominal_workspace(), np.empty((n, n)),
                      np.empty((n, n)), np.empty(n))  # fmt: skip

    @njit(cache=False, _nrt=False)
    def _controller(nom, params, ts, Q, DQ, QD, DQD, DDQD, nws, cw, M, C, G, x, xn, tau, sig):
        N = Q.shape[0]
        X = x.shape[0]
        acc = 0.0
        for k in range(N):
            mod.nominal_terms(nom, Q[k], DQ[k], M, C, G, nws)
            mod.controller_step(params, x, ts, k * ts, Q[k], DQ[k], QD[k], DQD[k], DDQD[k],
                                M, C, G, tau, xn, sig, cw)  # fmt: skip
            for j in range(X):
                x[j] = xn[j]
            acc += tau[0]
        return acc

    @njit(cache=False)
    def controller(nom, params, x0, S, ts, Q, DQ, QD, DQD, DDQD):
        n = Q.shape[1]
        X = x0.shape[0]
        cw = np.empty(mod.controller_workspace(params, X))
        return _controller(nom, params, ts, Q, DQ, QD, DQD, DDQD, mod.make_nominal_workspace(),
                           cw, np.empty((n, n)), np.empty((n, n)), np.empty(n), x0.copy(),
                           np.empty(X), np.empty(n), np.empty((S, n)))  # fmt: skip

    return types.SimpleNamespace(plant_steps=plant_steps, dynamics=dynamics, terms=terms,
                                 controller=controller)  # fmt: skip


def part_costs(sc: Scenario, logs: Any) -> dict[str, float]:
    """µs per call of each compiled part, inside compiled loops over a run's logged states."""
    Q, DQ, TAU = (np.ascontiguousarray(logs[k]) for k in ("q", "dq", "tau"))
    QD, DQD = np.ascontiguousarray(logs["q_ref"]), np.ascontiguousarray(logs["dq_ref"])
    DDQD = np.zeros_like(QD)
    N = Q.shape[0]
    ts = sc.simulation.sample_time
    h = ts / sc.simulation.substeps
    out = {}

    def us(fn: Callable[[], object]) -> float:
        fn()
        return best_of(fn, 15) / N * 1e6

    inp = run_inputs.run_inputs(sc, "smc_rbf")
    timers = _part_timers(codegen.kernels(inp.parts(1)))
    fric = [g for g, name in enumerate(inp.fault_names) if name.startswith("friction.")]
    for on in (True, False):
        act = np.zeros((1, len(inp.fault_names)), dtype=np.bool_)
        act[0, fric] = on
        out[f"rosw2_step_friction_{'on' if on else 'off'}"] = us(
            lambda act=act: timers.plant_steps(inp.plant, act, Q, DQ, TAU, h)
        )
    out["plant_dynamics"] = us(lambda: timers.dynamics(inp.plant, Q, DQ))
    nom = tuple(a[0] for a in inp.ctrl.nom)
    out["nominal_terms"] = us(lambda: timers.terms(nom, Q, DQ))
    for kind in CONTROLLERS:
        inp_k = run_inputs.run_inputs(sc, kind)
        tk = timers if kind == "smc_rbf" else _part_timers(codegen.kernels(inp_k.parts(1)))
        args = (
            inp_k.ctrl.params[0],
            inp_k.ctrl.state0[0],
            len(inp_k.component.SPEC.signal_names),
            ts,
        )
        out[f"controller_{kind}"] = us(
            lambda tk=tk, args=args: tk.controller(nom, *args, Q, DQ, QD, DQD, DDQD)
        )
    return out


def kernel_only(sc: Scenario, controller: str, repeat: int) -> float:
    """Best time (s) of the compiled ``run_chunk`` alone for one run, its inputs and output
    buffers prepared as ``simulator._run_group`` prepares them."""
    inp = run_inputs.run_inputs(sc, controller)
    plant, ctrl, sim = run_inputs.stack_models([inp])
    ref = run_inputs.references([inp])
    n = inp.ref.q.shape[1]
    instances = sum(f.onset.shape[1] for f in plant.faults)
    out = kernel_data.outputs(1, inp.n_samples, n, len(inp.component.SPEC.signal_names), instances,
                         ctrl.state0.shape[1])  # fmt: skip
    mod = codegen.kernels(inp.parts(1))
    stop, done = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)

    def call() -> object:
        return mod.run_chunk(plant, ctrl, sim, ref, out, stop, done, 0, 1)

    call()
    assert int(out.status[0]) == 0, f"run_chunk alone: status {int(out.status[0])}"
    return best_of(call, repeat)


def friction_share(sc: Scenario) -> float:
    """The fraction of the run with friction acting (the Friction fault's onset to end)."""
    T = sc.simulation.duration
    fr = [f for f in sc.faults if isinstance(f, Friction)]
    if not fr:
        return 0.0
    return max(0.0, min(fr[0].end, T) - min(fr[0].onset, T)) / T


# ---------------------------------------------------------------- the report


def batch_rates(scen: list[Scenario], lanes: int) -> dict[str, Any]:
    """``simulate_batch`` of ``scen`` with ``lanes``: wall time, then the first few runs on
    one thread (whole groups of lanes), for the parallel efficiency."""
    B = len(scen)
    t0 = time.perf_counter()
    res = simulate_batch(scen, "smc_rbf", lanes=lanes)
    wall = time.perf_counter() - t0
    ok = int(sum(bool(r.success) for r in res))
    del res
    threads = numba.get_num_threads()
    sub = scen[: min(B, max(50, 2 * lanes))]
    numba.set_num_threads(1)
    try:
        one_thread = best_of(lambda: simulate_batch(sub, "smc_rbf", lanes=lanes), 2)
    finally:
        numba.set_num_threads(threads)
    rate1 = len(sub) / one_thread
    return {
        "lanes": lanes, "runs": B, "wall_s": wall, "runs_per_s": B / wall, "succeeded": ok,
        "numba_threads": threads, "runs_per_s_one_thread": rate1, "one_thread_runs": len(sub),
        "parallel_efficiency": (B / wall) / (threads * rate1),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs: a smoke test")
    parser.add_argument("--batch", type=int, default=None, help="scenarios in (c) (default 1000)")
    parser.add_argument(
        "--lanes",
        type=int,
        default=simulator.DEFAULT_LANES,
        help=f"runs per SIMD group in (c) (default {simulator.DEFAULT_LANES}; lanes=0 is "
        "timed too)",
    )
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
    lanes = args.lanes
    if lanes <= 0:
        parser.error("--lanes must be > 0 (lanes=0 is timed besides it)")
    base_duration = 3.0 if quick else 30.0
    report: dict[str, Any] = {"quick": quick}
    # (c) builds its scenarios from `sc`, so --substeps applies to the batch too.

    import pinocchio as pin

    sc = load_scenario("paper")
    if args.substeps is not None:
        sc = sc.replace(simulation=dataclasses.replace(sc.simulation, substeps=args.substeps))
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
    mods = {name: kernels_of(sc, name) for name in CONTROLLERS}
    mods[f"smc_rbf, {lanes} lanes"] = kernels_of(sc, "smc_rbf", lanes)
    report["kernels"] = {k: m.__name__ for k, m in mods.items()}
    for label, m in mods.items():
        print(f"# kernels, {label}: {m.__name__} ({m.__file__})")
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
    warm = robustness_scenarios(sc, 2, seed=99)
    for la in (lanes, 0):
        simulate_batch(warm, "smc_rbf", lanes=la)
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
            kernel[name] = kernel_only(sc, name, repeat)
        except (AttributeError, TypeError) as exc:  # private API changed under us
            kernel[name] = math.nan
            print(f"  (run_chunk alone not timed: {exc})")
        print(
            f"  {name:8s} simulate {one[name] * 1e3:8.2f} ms   run_chunk alone "
            f"{kernel[name] * 1e3:8.2f} ms   ratio vs (a): {base_30[name] / one[name]:7.1f}x   "
            f"{1.0 / one[name]:6.1f} runs/s on one core   "
            f"{one[name] / plant_steps * 1e6:.2f} µs per plant step incl. controller"
        )
    report["simulate"] = {
        k: {"s": one[k], "run_chunk_s": kernel[k], "ratio_vs_baseline": base_30[k] / one[k]}
        for k in CONTROLLERS
    }

    # parts, and the run they predict
    logs = {
        "q": ftc["smc_rbf"].q, "dq": ftc["smc_rbf"].dq, "tau": ftc["smc_rbf"].tau,
        "q_ref": ftc["smc_rbf"].q_ref, "dq_ref": ftc["smc_rbf"].dq_ref,
    }  # fmt: skip
    parts = part_costs(sc, logs)
    report["parts_us"] = parts
    fric_on_share = friction_share(sc)
    rosw2_mean = (
        fric_on_share * parts["rosw2_step_friction_on"]
        + (1 - fric_on_share) * parts["rosw2_step_friction_off"]
    )
    print("  where the time goes (µs per call, compiled loop over the run's states):")
    for key, val in parts.items():
        print(f"    {key:28s} {val:8.3f}")
    for name in CONTROLLERS:
        plant_ms = plant_steps * rosw2_mean * 1e-3
        ctrl_ms = n_samples * parts[f"controller_{name}"] * 1e-3
        print(
            f"    predicted {name:8s}: plant {plant_ms:6.1f} ms + controller {ctrl_ms:5.1f} ms = "
            f"{plant_ms + ctrl_ms:6.1f} ms (run_chunk measured {kernel[name] * 1e3:.1f} ms; "
            f"plant share {plant_ms / (plant_ms + ctrl_ms):.0%}; of a ROSW2 step, "
            f"2 x plant_dynamics = {2 * parts['plant_dynamics'] / rosw2_mean:.0%})"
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
    for s_ in scen:
        run_inputs.run_inputs(s_, "smc_rbf")
    prep = time.perf_counter() - t0
    batches = {}
    for la in (lanes, 0):
        r = batch_rates(scen, la)
        batches[la] = r
        per_run = r["wall_s"] / B
        what = f"lanes={la} ({la} runs per SIMD group)" if la else "lanes=0 (one run per chunk)"
        print(
            f"  {what}: {B} runs in {r['wall_s']:.2f} s: {r['runs_per_s']:.1f} runs/s on "
            f"{r['numba_threads']} numba threads ({r['succeeded']}/{B} succeeded); "
            f"{per_run * 1e3:.2f} ms wall per run, {base_30['smc_rbf'] / per_run:.0f}x one (a) "
            f"run; Python-side input preparation alone {prep:.2f} s ({prep / r['wall_s']:.0%})"
        )
        threads = r["numba_threads"]
        print(
            f"    the first {r['one_thread_runs']} on 1 thread: {r['runs_per_s_one_thread']:.1f} "
            f"runs/s per core, so {threads} idle cores would give "
            f"~{threads * r['runs_per_s_one_thread']:.0f} runs/s; the {threads}-thread batch "
            f"reached {r['parallel_efficiency']:.0%} of that (load average now "
            f"{os.getloadavg()[0]:.2f}: other processes take cores, and the last chunk of "
            f"runs finishes alone)"
        )
        r["prep_s"] = prep
        r["ratio_vs_baseline"] = base_30["smc_rbf"] / per_run
    report["batch"] = batches[lanes]
    report["batch_lanes0"] = batches[0]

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
    rps = report["batch"]["runs_per_s"]
    print(
        f"  batch: {rps:.1f} runs/s on {numba.get_num_threads()} threads with lanes={lanes} "
        f"(target >= 100: {'met' if rps >= 100 else 'NOT met'}); lanes=0: "
        f"{report['batch_lanes0']['runs_per_s']:.1f} runs/s"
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
