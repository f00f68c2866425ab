"""Printing an expression :class:`~ftcarm.codegen.graph.Graph` as straight-line code.

One backend today, Numba-Python (:func:`python_code`): the body of an ``@njit`` function.
A C backend ("Deploy it") prints the same schedule with its own syntax.
"""

from __future__ import annotations

from ftcarm.codegen.graph import Graph, Val


def _schedule(graph: Graph, values: list[Val]) -> tuple[set[str], set[str]]:
    """The nodes ``values`` need, and which of them get a local of their own: a node used
    more than once (the values included), a load or a call; the rest is written into its
    one use."""
    uses: dict[str, int] = {}
    stack = [v for v in values if isinstance(v, str)]
    seen: set[str] = set()
    while stack:
        v = stack.pop()
        uses[v] = uses.get(v, 0) + 1
        if v in seen:
            continue
        seen.add(v)
        op, args = graph.nodes[v]
        if op != "load":
            stack += [a for a in args[1 if op == "call" else 0 :] if isinstance(a, str)]
    local = {v for v in seen if uses[v] > 1 or graph.nodes[v][0] in ("load", "call")}
    return seen, local


def python_code(graph: Graph, values: list[Val]) -> tuple[list[str], list[str], int]:
    """Python lines computing ``values``: ``(lines defining the locals, one expression per
    value, the number of arithmetic operations)``. Each value's expression reads the locals;
    the caller writes where it goes."""
    seen, local = _schedule(graph, values)
    text: dict[str, str] = {}

    def expr(a: Val) -> str:
        if isinstance(a, float):
            return f"({a!r})" if a < 0 else repr(a)
        return a if a in local else text[a]

    lines = []
    ops = 0
    for v in graph.nodes:  # creation order: arguments come first
        if v not in seen:
            continue
        op, args = graph.nodes[v]
        if op == "load":
            t = args[0]
        elif op == "call":
            t = f"{args[0]}({expr(args[1])})"
        elif op == "neg":
            t = f"(-{expr(args[0])})"
            ops += 1
        else:
            t = f"({expr(args[0])} {op} {expr(args[1])})"
            ops += 1
        if v in local:
            lines.append(f"{v} = {t}")
        else:
            text[v] = t
    exprs = []
    for v in values:  # the outermost parentheses of an expression written in place dropped
        e = expr(v)
        exprs.append(e[1:-1] if e.startswith("(") and v not in local else e)
    return lines, exprs, ops
