"""The import structure of ftcarm, read from its sources with ``ast`` (nothing is imported).

    python tools/layers.py [--package src/ftcarm] [--check] [--max-lines N] [--imports]

Prints, for the package's modules:

- a table: module, lines, import floor (0 for a module that imports nothing of the package,
  else 1 + the highest floor of what it imports; the modules of a cycle share one floor),
  how many modules it imports (``--imports``: which), and what it imports for typing only
  (under ``if TYPE_CHECKING:``, which do not count towards floors or cycles);
- import cycles: the strongly connected components of the run-time imports (module level
  and function level);
- function-level imports of the package's modules, and which of them dodge a cycle (would
  close one if moved to the top of their module: the module imported reaches the importing
  one through module-level imports);
- private names (``_x``) imported across modules: ``from .m import _x``, or ``m._x`` read
  through an imported module ``m``. A module whose own name starts with ``_`` (``_toml``)
  is private to the package, not to a module: importing it is not counted;
- modules over ``--max-lines``.

``--check`` exits with status 1 when there is a cycle, a private name imported across
modules or (with ``--max-lines``) a module over the limit; ``tests/test_layers.py`` runs it.
Imports by string (``importlib.import_module``, the registries of components) are not seen.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "ftcarm"

TOP, FUNCTION, TYPING = "top", "function", "typing"
"""Where an import statement is: at module level (class bodies included), inside a
function, or under ``if TYPE_CHECKING:`` (wherever that is)."""


@dataclass(frozen=True)
class Import:
    """One module of the package importing another: ``importer`` imports ``target``."""

    importer: str
    target: str
    where: str  # TOP, FUNCTION or TYPING
    line: int
    names: tuple[str, ...] = ()  # the names taken from target (``from target import a, b``)
    implicit: bool = False  # a package that importing (a module inside) it runs first


@dataclass(frozen=True)
class Private:
    """A private name of ``owner`` used by another module ``user``."""

    user: str
    owner: str
    name: str
    line: int


@dataclass
class Layers:
    """The package's modules and their imports (:func:`scan`)."""

    package: str
    lines: dict[str, int]
    imports: list[Import]
    private: list[Private]
    edges: dict[str, set[str]] = field(init=False)  # run-time imports (top and function)
    top_edges: dict[str, set[str]] = field(init=False)

    def __post_init__(self) -> None:
        self.edges = {m: set() for m in self.lines}
        self.top_edges = {m: set() for m in self.lines}
        for imp in self.imports:
            if imp.importer == imp.target:
                continue
            if imp.where != TYPING:
                self.edges[imp.importer].add(imp.target)
            if imp.where == TOP:
                self.top_edges[imp.importer].add(imp.target)

    def cycles(self) -> list[list[str]]:
        """Strongly connected components of the run-time imports with more than one module."""
        return [c for c in components(self.edges) if len(c) > 1]

    def typing_cycles(self) -> list[list[str]]:
        """Cycles that only typing imports close (not a cycle when the code runs)."""
        with_typing = {m: set(e) for m, e in self.edges.items()}
        for imp in self.imports:
            if imp.where == TYPING and imp.importer != imp.target:
                with_typing[imp.importer].add(imp.target)
        runtime = {frozenset(c) for c in self.cycles()}
        return [c for c in components(with_typing) if len(c) > 1 and frozenset(c) not in runtime]

    def floors(self) -> dict[str, int]:
        """Import floor of every module (the modules of a cycle share one)."""
        comp_of: dict[str, int] = {}
        comps = components(self.edges)  # in reverse topological order: dependencies first
        for i, c in enumerate(comps):
            for m in c:
                comp_of[m] = i
        floor: dict[int, int] = {}
        for i, c in enumerate(comps):
            below = [floor[comp_of[t]] for m in c for t in self.edges[m] if comp_of[t] != i]
            floor[i] = 1 + max(below) if below else 0
        return {m: floor[comp_of[m]] for m in self.lines}

    def function_imports(self) -> list[tuple[Import, bool]]:
        """Function-level imports of the package's modules, each with whether it dodges a
        cycle: the imported module reaches the importer through module-level imports."""
        out = []
        for imp in self.imports:
            if imp.where == FUNCTION and imp.importer != imp.target and not imp.implicit:
                runs = [imp.target, *_parents(imp.target, imp.importer)]
                dodge = any(imp.importer in reachable(self.top_edges, m) for m in runs)
                out.append((imp, dodge))
        return out

    def over(self, max_lines: int) -> list[str]:
        return [m for m, n in self.lines.items() if n > max_lines]


