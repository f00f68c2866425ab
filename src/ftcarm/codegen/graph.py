"""An expression graph of scalar arithmetic: constants fold as it is built, equal operations
on equal arguments are one node.

Running an algorithm (as :mod:`ftcarm.codegen.tree_plant` runs CRBA and RNEA) on the values of
a :class:`Graph` writes that algorithm specialised to the structure its constants come from;
:mod:`ftcarm.codegen.emit` prints the graph as code.
"""

from __future__ import annotations

from typing import Any

Val = Any  # a float constant or the name of a node of a Graph


class Graph:
    """An expression graph of scalar operations, built one operation at a time (no SymPy).

    A value is a Python float (a constant: the exact 0s and ±1s of a
    :class:`TreeStructure`, and numbers such as 2.0) or the name of a node. Operations
    on constants fold, ``0 x``, ``1 x``, ``x + 0`` and double negations drop out, and
    equal operations on equal arguments are one node (common subexpressions), so
    running an algorithm on these values writes it specialised to the structure. Each
    operation is kept as written: ``(a + b) + c`` stays in that order, so the code
    rounds as the algorithm does where no constant dropped out.
    """

    def __init__(self) -> None:
        self.nodes: dict[str, tuple[str, tuple[Any, ...]]] = {}  # name -> (op, args)
        self._memo: dict[tuple[Any, ...], str] = {}

    def _node(self, op: str, *args: Any) -> str:
        key = (op, *((type(a), a) for a in args))
        name = self._memo.get(key)
        if name is None:
            name = f"x{len(self.nodes)}"
            self.nodes[name] = (op, args)
            self._memo[key] = name
        return name

    def load(self, code: str) -> str:
        return self._node("load", code)

    def call(self, fn: str, a: Val) -> Val:
        return self._node("call", fn, a)

    def neg(self, a: Val) -> Val:
        if isinstance(a, float):
            return -a + 0.0
        op, args = self.nodes[a]
        if op == "neg":
            return args[0]
        return self._node("neg", a)

    def _negated(self, a: Val) -> Val | None:
        if isinstance(a, str) and self.nodes[a][0] == "neg":
            return self.nodes[a][1][0]
        return None

    def add(self, a: Val, b: Val) -> Val:
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if a == 0.0 and isinstance(a, float):
            return b
        if b == 0.0 and isinstance(b, float):
            return a
        nb = self._negated(b)
        if nb is not None:
            return self.sub(a, nb)
        na = self._negated(a)
        if na is not None:
            return self.sub(b, na)
        return self._node("+", a, b)

    def sub(self, a: Val, b: Val) -> Val:
        if isinstance(a, float) and isinstance(b, float):
            return a - b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float) and a == 0.0:
            return self.neg(b)
        nb = self._negated(b)
        if nb is not None:
            return self.add(a, nb)
        return self._node("-", a, b)

    def mul(self, a: Val, b: Val) -> Val:
        if isinstance(a, float) and isinstance(b, float):
            return a * b + 0.0
        if isinstance(b, float):
            a, b = b, a
        if isinstance(a, float):
            if a == 0.0:
                return 0.0
            if a == 1.0:
                return b
            if a == -1.0:
                return self.neg(b)
        na, nb = self._negated(a), self._negated(b)
        if na is not None or nb is not None:
            out = self.mul(a if na is None else na, b if nb is None else nb)
            return out if na is not None and nb is not None else self.neg(out)
        return self._node("*", a, b)

    def sum(self, *terms: Val) -> Val:
        """``((t0 + t1) + t2) + ...``, left to right."""
        out: Val = 0.0
        for t in terms:
            out = self.add(out, t)
        return out

    def dot(self, a: Any, b: Any) -> Val:
        return self.sum(*(self.mul(x, y) for x, y in zip(a, b, strict=True)))

    def cross(self, a: Any, b: Any) -> tuple[Val, Val, Val]:
        return (self.sub(self.mul(a[1], b[2]), self.mul(a[2], b[1])),
                self.sub(self.mul(a[2], b[0]), self.mul(a[0], b[2])),
                self.sub(self.mul(a[0], b[1]), self.mul(a[1], b[0])))  # fmt: skip
