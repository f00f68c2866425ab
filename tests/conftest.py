"""Shared fixtures: the paper scenario and its two runs, computed once per session."""

from __future__ import annotations

import dataclasses
import json
import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# No compile-ahead helper processes beside pytest-xdist's workers (tests/test_ahead.py
# turns it on where it is tested).
os.environ.setdefault("FTCARM_COMPILE_AHEAD", "0")
# The suite compiles its ~30 kernel modules at LLVM -O1 instead of Numba's default -O3: 20 %
# less CPU on compile-bound test files (tests/test_tde.py and test_sta.py from an empty
# cache: 96.7 -> 77.4 s), and the same floating-point results, since without fast-math LLVM
# keeps IEEE semantics at every level; and with the plant step compiled as a function of
# its own rather than inline into each sample (ftcarm.codegen.template.SEPARATE_STEP): the
# same arithmetic, bit for bit, ~30 % less compile time per module
# (benchmarks/bench_compile.py). FTCARM_TEST_AS_USERS=1 runs the suite as users compile
# (-O3, the step inlined), FTCARM_TEST_NUMBA_OPT=N at level N.
# Its kernels go to a cache folder of their own, so that a user's runs never load a test's
# module.
os.environ.setdefault("FTCARM_TEST_AS_USERS", "0")
os.environ.setdefault(
    "NUMBA_OPT",
    os.environ.get(
        "FTCARM_TEST_NUMBA_OPT", "3" if os.environ["FTCARM_TEST_AS_USERS"] == "1" else "1"
    ),
)
os.environ.setdefault(
    "FTCARM_SEPARATE_PLANT_STEP", "0" if os.environ["FTCARM_TEST_AS_USERS"] == "1" else "1"
)
os.environ.setdefault(
    "FTCARM_CACHE_DIR",
    os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
                 "ftcarm-tests-as-users" if os.environ["FTCARM_TEST_AS_USERS"] == "1"
                 else "ftcarm-tests"),
)  # fmt: skip
# Numba's caches of ftcarm's own compiled functions (ftcarm.components.reference, the
# controllers, the dynamics) go there too, one folder the xdist workers and the suite's
# subprocesses share and later runs reuse, not beside the sources: Numba's cache index does
# not record the optimisation level, so a user's run from this checkout would load the
# suite's -O1 code. (Set before anything imports Numba, which reads it once.)
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.environ["FTCARM_CACHE_DIR"], "numba"))

from ftcarm.config.scenario import Scenario, load_scenario, scenario_text
from ftcarm.model.toml import parse
from ftcarm.sim.result import SimResult
from ftcarm.sim.simulator import simulate

# The fault kinds of the built-in scenarios (paper, ur5-faults, panda-faults). A test that
# steps a controller from Python (make_controller) or builds a kernel module names them, so
# that it compiles in the module the scenarios' runs compile, not in one of its own
# (controller_sample does not depend on the faults: codegen.controller_kernels).
FAULT_KINDS = ("friction", "efficiency")


# A controller of your own as a module's text (module:attribute tests write it to a file):
# PD plus gravity with pd_g's default gains, made from each scenario, on its own arm.
OWN_PD_MODULE = """
import numpy as np

from ftcarm.components.controllers.pd_g import PDGParams


class PDG:
    name = "my_pd_g"

    def __init__(self, scenario):
        p = PDGParams()
        self.arm, self.kp, self.kd = scenario.arm, np.array(p.kp), np.array(p.kd)

    def step(self, t, q, dq, ref, state):
        qd, dqd, _ = ref
        return self.kp * (qd - q) + self.kd * (dqd - dq) + self.arm.gravity(q), state
"""


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario("paper")


@pytest.fixture(scope="session")
def paper_runs(paper: Scenario) -> dict[str, SimResult]:
    return {name: simulate(paper, name) for name in paper.controllers}


def shipped(folder: str, name: str) -> dict[str, Any]:
    """A data file shipped in ``ftcarm/<folder>``, parsed to a dict."""
    text = (resources.files("ftcarm") / folder / f"{name}.toml").read_text(encoding="utf-8")
    return parse(name, text)


def short_scenario_file(tmp_path: Path, extra: dict[str, str] | None = None) -> Path:
    """The paper scenario's TOML shortened to 3 s (faults at 1 s and 2 s), named "short",
    with ``extra`` text replacements, written to ``tmp_path/short.toml``."""
    text = scenario_text("paper")
    edits = {"duration = 30.0": "duration = 3.0", "onset = 10.0": "onset = 1.0",
             "onset = 20.0": "onset = 2.0", 'name = "paper"': 'name = "short"'}  # fmt: skip
    edits.update(extra or {})
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def short_scenario_with(tmp_path: Path, tables: str) -> Path:
    """:func:`short_scenario_file` with ``tables`` (TOML) inserted before its
    ``[controllers.smc]``: a controller table, more ``[[faults]]``."""
    return short_scenario_file(tmp_path, {"[controllers.smc]": f"{tables}\n\n[controllers.smc]"})


def short_scenario_with_controller(tmp_path: Path, name: str, kind: str, table: str) -> Path:
    """:func:`short_scenario_file` with a ``[controllers.NAME]`` of ``type = KIND`` (its
    keys ``table``) before its smc."""
    return short_scenario_with(tmp_path, f'[controllers.{name}]\ntype = "{kind}"\n{table}')


