"""The kernel cache's index: what each generated module was generated for, kept beside the
modules, bounded, rewritten atomically, listed by ``ftcarm cache info`` and removed with
them by ``ftcarm cache clear``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ftcarm import __version__, codegen, load_arm
from ftcarm.cli import main
from ftcarm.codegen import cache


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("FTCARM_CACHE_DIR", str(tmp_path))
    return tmp_path / "kernels"


def module_file(folder: Path, name: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.py").write_text("x = 1\n")


def test_a_generated_module_is_recorded_with_what_it_was_generated_for(folder, capsys) -> None:
    """Generating a module (no compile: the import compiles nothing) writes its record;
    ``cache info`` lists it by name with its arm, controller, faults, integrator, lanes."""
    arm = load_arm("paper")
    st = codegen.model_structure(arm)
    parts = codegen.Parts(st, st, "ftcarm.components.controllers.smc", ("friction", "efficiency"),
                          "ros34pw2", 3, made_for="paper")  # fmt: skip
    mod = codegen.kernels(parts)
    name = Path(mod.__file__).stem
    rec = cache.read_index()[name]
    assert rec["arm"] == "paper" and rec["structure"] == "dh" and rec["joints"] == 4
    assert rec["controller"] == "smc" and rec["faults"] == ["friction", "efficiency"]
    assert rec["integrator"] == "ros34pw2" and rec["lanes"] == 3
    assert rec["dynamics"] == "generated" and rec["ftcarm"] == __version__
    assert rec["generated"][:4].isdigit()
    assert main(["cache", "info"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith(name))
    assert "paper: dh arm of 4 joints; controller smc; faults friction, efficiency; ros34pw2; " \
           "3 lanes; generated dynamics (ftcarm" in line  # fmt: skip


def test_the_index_is_bounded_and_forgets_modules_that_are_gone(folder, monkeypatch) -> None:
    monkeypatch.setattr(cache, "MAX_RECORDS", 3)
    for k in range(5):
        module_file(folder, f"ftcarm_kernels_{k}")
        cache.record(f"ftcarm_kernels_{k}", {"arm": f"arm{k}"})
    assert list(cache.read_index()) == ["ftcarm_kernels_2", "ftcarm_kernels_3", "ftcarm_kernels_4"]
    (folder / "ftcarm_kernels_3.py").unlink()
    module_file(folder, "ftcarm_kernels_5")
    cache.record("ftcarm_kernels_5", {"arm": "arm5"})
    assert list(cache.read_index()) == ["ftcarm_kernels_2", "ftcarm_kernels_4", "ftcarm_kernels_5"]
    # written through a temporary file renamed into place: nothing else is left beside it
    assert sorted(p.name for p in folder.iterdir() if not p.name.endswith(".py")) == [cache.INDEX]


def test_modules_without_a_record_are_listed_as_such(folder, capsys) -> None:
    module_file(folder, "ftcarm_kernels_old")
    module_file(folder, "ftcarm_treedyn_new")
    cache.record("ftcarm_treedyn_new", {"module": "tree dynamics", "arm": "ur5",
                                        "structure": "tree", "joints": 6})  # fmt: skip
    assert [n for n, _ in cache.listing()] == ["ftcarm_treedyn_new", "ftcarm_kernels_old"]
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "ftcarm_treedyn_new  ur5: tree arm of 6 joints; its plant dynamics (ftcarm" in out
    assert "ftcarm_kernels_old  (no record" in out


def test_an_unreadable_index_is_no_index(folder) -> None:
    module_file(folder, "ftcarm_kernels_a")
    (folder / cache.INDEX).write_text("{not json")
    assert cache.read_index() == {}
    assert cache.listing() == [("ftcarm_kernels_a", None)]
    (folder / cache.INDEX).write_text(json.dumps({"modules": ["a list"]}))
    assert cache.read_index() == {}
    cache.record("ftcarm_kernels_a", {"arm": "paper"})  # a record replaces it
    assert cache.read_index()["ftcarm_kernels_a"]["arm"] == "paper"


def test_clear_removes_the_index_with_the_modules(folder, capsys) -> None:
    module_file(folder, "ftcarm_kernels_a")
    cache.record("ftcarm_kernels_a", {"arm": "paper"})
    assert main(["cache", "clear"]) == 0
    assert not folder.exists() and cache.read_index() == {} and cache.listing() == []
    capsys.readouterr()
    assert main(["cache", "info"]) == 0
    assert capsys.readouterr().out.count("\n") == 2  # the folder and "0 generated modules"
