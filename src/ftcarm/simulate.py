"""Simulation of one scenario (or a batch) under one controller.

``simulate(scenario, controller="smc_rbf") -> SimResult``. The loop itself is
compiled (:func:`ftcarm._loop.run_loop`); this module turns the scenario into
arrays before it and wraps the logs after it. Time is on axis 0 of every log.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _loop
from .arm import Arm
from .controllers import arm_tuple, controller_arrays
from .faults import fault_arrays
from .metrics import Phase, rmse_table
from .reference import JointReference, joint_reference

Array = NDArray[np.float64]

STATUS_TEXT = {_loop.OK: "ok", _loop.DIVERGED: "diverged", _loop.NONFINITE: "non-finite state"}


@dataclass
class SimResult:
    """Logs of one run at the controller samples; time on axis 0.

    ``q, dq, q_ref, tau, d, d_hat, s`` are (N, n): joint angles and rates,
    reference, commanded torque, lumped uncertainty d_t (eq. 2), its RBF
    estimate D̂, and the sliding variable. SI units, radians.
    """

    scenario: str
    controller: str
    t: Array
    q: Array
    dq: Array
    q_ref: Array
    dq_ref: Array
    tau: Array
    d: Array
    d_hat: Array
    s: Array
    W_final: Array
    success: bool
    message: str
    phases: tuple[Phase, ...] = field(default=())

    @property
    def error(self) -> Array:
        """Tracking error ``e = q - q_ref`` (N, n), radians."""
        return self.q - self.q_ref

    @property
    def estimation_error(self) -> Array:
        """``d_t - D̂`` (N, n), N·m."""
        return self.d - self.d_hat

    def rmse(self, degrees: bool = True, t0: float | None = None, t1: float | None = None) -> Array:
        """RMSE per joint, eq. (31), over the samples in ``[t0, t1)`` (all by default).

        The last phase of a run includes its final sample, so the phases of the
        paper, ``[0,10), [10,20), [20,30]``, together cover every sample once.
        """
        from .metrics import rmse

        return rmse(self.t, self.error, t0, t1, degrees=degrees)

    def summary(self) -> dict[str, Any]:
        return rmse_table(self.t, self.error, self.phases)

    def plot(self, **kw: Any) -> Any:
        """Figure of tracking, error, estimate and torques (see :mod:`ftcarm.plots`)."""
        from .plots import plot_result

        return plot_result(self, **kw)


@functools.lru_cache(maxsize=64)
def _reference_cached(arm: Arm, reference: Any, ts: float, n_samples: int) -> JointReference:
    t = np.arange(n_samples) * ts
    return joint_reference(arm, reference, t)


def sample_count(duration: float, ts: float) -> int:
    """Number of controller samples t = 0, Ts, ..., duration."""
    return round(duration / ts) + 1


def snap_to_samples(t_on: float, ts: float) -> float:
    """An onset within 1e-9 Ts of a sample instant is put exactly on it (k * Ts)."""
    if not np.isfinite(t_on):
        return t_on
    k = round(t_on / ts)
    return k * ts if abs(t_on / ts - k) < 1e-9 else t_on


def simulate(scenario: Any, controller: str = "smc_rbf") -> SimResult:
    """Run ``scenario`` (a :class:`~ftcarm.scenario.Scenario`) under one of its controllers."""
    sc = scenario
    if controller not in sc.controllers:
        known = ", ".join(sc.controllers)
        raise KeyError(f"scenario {sc.name!r} has no controller {controller!r} (it has {known})")
    sim = sc.simulation
    ts = sim.sample_time
    n_samples = sample_count(sim.duration, ts)
    nominal: Arm = sc.arm
    plant: Arm = sc.plant_arm
    ref = _reference_cached(nominal, sc.reference, ts, n_samples)
    n = nominal.n
    fa = fault_arrays(sc.faults, n)
    q_range = (ref.q.min(axis=0), ref.q.max(axis=0))
    ca = controller_arrays(sc.controllers[controller], n, q_range, sc.seed)
    logs = {k: np.empty((n_samples, n)) for k in ("q", "dq", "tau", "d", "d_hat", "s")}
    W = ca.W0.copy()
    status, k_fail, joint = _loop.run_loop(
        arm_tuple(plant), arm_tuple(nominal), ts, n_samples, sim.substeps,
        ref.q, ref.dq, ref.ddq, ref.q[0].copy(), np.zeros(n),
        snap_to_samples(fa.fric_onset, ts), fa.b, fa.c, fa.psi,
        snap_to_samples(fa.eff_onset, ts), fa.alpha,
        ca.lam, ca.k, ca.eta, ca.mu1, ca.mu2, ca.width, ca.gain, ca.leak, ca.law_sign,
        sim.max_speed, sim.max_error,
        logs["q"], logs["dq"], logs["tau"], logs["d"], logs["d_hat"], logs["s"], W,
    )  # fmt: skip
    ok = status == _loop.OK
    if ok:
        message = f"completed {n_samples} samples"
    else:
        what = STATUS_TEXT[int(status)]
        message = (
            f"{controller}: {what} at t = {k_fail * ts:.4g} s, joint {joint + 1} "
            f"(|dq| > {sim.max_speed:g} rad/s or |q - q_ref| > {sim.max_error:g} rad "
            "or a non-finite value)"
        )
    return SimResult(
        scenario=sc.name, controller=controller, t=ref.t, q_ref=ref.q, dq_ref=ref.dq,
        W_final=W, success=ok, message=message, phases=sc.phases(), **logs,
    )  # fmt: skip
