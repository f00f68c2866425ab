"""A run's result: :class:`SimResult` (the logs at the controller samples, their metrics,
figures and tables), the statuses a run ends with, and the sample grid.

Every engine makes one (the compiled loop of :mod:`ftcarm.sim.simulator`, and the Python
sampled loop of :mod:`ftcarm.sim.sampled_loop` that the Radau oracle and the MuJoCo plant run
on); this module depends on none of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftcarm import components
from ftcarm.codegen import integrators
from ftcarm.components.metrics import Phase, onsets_of, rmse, rmse_table, run_metrics
from ftcarm.sim import logs

Array = NDArray[np.float64]

STATUS_TEXT = {
    integrators.OK: "ok",
    integrators.DIVERGED: "diverged",
    integrators.NONFINITE: "non-finite state",
    integrators.INTERRUPTED: "interrupted",
}
PLANT_FAILED = "plant failed"
"""The status of a run whose plant could not be advanced over a hold interval (a Python-side
plant's integrator failed: :class:`ftcarm.sim.sampled_loop.PlantFailure`)."""


@dataclass
class SimResult:
    """Logs of one run at the controller samples; time on axis 0.

    ``q, dq, q_ref, tau, d`` are (N, n): joint angles and rates, reference, commanded
    torque and lumped uncertainty d_t (eq. 2). ``signals`` holds the controller's own
    signals by name, (N, n) each; ``d_hat`` (the RBF estimate D̂; zero for a controller
    without an estimate) and ``s`` (the sliding variable; NaN for one without) are two of
    them. ``fault_active`` (N, I) says which fault instance acted at each sample
    (``fault_names``). With sensor faults, ``q_meas`` and ``dq_meas`` are what the
    controller measured (None otherwise: it measured q, dq); the metrics use the true
    state. ``state_final`` is the controller's final state (``W_final`` the
    RBF weights as (m, n)). SI units, radians.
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
    signals: dict[str, Array]
    state_final: Array
    success: bool
    message: str
    phases: tuple[Phase, ...] = field(default=())
    status: str = "ok"  # "ok", "diverged", "non-finite state" or "plant failed"
    fault_active: Array | None = None
    fault_names: tuple[str, ...] = ()
    torque_limit: Array | None = None  # (n,) the plant's actuator limits, N·m; None: none
    # what the controller measured, where sensor faults made it differ from q, dq (N, n)
    q_meas: Array | None = None
    dq_meas: Array | None = None

    @property
    def d_hat(self) -> Array:
        """The controller's estimate D̂ of d, its signal of role ``"estimate"`` (zero where it
        has none), (N, n)."""
        return self.signals.get(components.role_signal("estimate"), np.zeros_like(self.q))

    @property
    def s(self) -> Array:
        """The sliding variable, its signal of role ``"sliding"`` (NaN for a controller
        without one), (N, n)."""
        return self.signals.get(components.role_signal("sliding"), np.full_like(self.q, np.nan))

    @property
    def W_final(self) -> Array:
        """The final RBF weights (m, n) (the final state as one row per neuron)."""
        return self.state_final.reshape(-1, self.q.shape[1])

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
        return rmse(self.t, self.error, t0, t1, degrees=degrees)

    @property
    def onsets(self) -> list[float]:
        """The samples at which a fault instance turns on."""
        return onsets_of(self.t, self.fault_active)

    def metrics(self) -> dict[str, Any]:
        """Every metric of :mod:`ftcarm.components.metrics`, overall, per phase and after each fault
        onset (lists per joint)."""
        return run_metrics(self.t, self.error, self.tau, self.phases, self.onsets,
                           self.torque_limit)  # fmt: skip

    def summary(self) -> dict[str, Any]:
        out = rmse_table(self.t, self.error, self.phases)
        out["metrics"] = self.metrics()
        return out

    def plot(self, **kw: Any) -> Any:
        """Figure of tracking, error, estimate and torques (see :mod:`ftcarm.outputs.plots`)."""
        from ftcarm.outputs.plots import plot_result

        return plot_result(self, **kw)

    def to_frame(self) -> Any:
        """The logs as a :class:`pandas.DataFrame`, one row per sample, units in the column
        names (``t_s``, ``q_rad_j1``, ``tau_Nm_j2``, ``active_friction.1``; :mod:`ftcarm.sim.logs`).
        Needs pandas (``pip install 'ftcarm[pandas]'``)."""
        return logs.frame(self)

    def to_mat(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the logs as a MATLAB ``.mat`` file (:func:`ftcarm.sim.logs.save_mat`: ``t``,
        ``q``, ``tau``... as N x n matrices, ``units``, ``fault_active``); an existing file
        is replaced only with ``overwrite=True``."""
        return logs.save_mat(self, path, overwrite)


def torque_limits(scenario: Any) -> Array:
    """The scenario's actuator torque limits per joint, inf where there are none."""
    lim = getattr(scenario, "torque_limit", None)
    return np.full(scenario.arm.n, np.inf) if lim is None else np.asarray(lim, dtype=float)


def sample_count(duration: float, ts: float) -> int:
    """Number of controller samples t = 0, Ts, ..., duration."""
    return round(duration / ts) + 1
