"""Tree arms (UR5, Panda) in the compiled loop: against the Radau oracle, lanes against
single runs bit for bit, mass_scale, and a scenario file with ``arm = "ur5"``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftcarm.components.controllers.pd_g import PDGParams
from ftcarm.components.faults.efficiency import Efficiency
from ftcarm.components.faults.friction import Friction
from ftcarm.components.reference import JointSine
from ftcarm.config.scenario import Scenario, Simulation, load_scenario
from ftcarm.model.loader import builtin_arm_model
from ftcarm.oracles.radau import simulate_radau
from ftcarm.sim.simulator import simulate
from tests.conftest import assert_batch_matches_single

CENTERS = {
    "ur5": (0.0, -1.2, 1.2, -1.5, -1.5, 0.0),
    "panda": (0.0, 0.2, 0.0, -1.8, 0.0, 1.8, 0.8),
}


def _scenario(name: str, duration: float = 1.0) -> Scenario:
    """A short closed loop: a joint sine about a bent pose, friction from 0.3 s, half
    efficiency from 0.6 s, PD + gravity at 10 rad/s on each joint's effective inertia
    ``1 / (M⁻¹)_ii`` at the centre."""
    arm = builtin_arm_model(name)
    n = arm.n
    center = CENTERS[name]
    m = 1.0 / np.diag(np.linalg.inv(arm.mass_matrix(np.array(center))))
    w = 10.0
    gains = PDGParams(kp=tuple(w * w * m), kd=tuple(2.0 * w * m))
    scale = np.minimum(arm.limits()["effort"] / 150.0, 1.0)
    faults = (
        Friction(viscous=tuple(0.5 * scale), coulomb=tuple(2.0 * scale), psi=(0.05,) * n,
                 onset=0.3),
        Efficiency(alpha=(0.5,) * n, onset=0.6),
    )  # fmt: skip
    ref = JointSine(center=center, amplitude=(0.2,) * n, frequency=(0.5,) * n, phase=(0.0,) * n)
    return Scenario(name=f"{name}-short", arm=arm, reference=ref, faults=faults,
                    controllers={"pd_g": gains},
                    simulation=Simulation(duration=duration, substeps=20))  # fmt: skip


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_tree_arm_closed_loop_matches_radau(name):
    sc = _scenario(name)
    fast = simulate(sc, "pd_g")
    radau = simulate_radau(sc, "pd_g", rtol=1e-9, atol=1e-11)
    assert fast.success and radau.success, (fast.message, radau.message)
    assert np.abs(fast.q - radau.q).max() < 1e-4
    np.testing.assert_array_equal(fast.tau[0], radau.tau[0])
    rel = np.abs(fast.rmse() / radau.rmse() - 1.0)
    assert rel.max() < 0.02, rel
    assert fast.fault_active[-1].tolist() == [1, 1]


def test_tree_lanes_equal_single_runs_bit_for_bit():
    """Four runs in 3 lanes (a full chunk and one of a single run): another mass scale, an
    onset inside a hold interval, faults that never act (onsets after the end: the same
    module, where ``faults=()`` would be two more to compile, ~23 s; that idle faults are
    no faults bit for bit is tests/test_diagnosis.py's, and a lane batch of a group without
    faults tests/test_lanes.py's). The only tree-arm lanes test: the lane code is the
    template's whatever the arm, and UR5's is the same kind of tree as Panda's."""
    base = _scenario("panda", duration=0.6)
    fric, eff = base.faults
    # an onset after the run is no file's: not Scenario.replace, which refuses it
    idle = dataclasses.replace(base, faults=tuple(dataclasses.replace(f, onset=1.0)
                                                  for f in base.faults))  # fmt: skip
    variants = [
        base,
        base.replace(mass_scale=1.2),
        base.replace(faults=(dataclasses.replace(fric, onset=0.2049), eff)),
        idle,
    ]
    assert_batch_matches_single(variants, "pd_g", lanes=3)


def test_tree_mass_scale_scales_masses_and_inertias():
    sc = _scenario("ur5").replace(mass_scale=1.5)
    nominal, plant = sc.arm.arrays(), sc.plant_arm.arrays()
    np.testing.assert_array_equal(plant.mass, 1.5 * nominal.mass)
    np.testing.assert_array_equal(plant.inertia, 1.5 * nominal.inertia)
    np.testing.assert_array_equal(plant.com, nominal.com)
    q = np.array(CENTERS["ur5"])
    scaled = sc.plant_arm.mass_matrix(q)
    np.testing.assert_allclose(scaled, 1.5 * sc.arm.mass_matrix(q), rtol=1e-12)


def test_scenario_file_with_a_tree_arm(tmp_path):
    path = tmp_path / "ur5.toml"
    path.write_text(
        'name = "ur5-file"\narm = "ur5"\n[simulation]\nduration = 0.5\n'
        '[reference]\nkind = "joint_sine"\ncenter = [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]\n'
        "amplitude = 0.2\nfrequency = 0.5\n"
        "[controllers.pd_g]\nkp = [400, 400, 200, 20, 20, 2]\nkd = [40, 40, 20, 2, 2, 0.1]\n"
    )
    sc = load_scenario(path)
    assert sc.arm.n == 6 and sc.reference.amplitude == (0.2,) * 6
    res = simulate(sc, "pd_g")
    assert res.success and res.q.shape == (51, 6)