def components(edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components, each sorted, dependencies before dependents."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(edges) + 100))
    try:
        for v in sorted(edges):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return out


def reachable(edges: dict[str, set[str]], start: str) -> set[str]:
    """Every module that ``start`` imports, directly or not (``start`` itself excluded unless
    a cycle leads back to it)."""
    seen: set[str] = set()
    todo = list(edges[start])
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(edges[m])
    return seen


# --------------------------------------------------------------------------- reading


def module_names(package_dir: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the package at ``package_dir``."""
    root = package_dir.name
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(package_dir).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((root, *parts))] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _statements(body: Sequence[ast.stmt], where: str) -> Iterator[tuple[ast.stmt, str]]:
    """Every statement under ``body`` with where it runs (:data:`TOP`, ...)."""
    for node in body:
        yield node, where
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inner = TYPING if where == TYPING else FUNCTION
            yield from _statements(node.body, inner)
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            yield from _statements(node.body, TYPING)
            yield from _statements(node.orelse, where)
        else:
            for name in ("body", "orelse", "finalbody", "handlers", "cases"):
                for child in getattr(node, name, ()):
                    if isinstance(child, ast.stmt):
                        yield from _statements([child], where)
                    elif isinstance(child, (ast.ExceptHandler, ast.match_case)):
                        yield from _statements(child.body, where)


def _base(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module of ``from <level dots><name> import ...`` in ``module``."""
    if level == 0:
        return name or ""
    parts = module.split(".")
    if not is_package:
        parts = parts[:-1]
    parts = parts[: len(parts) - (level - 1)]
    return ".".join([*parts, name] if name else parts)


def scan(package_dir: Path = PACKAGE) -> Layers:
    """Read every module of the package at ``package_dir``."""
    files = module_names(package_dir)
    root = package_dir.name
    lines: dict[str, int] = {}
    imports: list[Import] = []
    private: list[Private] = []
    for module, path in files.items():
        text = path.read_text(encoding="utf-8")
        lines[module] = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
        tree = ast.parse(text, filename=str(path))
        is_package = path.name == "__init__.py"
        aliases: dict[str, str] = {}  # local name -> package module it stands for
        for node, where in _statements(tree.body, TOP):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name == root or a.name.startswith(root + "."):
                        target = _known(a.name, files)
                        imports.append(Import(module, target, where, node.lineno))
                        if a.asname:
                            aliases[a.asname] = a.name
            elif isinstance(node, ast.ImportFrom):
                base = _base(module, is_package, node.level, node.module)
                if base != root and not base.startswith(root + "."):
                    continue
                plain = []
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    if sub in files:  # ``from . import sweep``: the submodule
                        imports.append(Import(module, sub, where, node.lineno))
                        aliases[a.asname or a.name] = sub
                        continue
                    plain.append(a.name)
                    if _private(a.name) and base != module:
                        private.append(Private(module, base, a.name, node.lineno))
                if plain or not node.names:
                    target = _known(base, files)
                    imports.append(Import(module, target, where, node.lineno, tuple(plain)))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr)):  # fmt: skip
                owner = aliases[node.value.id]
                if owner != module:
                    private.append(Private(module, owner, node.attr, node.lineno))
    imports += [Import(imp.importer, p, imp.where, imp.line, implicit=True)
                for imp in imports for p in _parents(imp.target, imp.importer)]  # fmt: skip
    return Layers(root, lines, imports, private)


def _parents(target: str, importer: str) -> list[str]:
    """The packages that importing ``target`` from ``importer`` runs first: those above
    ``target`` that are not above ``importer`` (already running) nor ``importer`` itself."""
    parts = target.split(".")
    above = {".".join(parts[:i]) for i in range(1, len(parts))}
    mine = importer.split(".")
    running = {".".join(mine[:i]) for i in range(1, len(mine) + 1)}
    return sorted(above - running)


def _known(name: str, files: dict[str, Path]) -> str:
    """``name``, or the closest package above it that is a module here (an import of a
    module that does not exist is counted as one of its package)."""
    while name not in files and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


# --------------------------------------------------------------------------- the report


def short(module: str, package: str) -> str:
    return module[len(package) + 1 :] if module != package else package


