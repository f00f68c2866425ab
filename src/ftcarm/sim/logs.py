"""A run's logs as named columns: units in the names, joints counted from 1.

One naming rule for every table a user reads (the run's CSV, :meth:`SimResult.to_frame`,
:meth:`SimResult.to_mat`): a per-joint quantity is ``<name>_<unit>_j<k>`` (``q_rad_j1``,
``tau_Nm_j3``), the time ``t_s``; units are SI, ASCII (``rad_s`` is rad/s, ``Nm`` is N·m).
A fault instance's activity is ``active_<kind>.<i>`` (``active_friction.1``), instances
counted from 1 as in :attr:`SimResult.fault_names`.

This module reads a result's attributes and knows nothing else of the simulator (pandas
and scipy.io are imported only when a frame or a MAT file is made).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ftcarm import components

LOG_UNITS = {
    "q": "rad", "q_ref": "rad", "dq": "rad_s", "dq_ref": "rad_s", "tau": "Nm", "d": "Nm",
    "q_meas": "rad", "dq_meas": "rad_s",
}  # fmt: skip
"""The unit of each per-joint log the loop writes, as it appears in column names; the
controllers' signals have theirs in their specs (:func:`units`)."""


def units() -> dict[str, str]:
    """The unit of every per-joint log, the controllers' signals' included
    (:func:`ftcarm.components.signal_units`)."""
    loop = list(LOG_UNITS.items())
    signals = components.signal_units()
    return {**dict(loop[:6]), **signals, **dict(loop[6:])}  # the signals after d, as logged


PANDAS_HINT = "pip install 'ftcarm[pandas]'"


def column(name: str, joint: int) -> str:
    """The column of joint ``joint`` (from 0 here, shown from 1) of log ``name``."""
    unit = units().get(name)
    return f"{name}_{unit}_j{joint + 1}" if unit else f"{name}_j{joint + 1}"


def per_joint(result: Any) -> dict[str, np.ndarray]:
    """Every per-joint log of ``result`` (N, n) by name: states, reference, torque, d_t, the
    controller's signals and, with sensor faults, what it measured."""
    logs = {name: getattr(result, name) for name in ("q", "q_ref", "dq", "dq_ref", "tau", "d")}
    logs.update(result.signals)
    for name in ("q_meas", "dq_meas"):
        if getattr(result, name) is not None:
            logs[name] = getattr(result, name)
    return logs


def columns(result: Any) -> dict[str, np.ndarray]:
    """``t_s``, every per-joint log as one column per joint, and each fault instance's
    activity: ``{column name: (N,) array}``."""
    out: dict[str, np.ndarray] = {"t_s": np.asarray(result.t)}
    for name, values in per_joint(result).items():
        for j in range(values.shape[1]):
            out[column(name, j)] = values[:, j]
    if result.fault_active is not None:
        for i, fault in enumerate(result.fault_names):
            out[f"active_{fault}"] = np.asarray(result.fault_active[:, i], dtype=bool)
    return out


def frame(result: Any) -> Any:
    """``result`` as a :class:`pandas.DataFrame`, one row per controller sample
    (:func:`columns`); ``attrs`` holds the scenario, the controller, the status, the message
    and the units."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(f"SimResult.to_frame needs pandas: {PANDAS_HINT}") from None
    df = pd.DataFrame(columns(result))
    df.attrs.update(_meta(result))
    return df


def save_mat(result: Any, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``result`` as a MATLAB file (scipy.io, format 5): ``t`` (N x 1), each per-joint
    log as an N x n matrix under its name (``q``, ``tau``, ``d_hat``...), ``fault_active``
    (N x I logical) with ``fault_names``, ``units`` (a struct: the unit of each), and
    ``scenario``, ``controller``, ``status``, ``message``.

    An existing ``path`` is replaced only with ``overwrite=True`` (FileExistsError
    otherwise); the file is written beside its place and renamed in, so a failed write
    leaves nothing half-written.
    """
    from scipy.io import savemat

    path = Path(path)
    if path.suffix.lower() != ".mat":
        raise ValueError(f"{path}: a MATLAB file's name ends in .mat")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    logs = per_joint(result)
    data: dict[str, Any] = {"t": np.asarray(result.t, dtype=float).reshape(-1, 1), **logs}
    if result.fault_active is not None:
        data["fault_active"] = np.asarray(result.fault_active, dtype=bool)
        data["fault_names"] = np.array(list(result.fault_names), dtype=object)
    data["units"] = {"t": "s", **{name: units().get(name, "") for name in logs}}
    data.update({k: v for k, v in _meta(result).items() if k != "units"})
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mat", dir=path.parent)
    os.close(fd)
    try:
        savemat(tmp, data, do_compression=True, oned_as="column")
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def _meta(result: Any) -> dict[str, Any]:
    return {
        "scenario": result.scenario, "controller": result.controller, "status": result.status,
        "message": result.message, "units": {"t": "s", **units()},
    }  # fmt: skip
