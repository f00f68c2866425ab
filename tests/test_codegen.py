"""The generated kernels (ftcarm.codegen) against Pinocchio, their lane twin and the cache.

The generated plant dynamics and controller terms are what every simulation runs,
so they get the oracle test of the hand-written kernels, on the paper arm and on
the irregular second arm (every DH parameter, offset and product of inertia
non-zero, gravity off the z axis).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ftcarm import codegen, load_arm
from ftcarm.model.kernel_data import stack_arms
from ftcarm.model.tree import ArmModel
from ftcarm.sim.controller import arm_tuple
from ftcarm.sim.simulator import simulate
from tests.conftest import FAULT_KINDS, short_scenario
from tests.test_dynamics_pinocchio import SECOND_ARM, random_states

pytest.importorskip("pinocchio")
from ftcarm.oracles.pinocchio_model import pinocchio_arm

TOL = 1e-9


def structure(arm: ArmModel) -> codegen.Structure:
    dh, mass, com, inertia, _armature, gvec = arm_tuple(arm)
    return codegen.structure_of(dh, mass, com, inertia, gvec)


def module(st: codegen.Structure, lanes: int = 1, faults: tuple[str, ...] = ()):
    """The kernel module of an arm structure (smc, fault kinds ``faults``) with ``lanes``
    lanes."""
    parts = codegen.Parts(st, st, "ftcarm.components.controllers.smc", faults, "rosw2", lanes)
    return codegen.kernels(parts)


def plant_terms(mod, arm: ArmModel, q, dq):
    """M and h of one state through the module's lane-major plant_dynamics (one lane)."""
    n = arm.n
    M, h = np.empty((n, n, 1)), np.empty((n, 1))
    runs = np.zeros(1, dtype=np.int64)
    mod.plant_dynamics(stack_arms([arm_tuple(arm)]), runs, q[:, None].copy(),
                       dq[:, None].copy(), M, h, mod.make_dynamics_workspace())  # fmt: skip
    return M[:, :, 0], h[:, 0]