def table(rows: list[list[str]], head: list[str]) -> str:
    """A Markdown table, its columns padded to line up."""
    width = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    right = [all(r[i].isdigit() for r in rows) and bool(rows) for i in range(len(head))]

    def line(r: list[str]) -> str:
        cells = [c.rjust(w) if rt else c.ljust(w) for c, w, rt in zip(r, width, right, strict=True)]
        return "| " + " | ".join(cells) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if rt else "-" * (w + 2)
                          for w, rt in zip(width, right, strict=True)) + "|"  # fmt: skip
    return "\n".join([line(head), rule, *(line(r) for r in rows)])


def report(
    layers: Layers, max_lines: int | None = None, imports: bool = False
) -> tuple[str, list[str]]:
    """The printed report and the problems that ``--check`` fails on. ``imports``: the
    table names what each module imports (else it counts them)."""
    pkg = layers.package
    floors = layers.floors()
    typing: dict[str, set[str]] = {m: set() for m in layers.lines}
    for imp in layers.imports:
        if imp.where == TYPING and imp.importer != imp.target:
            typing[imp.importer].add(imp.target)

    def names(ms: set[str]) -> str:
        return ", ".join(sorted(short(m, pkg) for m in ms)) or "-"

    order = sorted(layers.lines, key=lambda m: (-floors[m], m))

    def imported(m: str) -> str:
        return names(layers.edges[m] - {m}) if imports else str(len(layers.edges[m] - {m}))

    rows = [[short(m, pkg), str(layers.lines[m]), str(floors[m]), imported(m),
             names(typing[m] - layers.edges[m])] for m in order]  # fmt: skip
    total = sum(layers.lines.values())
    top = max(floors.values(), default=0)
    out = [f"# {pkg}: {len(layers.lines)} modules, {total} lines, floors 0..{top}", ""]
    out += [table(rows, ["module", "lines", "floor", "imports", "typing only"]), ""]
    problems: list[str] = []

    cycles = layers.cycles()
    out.append(f"## import cycles: {len(cycles)}")
    for c in cycles:
        text = " <-> ".join(short(m, pkg) for m in c)
        out.append(f"- {text}")
        problems.append(f"import cycle: {text}")
    for c in layers.typing_cycles():
        out.append(f"- (typing only) {' <-> '.join(short(m, pkg) for m in c)}")
    out.append("")

    fn = layers.function_imports()
    dodges = sum(d for _, d in fn)
    out.append(f"## function-level imports of {pkg} modules: {len(fn)} ({dodges} dodge a cycle)")
    for imp, dodge in sorted(fn, key=lambda x: (not x[1], x[0].importer, x[0].line)):
        what = f" ({', '.join(imp.names)})" if imp.names else ""
        mark = "  DODGES A CYCLE" if dodge else ""
        out.append(f"- {short(imp.importer, pkg)}:{imp.line} -> {short(imp.target, pkg)}"
                   f"{what}{mark}")  # fmt: skip
    out.append("")

    out.append(f"## private names imported across modules: {len(layers.private)}")
    for p in sorted(layers.private, key=lambda p: (p.user, p.line)):
        text = f"{short(p.user, pkg)}:{p.line} uses {short(p.owner, pkg)}.{p.name}"
        out.append(f"- {text}")
        problems.append(f"private name across modules: {text}")
    out.append("")

    if max_lines is not None:
        big = sorted(layers.over(max_lines), key=lambda m: -layers.lines[m])
        out.append(f"## modules over {max_lines} lines: {len(big)}")
        for m in big:
            out.append(f"- {short(m, pkg)}: {layers.lines[m]}")
            problems.append(f"{short(m, pkg)} has {layers.lines[m]} lines (> {max_lines})")
        out.append("")
    else:
        largest = max(layers.lines, key=lambda m: layers.lines[m])
        out += [f"## largest module: {short(largest, pkg)}, {layers.lines[largest]} lines", ""]
    return "\n".join(out), problems


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--package", type=Path, default=PACKAGE, help="the package folder")
    ap.add_argument(
        "--check",
        action="store_true",
        help="exit 1 on a cycle, a private name across modules, a module too long",
    )
    ap.add_argument("--max-lines", type=int, default=None, help="the most lines of a module")
    ap.add_argument("--imports", action="store_true", help="name each module's imports")
    args = ap.parse_args(argv)  # fmt: skip
    if not (args.package / "__init__.py").is_file():
        print(f"layers.py: {args.package} is not a package folder", file=sys.stderr)
        return 2
    text, problems = report(scan(args.package), args.max_lines, args.imports)
    print(text)
    if args.check and problems:
        print(f"layers.py --check: {len(problems)} problem(s)", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
