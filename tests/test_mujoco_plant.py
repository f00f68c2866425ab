"""MuJoCo as a second plant (ftcarm.sim.mujoco_plant, docs/mujoco.md).

The generated MJCF model's dynamics against the tree's (Pinocchio-tested) ones, and the
paper and ur5-faults scenarios (shortened to 3 s, faults at 1 s and 2 s) on both
engines: per-joint RMSE within 2 %, overall and per phase. The built-in plant runs
with 160 substeps there: the sliding-mode loops amplify plant differences of 1e-6
into per-phase RMSE changes of 10-30 %, so both plants must be converged to agree
(docs/mujoco.md §3; the full 30 s comparison is benchmarks/compare_mujoco.py).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftcarm import load_arm
from ftcarm.config.scenario import load_scenario, scenario_text
from ftcarm.errors import ConfigError
from ftcarm.model.dh import from_dh
from ftcarm.model.loader import builtin_arm_model
from ftcarm.sim.simulator import simulate
from tests.conftest import short_scenario

ARMS = {"paper": lambda: from_dh(load_arm("paper")), "ur5": lambda: builtin_arm_model("ur5"),
        "panda": lambda: builtin_arm_model("panda")}  # fmt: skip


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


@pytest.mark.parametrize("name", list(ARMS))
def test_mjcf_dynamics_equal_the_tree(mujoco, name: str) -> None:
    """MuJoCo's mj_fullM and qfrc_bias equal ArmModel.mass_matrix / bias_forces to 1e-9."""
    from ftcarm.sim import mujoco_plant

    arm = ARMS[name]()
    m, d = mujoco_plant.build(arm)
    assert (m.nv, m.nbody, m.nu, m.ngeom) == (arm.n, arm.n + 1, 0, 0)
    rng = np.random.default_rng(3)
    for _ in range(25):
        q = rng.uniform(-np.pi, np.pi, arm.n)
        dq = rng.uniform(-3.0, 3.0, arm.n)
        M, bias = mujoco_plant.dynamics(m, d, q, dq)
        M_ref, bias_ref = arm.mass_matrix(q), arm.bias_forces(q, dq)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-9 * np.abs(M_ref).max())
        np.testing.assert_allclose(
            bias, bias_ref, rtol=0, atol=1e-9 * max(1.0, np.abs(bias_ref).max())
        )


def test_quaternion_of_rotations() -> None:
    from ftcarm.sim.mujoco_plant import _quat

    rng = np.random.default_rng(0)
    for _ in range(200):
        A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R = A * np.sign(np.linalg.det(A))
        w, x, y, z = _quat(R)
        R2 = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        np.testing.assert_allclose(R2, R, atol=1e-12)
    for R in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        w, x, y, z = _quat(R)
        assert np.isclose(abs(w) + abs(x) + abs(y) + abs(z), 1.0)


def rel_dev(a, b) -> np.ndarray:
    """Per row (overall, each phase): the largest per-joint |RMSE_a / RMSE_b - 1|."""

    def table(r):
        e = np.degrees(r.error)
        rows = [e] + [e[p.mask(r.t)] for p in r.phases]
        return np.array([np.sqrt(np.mean(x**2, axis=0)) for x in rows])

    return np.abs(table(a) / table(b) - 1.0).max(axis=1)


CASES = [("paper", "smc"), ("paper", "smc_rbf"), ("ur5-faults", "smc_rbf"), ("ur5-faults", "pd_g")]


@pytest.mark.parametrize(("name", "controller"), CASES)
def test_engines_agree(mujoco, name: str, controller: str) -> None:
    """Per-joint RMSE within 2 %, overall and per phase, built-in (160 substeps) vs MuJoCo."""
    from ftcarm.sim.mujoco_plant import simulate_mujoco

    sc = short_scenario(load_scenario(name), duration=3.0, friction=1.0, eff=2.0, substeps=160)
    builtin = simulate(sc, controller)
    mj = simulate_mujoco(sc, controller)
    assert builtin.success and mj.success, mj.message
    assert len(mj.phases) == 3
    assert rel_dev(mj, builtin).max() < 0.02
    # the logs the rest of ftcarm reads
    for key in ("q", "dq", "tau", "d"):
        assert getattr(mj, key).shape == getattr(builtin, key).shape
    np.testing.assert_array_equal(mj.fault_active, builtin.fault_active)
    assert mj.fault_names == builtin.fault_names
    np.testing.assert_allclose(mj.d, builtin.d, atol=0.05 * np.abs(builtin.d).max())
    assert mujoco.get_mjcb_passive() is None  # the callback is taken back


@pytest.mark.parametrize("name", ["paper", "ur5-faults"])
def test_full_scenarios_agree(mujoco, name: str) -> None:
    """The whole 30 s scenario, SMC-RBFNN: per-joint RMSE within 2 % overall and per phase,
    with the built-in plant converged (640 substeps; at the default 10 its own step error,
    amplified by the loop, is up to 6.8 % on paper and 31 % on ur5-faults per phase,
    docs/mujoco.md §3)."""
    from ftcarm.sim.mujoco_plant import simulate_mujoco

    sc = load_scenario(name)
    sc = sc.replace(simulation=dataclasses.replace(sc.simulation, substeps=640))
    builtin, mj = simulate(sc, "smc_rbf"), simulate_mujoco(sc, "smc_rbf")
    assert builtin.success and mj.success, mj.message
    assert len(mj.phases) == 3
    assert rel_dev(mj, builtin).max() < 0.02


def test_engine_key_dispatches(mujoco, tmp_path: Path) -> None:
    text = scenario_text("paper").replace("mass_scale = 1.0", 'mass_scale = 1.0\nengine = "mujoco"')
    (tmp_path / "mj.toml").write_text(text)
    sc = load_scenario(tmp_path / "mj.toml")
    assert sc.engine == "mujoco" and load_scenario("paper").engine == "builtin"
    # faults after the shortened end never act (no file's: not Scenario.replace)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration=0.2))
    res = simulate(sc, "smc")
    assert res.success and "MuJoCo" in res.message
    bad = text.replace('engine = "mujoco"', 'engine = "bullet"')
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ConfigError, match=r"plant\.engine"):
        load_scenario(tmp_path / "bad.toml")


def test_without_mujoco_one_line_exit_2(tmp_path: Path) -> None:
    text = scenario_text("paper").replace("mass_scale = 1.0", 'mass_scale = 1.0\nengine = "mujoco"')
    (tmp_path / "mj.toml").write_text(text)
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from ftcarm.cli import main\n"
            f"sys.exit(main(['run', {str(tmp_path / 'mj.toml')!r}, '--out', "
            f"{str(tmp_path / 'out')!r}, '--no-figures']))")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("ftcarm: error")]
    assert len(lines) == 1
    assert lines[0].endswith(
        "plant.engine: the MuJoCo engine needs the `mujoco` package: pip install 'ftcarm[mujoco]'"
    )
    assert not (tmp_path / "out").exists()
