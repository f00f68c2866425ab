"""Every ```python block of the docs runs, so that the docs and the code cannot drift apart.

Each block is written to a script of its own and run by a fresh interpreter in an
empty temporary directory (what a reader does who pastes it into a file). A
subprocess, not ``exec``: the sweep examples start worker processes with
``spawn``, which imports the script again as ``__mp_main__``, and only a real
script file shows whether a block survives that (its ``if __name__ ==
"__main__":`` guard is part of what is tested). Warnings are errors, as in the
rest of the suite.

A block whose first line is ``# not run: REASON`` is skipped with that reason.
Use it only for what the tests cannot have, such as a cluster or a
third-party package that ftcarm does not depend on; make a long example short
(``runs=4``) instead of marking it.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ftcarm

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES: list[Path] = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
]

FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
NOT_RUN = re.compile(r"#\s*not run:\s*(.+)")
TIMEOUT_S = 120


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """``(line number of the opening fence, code)`` for each ```python block of ``path``."""
    text = path.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in FENCE.finditer(text)]


BLOCKS = [
    pytest.param(path, line, code, id=f"{path.name}:{line}")
    for path in DOC_FILES
    for line, code in python_blocks(path)
]


def test_the_docs_have_python_blocks() -> None:
    # Guards the extraction itself: a fence regex that matched nothing would pass everything.
    assert len(BLOCKS) >= 5, [p.id for p in BLOCKS]


@pytest.mark.parametrize(("path", "line", "code"), BLOCKS)
def test_snippet_runs(path: Path, line: int, code: str, tmp_path: Path) -> None:
    first = code.lstrip().splitlines()[0] if code.strip() else ""
    marker = NOT_RUN.fullmatch(first.strip())
    if marker:
        pytest.skip(f"{path.name}:{line}: {marker.group(1)}")
    script = tmp_path / "snippet.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ)
    # The ftcarm under test, also for the sweep's spawned workers.
    src = str(Path(ftcarm.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(
        [sys.executable, "-W", "error", str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    if proc.returncode != 0:
        pytest.fail(
            f"{path.relative_to(ROOT)}:{line}: the block exited with status {proc.returncode}\n"
            f"--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}",
            pytrace=False,
        )