def short_scenario(
    sc: Scenario,
    duration: float = 2.0,
    friction: float = 0.5,
    eff: float = 1.0,
    substeps: int | None = None,
) -> Scenario:
    """The scenario shortened to ``duration``, the fault onsets moved into the window."""
    faults = []
    for f in sc.faults:
        onset = friction if f.kind == "friction" else eff
        faults.append(dataclasses.replace(f, onset=onset))
    sim = dataclasses.replace(sc.simulation, duration=duration)
    if substeps is not None:
        sim = dataclasses.replace(sim, substeps=substeps)
    # an onset after the shortened run (a fault that never acts, same kernel) is no file's:
    # not Scenario.replace, which refuses it
    return dataclasses.replace(sc, simulation=sim, faults=tuple(faults))


def assert_chained_steps(ctrl: Any, slow: Any, rng: Any, steps: int = 5) -> None:
    """``steps`` chained steps of ``ctrl`` (a :class:`~ftcarm.sim.controller.Controller`) at
    random states from its initial state equal ``slow``'s, an independent NumPy law with
    ``step(q, dq, qd, dqd, ddqd) -> (tau, d_hat)`` and ``state()``: τ, D̂ and the state."""

    state = ctrl.initial_state()
    for _ in range(steps):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.5, 1.5, ctrl.arm.n) for _ in range(5))
        tau, state, info = ctrl.step(0.0, q, dq, (qd, dqd, ddqd), state)
        tau_h, d_hat_h = slow.step(q, dq, qd, dqd, ddqd)
        np.testing.assert_allclose(tau, tau_h, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(info["d_hat"], d_hat_h, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(state, slow.state(), rtol=1e-12, atol=1e-12)


def assert_run_replays(sc: Scenario, res: SimResult, slow: Any) -> None:
    """Every logged τ and D̂ of the closed-loop run ``res`` of ``sc`` is ``slow``'s law (as
    in :func:`assert_chained_steps`) at the logged state, its state carried through the
    samples, to 1e-9; the final states agree too."""

    from ftcarm.components.reference import joint_reference

    assert res.success
    ref = joint_reference(sc.arm, sc.reference, res.t)
    np.testing.assert_array_equal(ref.q, res.q_ref)
    for k in range(len(res.t)):
        tau, d_hat = slow.step(res.q[k], res.dq[k], res.q_ref[k], res.dq_ref[k], ref.ddq[k])
        np.testing.assert_allclose(res.tau[k], tau, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.d_hat[k], d_hat, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.state_final, slow.state(), rtol=1e-9, atol=1e-9)


def assert_batch_matches_single(variants: list[Scenario], controller: str, lanes: int) -> None:
    """``simulate_batch`` of ``variants`` in ``lanes`` lanes equals ``simulate`` of each,
    bit for bit, in every log and the status."""
    from ftcarm.sim.simulator import LOGS, simulate_batch

    batch = simulate_batch(variants, controller, lanes=lanes)
    for sc, got in zip(variants, batch, strict=True):
        ref = simulate(sc, controller)
        assert got.status == ref.status
        for log in LOGS:
            np.testing.assert_array_equal(getattr(got, log), getattr(ref, log), err_msg=log)


def upstream_ur5_urdf() -> Path | None:
    """example-robot-data's own UR5 URDF (``ur_description/urdf/ur5_robot.urdf``), or None
    where the package is not installed. It loads to the structure of the built-in ur5 (whose
    URDF is this one without meshes), so a run of it reuses the ur5 kernels."""
    try:
        import example_robot_data
    except ImportError:
        return None
    sub = "ur_description/urdf/ur5_robot.urdf"
    path = Path(example_robot_data.getModelPath(sub)) / sub
    return path.resolve() if path.is_file() else None


def short_tree_scenario_file(tmp_path: Path, arm: str, urdf: Path | None = None) -> Path:
    """``ur5-faults`` or ``panda-faults`` (``arm``) cut to 2 s, friction from 0.5 s and
    efficiency 0.5 from 1 s, PD + G only, 10 plant steps per sample (the kernels the suite
    compiles for these arms already: tests/test_any_arm_scenarios.py, tests/test_tree_loop.py),
    named ``ARM-short``; ``urdf`` replaces the built-in arm with that file (same joint count),
    written to ``tmp_path/ARM-short.toml``."""
    text = scenario_text(f"{arm}-faults")
    name = f"{arm}-urdf-short" if urdf else f"{arm}-short"
    edits = {"duration = 30.0": "duration = 2.0", "substeps = 40": "substeps = 10",
             "onset = 10.0": "onset = 0.5", "onset = 20.0": "onset = 1.0",
             f'name = "{arm}-faults"': f'name = "{name}"',
             "[controllers.smc]\n[controllers.smc_rbf]\n": ""}  # fmt: skip
    if urdf is not None:
        edits[f'arm = "{arm}"'] = f"arm = {json.dumps(str(urdf))}"
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


BIAS_SCENARIO = """\
name = "bias"
description = "paper arm, PD + G; torque biases on joint 2 for 0.5-1.5 s, on joints 1, 4 from 1 s"
arm = "paper"
[simulation]
duration = 2.0
[[faults]]
kind = "torque_bias"
onset = 0.5
end = 1.5
joints = [2]
bias = 10.0
[[faults]]
kind = "torque_bias"
onset = 1.0
joints = [1, 4]
bias = 5.0
[controllers.pd_g]
"""
"""Faults that end and act on some joints, on the kernel of tests/test_torque_bias.py (the
paper arm, PD + G, torque_bias)."""


def bias_scenario_file(tmp_path: Path) -> Path:
    """:data:`BIAS_SCENARIO` written to ``tmp_path/bias.toml``."""
    path = tmp_path / "bias.toml"
    path.write_text(BIAS_SCENARIO)
    return path
