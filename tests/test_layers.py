"""The import structure of src/ftcarm (tools/layers.py): no import cycle, no private name
imported across modules; and the script itself, on small packages made here."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "layers.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("layers", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["layers"] = module  # dataclasses look their module up while they are made
    spec.loader.exec_module(module)
    return module


layers = _load()


@pytest.fixture(scope="module")
def ftcarm_layers():
    return layers.scan(ROOT / "src" / "ftcarm")


def test_ftcarm_has_no_import_cycle(ftcarm_layers):
    assert ftcarm_layers.cycles() == []


def test_ftcarm_imports_no_private_name_across_modules(ftcarm_layers):
    found = [f"{p.user}:{p.line} uses {p.owner}.{p.name}" for p in ftcarm_layers.private]
    assert found == []


def test_no_function_level_import_dodges_a_cycle(ftcarm_layers):
    dodges = [f"{i.importer}:{i.line} -> {i.target}"
              for i, dodge in ftcarm_layers.function_imports() if dodge]  # fmt: skip
    assert dodges == []


def test_every_module_is_at_most_600_lines(ftcarm_layers):
    assert {m: n for m, n in ftcarm_layers.lines.items() if n > 600} == {}


def test_the_check_passes_on_ftcarm():
    """What CI runs: ``python tools/layers.py --check --max-lines 600``."""
    proc = subprocess.run([sys.executable, str(SCRIPT), "--check", "--max-lines", "600"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "## import cycles: 0" in proc.stdout


# --------------------------------------------------------------------------- the script


def _package(root: Path, files: dict[str, str]) -> Path:
    pkg = root / "pkg"
    for name, text in {"__init__.py": "", **files}.items():
        path = pkg / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return pkg


def test_floors_count_up_from_modules_that_import_nothing(tmp_path):
    pkg = _package(tmp_path, {
        "a.py": "import os\n",
        "b.py": "from . import a\n",
        "c.py": "from .b import thing\nfrom .a import other\n",
        "sub/__init__.py": "",
        "sub/d.py": "from ..c import x\nfrom pkg.a import y\n",
    })  # fmt: skip
    found = layers.scan(pkg)
    assert found.floors() == {"pkg": 0, "pkg.a": 0, "pkg.b": 1, "pkg.c": 2, "pkg.sub": 0,
                              "pkg.sub.d": 3}  # fmt: skip
    assert found.cycles() == [] and found.private == []
    assert found.lines["pkg.c"] == 2
    counted, named = layers.report(found)[0], layers.report(found, imports=True)[0]
    assert "| c      |     2 |     2 |       2 | -           |" in counted
    assert "| c      |     2 |     2 | a, b    | -           |" in named


def test_a_cycle_is_found_and_the_function_level_import_that_hides_it(tmp_path):
    pkg = _package(tmp_path, {
        "a.py": "from .b import f\n",
        "b.py": "def f():\n    from .a import g\n    return g\n",
        "c.py": "def h():\n    from . import a\n",  # lazy, but no cycle: not a dodge
    })  # fmt: skip
    found = layers.scan(pkg)
    assert found.cycles() == [["pkg.a", "pkg.b"]]
    dodges = {(i.importer, i.target): d for i, d in found.function_imports()}
    assert dodges == {("pkg.b", "pkg.a"): True, ("pkg.c", "pkg.a"): False}
    floors = found.floors()
    assert floors["pkg.a"] == floors["pkg.b"] == 0 and floors["pkg.c"] == 1
    text, problems = layers.report(found)
    assert problems == ["import cycle: a <-> b"]
    assert "b:2 -> a (g)  DODGES A CYCLE" in text


def test_a_cycle_through_a_package_that_a_submodule_import_runs_is_found(tmp_path):
    """``from .p.y import z`` runs ``p/__init__.py`` first: here it imports back."""
    pkg = _package(tmp_path, {
        "p/__init__.py": "from .x import run\n",
        "p/x.py": "from ..q import f\nfrom . import y\n",  # p itself is running: no edge
        "p/y.py": "",
        "q.py": "from .p.y import z\n",
    })  # fmt: skip
    assert layers.scan(pkg).cycles() == [["pkg.p", "pkg.p.x", "pkg.q"]]


def test_typing_only_imports_make_no_cycle_but_are_listed(tmp_path):
    pkg = _package(tmp_path, {
        "a.py": "from typing import TYPE_CHECKING\nfrom . import b\n"
                "if TYPE_CHECKING:\n    from .c import T\n",
        "b.py": "import typing\nif typing.TYPE_CHECKING:\n    from .a import S\n",
        "c.py": "",
    })  # fmt: skip
    found = layers.scan(pkg)
    assert found.cycles() == []
    assert found.typing_cycles() == [["pkg.a", "pkg.b"]]
    assert found.floors()["pkg.a"] == 1
    text, problems = layers.report(found)
    assert problems == []
    assert "(typing only) a <-> b" in text


def test_private_names_across_modules_are_found(tmp_path):
    pkg = _package(tmp_path, {
        "a.py": "_hidden = 1\ndef _f(): pass\n",
        "b.py": "from .a import _hidden\n",
        "c.py": "from . import a\nx = a._f()\n",
        "_toml.py": "def read(): pass\n",
        "d.py": "from ._toml import read\nfrom . import _toml\n__all__ = ['read']\n",
    })  # fmt: skip
    found = layers.scan(pkg)
    assert sorted((p.user, p.owner, p.name) for p in found.private) == [
        ("pkg.b", "pkg.a", "_hidden"), ("pkg.c", "pkg.a", "_f")]  # fmt: skip


def test_check_exits_non_zero_on_each_problem(tmp_path):
    def check(files: dict[str, str], *extra: str) -> subprocess.CompletedProcess:
        pkg = _package(tmp_path / str(len(list(tmp_path.iterdir()))), files)
        return subprocess.run([sys.executable, str(SCRIPT), "--package", str(pkg), "--check",
                               *extra], capture_output=True, text=True, timeout=60)  # fmt: skip

    clean = {"a.py": "x = 1\n", "b.py": "from .a import x\n"}
    assert check(clean).returncode == 0
    assert check(clean, "--max-lines", "1").returncode == 0
    long = check({**clean, "a.py": "x = 1\ny = 2\n"}, "--max-lines", "1")
    assert long.returncode == 1 and "a has 2 lines (> 1)" in long.stderr
    cycle = check({"a.py": "from . import b\n", "b.py": "from . import a\n"})
    assert cycle.returncode == 1 and "import cycle: a <-> b" in cycle.stderr
    private = check({"a.py": "_x = 1\n", "b.py": "from .a import _x\n"})
    assert private.returncode == 1 and "b:1 uses a._x" in private.stderr
    missing = subprocess.run([sys.executable, str(SCRIPT), "--package", str(tmp_path / "none")],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert missing.returncode == 2 and "is not a package folder" in missing.stderr


# --------------------------------------------------------------------------- the subpackages

# Bottom up. A module imports, at run time (module or function level), only from its own
# subpackage, one below it, or the top-level modules beside cli (errors, limits, interrupt,
# feedback, outdir, sweep_folder, the package itself), which import no subpackage.
PACKAGES = ("dynamics", "model", "components", "codegen", "sim", "config", "oracles", "outputs",
            "analysis", "gym")  # fmt: skip
# The one import that runs up, and why it may.
UPWARD = {
    ("ftcarm.sim.result", "ftcarm.outputs.plots"):
        "SimResult.plot(), a convenience: it loads matplotlib only when called",
}  # fmt: skip


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in PACKAGES else None


def test_subpackages_import_only_downward(ftcarm_layers):
    rank = {p: i for i, p in enumerate(PACKAGES)}
    up = []
    for imp in ftcarm_layers.imports:
        if imp.where == layers.TYPING or imp.implicit:
            continue
        a, b = _subpackage(imp.importer), _subpackage(imp.target)
        if b is None or (imp.importer, imp.target) in UPWARD:
            continue
        if a is None:
            assert imp.importer in ("ftcarm", "ftcarm.cli", "ftcarm.__main__"), (
                f"{imp.importer}:{imp.line} -> {imp.target}: a top-level module imports a "
                "subpackage"
            )
        elif rank[b] > rank[a]:
            up.append(f"{imp.importer}:{imp.line} -> {imp.target}")
    assert up == []


def test_every_module_of_src_is_in_a_subpackage_or_a_utility(ftcarm_layers):
    top = sorted(m for m in ftcarm_layers.lines if _subpackage(m) is None)
    assert top == ["ftcarm", "ftcarm.__main__", "ftcarm.cli", "ftcarm.errors", "ftcarm.feedback",
                   "ftcarm.interrupt", "ftcarm.limits", "ftcarm.outdir",
                   "ftcarm.sweep_folder"]  # fmt: skip