@pytest.fixture(scope="module", params=["paper", "second"])
def arm(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> ArmModel:
    if request.param == "paper":
        return load_arm("paper")
    path = tmp_path_factory.mktemp("arms") / "skew.toml"
    path.write_text(SECOND_ARM, encoding="utf-8")
    return load_arm(path)


def test_plant_dynamics_match_pinocchio(arm: ArmModel) -> None:
    mod = module(structure(arm))
    pin = pinocchio_arm(arm)
    err = 0.0
    for q, dq in zip(*random_states(250, seed=11), strict=True):
        M, h = plant_terms(mod, arm, q, dq)
        err = max(err, np.abs(M - pin.mass_matrix(q)).max())
        err = max(err, np.abs(h - pin.bias_forces(q, dq)).max())
    assert err < TOL


def test_controller_terms_match_pinocchio(arm: ArmModel) -> None:
    mod = module(structure(arm))
    pin = pinocchio_arm(arm)
    a = arm_tuple(arm)
    ws = mod.make_nominal_workspace()
    M, C, G = np.empty((arm.n, arm.n)), np.empty((arm.n, arm.n)), np.empty(arm.n)
    err = 0.0
    for q, dq in zip(*random_states(250, seed=12), strict=True):
        mod.nominal_terms(a, q, dq, M, C, G, ws)
        err = max(
            err,
            np.abs(M - pin.mass_matrix(q)).max(),
            np.abs(C - pin.coriolis_matrix(q, dq)).max(),
            np.abs(G - pin.gravity(q)).max(),
        )
    assert err < TOL


def test_lane_twin_is_bit_identical() -> None:
    """The 32-lane module's dynamics compute each lane exactly as the one-lane module's, on
    the paper arm: its sweeps' module (smc, friction and efficiency, 32 lanes), no module
    of its own to generate and compile. One arm: the lanes are one loop about the same
    emitted statements whatever the arm (the second arm's statements are held to Pinocchio
    above, through the same lane-major function at one lane)."""
    arm = load_arm("paper")
    L, n = 32, arm.n
    mod = module(structure(arm), L, FAULT_KINDS)
    q, dq = (x.T.copy() for x in random_states(L, seed=13))  # (n, L)
    ML, hL = np.empty((n, n, L)), np.empty((n, L))
    arms = stack_arms([arm_tuple(arm)] * L)
    mod.plant_dynamics(arms, np.arange(L), q, dq, ML, hL, mod.make_dynamics_workspace())
    one = module(structure(arm))
    for ln in range(L):
        M, h = plant_terms(one, arm, q[:, ln].copy(), dq[:, ln].copy())
        np.testing.assert_array_equal(ML[:, :, ln], M)
        np.testing.assert_array_equal(hL[:, ln], h)


def test_irregular_arms_keep_the_generic_controller_terms(arm: ArmModel) -> None:
    """SymPy's Christoffel symbols take minutes for an arm with no zeros to exploit."""
    from ftcarm.dynamics import dh as _dynamics

    mod = module(structure(arm))
    generic = mod.controller_terms_ws is _dynamics.controller_terms_ws
    assert generic == (codegen.plant_ops(structure(arm)) > codegen.CONTROLLER_MAX_OPS)
    assert generic == (arm.name != "paper")


def test_zeros_are_baked_in_values_are_not() -> None:
    """The paper arm's zero products of inertia are not even loaded; its masses are."""
    arm = load_arm("paper")
    src = codegen.dynamics_source(structure(arm))
    assert "inertia[b, 0, 0, 1]" not in src and "com[b, 1, 1]" not in src
    assert "mass[b, 1]" in src and "inertia[b, 1, 0, 0]" in src
    # Scaling the masses (the scenario's mass_scale) keeps the structure: one module.
    t = arm.scaled(2.0).dh
    scaled = codegen.structure_of(t.dh, t.masses, t.coms, t.inertias, t.gvec)
    assert scaled == structure(arm)
    assert module(scaled) is module(structure(arm))


def test_generic_and_generated_kernels_agree(paper, monkeypatch: pytest.MonkeyPatch) -> None:
    """FTCARM_CODEGEN=0 runs the generic kernels: the same run to rounding, before the
    chattering SMC turns rounding into different samples (friction from 0.5 s)."""
    sc = short_scenario(paper, 0.5, friction=0.5, eff=1.0)
    generated = {c: simulate(sc, c) for c in ("smc", "smc_rbf")}
    monkeypatch.setenv("FTCARM_CODEGEN", "0")
    assert tuple(f.kind for f in sc.faults) == FAULT_KINDS
    # the module the generic runs below run on (not one more to generate)
    text = Path(module(structure(paper.arm), 1, FAULT_KINDS).__file__).read_text()
    assert "plant dynamics: ftcarm.dynamics.dh' generic kernels" in text
    for c, run in generated.items():
        generic = simulate(sc, c)
        assert np.abs(generic.q - run.q).max() < TOL
        assert np.abs(generic.tau - run.tau).max() < 1e-6


def test_warm_process_does_not_run_sympy(paper, tmp_path: Path) -> None:
    """The generated file is found by a key of its inputs: a second process imports it
    without importing SymPy (a warm `ftcarm run` must not pay for code generation). SymPy's
    work for the arm is kept too: a third process generating another module for the same
    arm (other faults: another controller's module is the same case) does not run it."""
    code = textwrap.dedent(
        """
        import dataclasses, sys
        from ftcarm.config.scenario import load_scenario
        from ftcarm.sim.run_inputs import run_inputs
        from ftcarm import codegen
        parts = run_inputs(load_scenario("paper"), "smc").parts()
        if sys.argv[1] == "other":
            parts = dataclasses.replace(parts, faults=())
        mod = codegen.kernels(parts)
        print(mod.__file__, "sympy" in sys.modules)
        """
    )
    env = {"FTCARM_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    if "PYTHONPATH" in os.environ:  # a checkout run with PYTHONPATH=src, not the installed one
        env["PYTHONPATH"] = os.environ["PYTHONPATH"]
    procs = [subprocess.run([sys.executable, "-c", code, which], capture_output=True,
                            text=True, check=True, env=env)
             for which in ("same", "same", "other")]  # fmt: skip
    first, second, other = (p.stdout.split() for p in procs)
    assert first == [first[0], "True"] and Path(first[0]).parent == tmp_path / "kernels"
    assert second == [first[0], "False"]
    assert other[0] != first[0] and other[1] == "False"
    # Generating says nothing itself: what runs it says beforehand, in one line, what
    # compiles (announce_compile, tests/test_feedback.py).
    assert procs[0].stderr == procs[1].stderr == procs[2].stderr == ""


def test_unwritable_cache_falls_back_to_one_reused_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """An unwritable FTCARM_CACHE_DIR: one fixed fallback folder, said once, reused (not a
    new temporary folder, and a cold compile, on every run)."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FTCARM_CACHE_DIR", str(blocker))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    codegen.cache._usable_kernels_dir.cache_clear()
    try:
        first = codegen.kernels_dir()
        assert first == tmp_path / "tmp" / f"ftcarm-{os.getuid()}" / "kernels"
        assert "cannot write the kernel cache" in capsys.readouterr().err
        codegen.cache._usable_kernels_dir.cache_clear()  # a later process
        assert codegen.kernels_dir() == first
        assert sorted(p.name for p in (tmp_path / "tmp").iterdir()) == [f"ftcarm-{os.getuid()}"]
    finally:
        codegen.cache._usable_kernels_dir.cache_clear()


def test_long_arms_use_the_generic_kernels() -> None:
    """Arms past MAX_JOINTS use the generic kernels instead of slow symbolic work."""
    arm = load_arm("paper")
    st = dataclasses.replace(structure(arm), dh=arm.dh.dh.tolist() * 3)  # 12 joints
    assert not codegen.enabled(st)


def test_cache_info_and_clear(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from ftcarm.cli import main

    monkeypatch.setenv("FTCARM_CACHE_DIR", str(tmp_path))
    kernels = tmp_path / "kernels"
    (kernels / "__pycache__").mkdir(parents=True)
    (kernels / "ftcarm_kernels_abc.py").write_text("x = 1\n")
    (kernels / "__pycache__" / "ftcarm_kernels_abc.f-1.py311.nbi").write_bytes(b"0" * 1000)
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(kernels) in out and "1 generated modules" in out
    assert main(["cache", "clear"]) == 0
    assert "removed 2 files" in capsys.readouterr().out
    assert not kernels.exists()
    assert main(["cache", "clear"]) == 0 and "removed 0 files" in capsys.readouterr().out


def test_a_cleared_cache_is_written_again_in_the_same_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FTCARM_CACHE_DIR", str(tmp_path))
    folder = codegen.kernels_dir()
    codegen.clear_cache()
    assert not folder.exists()
    assert codegen.cache.write_module("x = 1\n", folder / "k.py").read_text() == "x = 1\n"


def test_kept_sympy_work_is_named_by_its_structure_and_survives_a_damaged_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FTCARM_CACHE_DIR", str(tmp_path))
    st = structure(load_arm("paper"))
    other = dataclasses.replace(st, gravity=(True, False, False))
    assert codegen.symbolic._stored("t", st, lambda: ["a", 1]) == ["a", 1]
    assert codegen.symbolic._stored("t", st, lambda: ["b", 2]) == ["a", 1]  # kept
    assert codegen.symbolic._stored("t", other, lambda: ["c", 3]) == ["c", 3]  # another structure
    (kept,) = (f for f in (tmp_path / "kernels").glob("ftcarm_t_*.json") if "a" in f.read_text())
    kept.write_text('["a", ')  # cut short (a full disk, a killed process)
    assert codegen.symbolic._stored("t", st, lambda: ["d", 4]) == ["d", 4]
    assert codegen.symbolic._stored("t", st, lambda: ["e", 5]) == ["d", 4]
