"""A flat float vector's layout, declared once: its fields, each with a shape in terms of the
arm's joints ``n`` and a network's neurons ``m``.

A controller declares the layout of its packed parameters, its state and its scratch
(:class:`ftcarm.components.specs.ControllerSpec`'s ``layout``), and from the declaration come the
offsets and sizes (:meth:`Layout.offsets`, :meth:`Layout.size`), the packing of values into
the vector (:meth:`Layout.pack`), the neurons a vector's size implies
(:meth:`Layout.neurons`), named views of a vector for a person (:meth:`Layout.views`) and,
for the compiled law, the generated code that unpacks the vector into a named tuple of
views (:meth:`Layout.unpack_source`, written into each kernel module with the offsets as
literals: the law reads ``p.lam[i]``, never ``p[4 * n + i]``)::

    PARAMS = Layout("smc_params", (Field("lam", ("n",)), Field("width"), Field("mu1", ("n", "m"))))
    PARAMS.size(4, 100)                         # 4 + 1 + 400
    PARAMS.pack({"lam": ..., "width": 10.0, "mu1": ...}, n=4)

A scalar field (shape ``()``) unpacks to a float, so it is read-only; a layout the law
writes (a state, a scratch) has array fields only (``writable=True``).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

DIMS = ("n", "m")
"""What a field's shape may be written in besides integers: the joints and the neurons."""

_VIEWS: dict[str, type] = {}
"""The named tuple of every declared layout, by name (:func:`__getattr__`)."""


@dataclass(frozen=True)
class Field:
    """One field of a layout: its ``name`` (the view's attribute), its ``shape`` (integers,
    ``"n"`` and ``"m"``; ``()`` a scalar) and a one-line ``doc``. Every field is float64."""

    name: str
    shape: tuple[int | str, ...] = ()
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or self.name.startswith("_"):
            raise ValueError(f"field {self.name!r}: not a public identifier")
        bad = [d for d in self.shape if not (d in DIMS or (isinstance(d, int) and d >= 0))]
        if bad:
            raise ValueError(f"field {self.name!r}: shape {self.shape}: {bad[0]!r} is neither "
                             f"a count nor one of {', '.join(DIMS)}")  # fmt: skip
        if self.shape.count("m") > 1:
            raise ValueError(f"field {self.name!r}: m at most once in a shape")

    def dims(self, n: int, m: int) -> tuple[int, ...]:
        """The shape for ``n`` joints and ``m`` neurons."""
        return tuple({"n": n, "m": m}.get(d, d) for d in self.shape)  # type: ignore[misc]

    def size(self, n: int, m: int) -> int:
        return math.prod(self.dims(n, m))

    def per_neuron(self, n: int) -> int:
        """Floats per neuron (0 for a field without ``m``)."""
        return self.size(n, 1) if "m" in self.shape else 0


@dataclass(frozen=True)
class Layout:
    """The fields of one flat float vector, in order; ``name`` names its view type (a named
    tuple, importable as ``ftcarm.components.layout.<name>``, so that Numba's cache can refer to
    it)."""

    name: str
    fields: tuple[Field, ...] = ()
    writable: bool = False
    view: type = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {self.name}: a field given twice in {names}")
        if self.writable and any(f.shape == () for f in self.fields):
            raise ValueError(f"layout {self.name}: a layout the law writes has no scalar "
                             "fields (give shape (1,))")  # fmt: skip
        if not self.name.isidentifier():
            raise ValueError(f"layout name {self.name!r}: not an identifier")
        view = _VIEWS.get(self.name)
        if view is None or view._fields != tuple(names):
            view = collections.namedtuple(self.name, names, module=__name__)  # type: ignore[misc]
            view.__doc__ = f"The named views of layout {self.name}: {', '.join(names) or 'none'}."
            _VIEWS[self.name] = view
        object.__setattr__(self, "view", view)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    @property
    def has_neurons(self) -> bool:
        return any("m" in f.shape for f in self.fields)

    def offsets(self, n: int, m: int = 0) -> dict[str, tuple[int, int]]:
        """Each field's ``(start, stop)`` in the vector, for ``n`` joints and ``m`` neurons."""
        out, at = {}, 0
        for f in self.fields:
            out[f.name] = (at, at + f.size(n, m))
            at += f.size(n, m)
        return out

    def size(self, n: int, m: int = 0) -> int:
        return sum(f.size(n, m) for f in self.fields)

    def neurons(self, size: int, n: int) -> int:
        """The neurons ``m`` for which the vector has ``size`` floats (0 for a layout without
        ``m``); ValueError where no ``m`` gives that size."""
        fixed, per = self.size(n, 0), sum(f.per_neuron(n) for f in self.fields)
        m = (size - fixed) // per if per else 0
        if m < 0 or self.size(n, m) != size:
            raise ValueError(f"layout {self.name}: {size} floats is not its size for {n} "
                             f"joints (it is {fixed}{f' + {per} m' if per else ''})")  # fmt: skip
        return m

    def zeros(self, n: int, m: int = 0) -> NDArray[np.float64]:
        return np.zeros(self.size(n, m))

    def pack(self, values: Mapping[str, Any], n: int) -> NDArray[np.float64]:
        """The vector holding ``values`` (one per field, by name, in the field's shape; the
        neurons ``m`` read off the values' shapes). ValueError naming a field missing, extra
        or of another shape."""
        missing = [f for f in self.names if f not in values]
        extra = [k for k in values if k not in self.names]
        if missing or extra:
            raise ValueError(f"layout {self.name}: missing {missing}, unknown {extra}")
        arrays = {f.name: np.asarray(values[f.name], dtype=float) for f in self.fields}
        m = 0
        for f in self.fields:
            if "m" in f.shape and arrays[f.name].ndim == len(f.shape):
                m = arrays[f.name].shape[f.shape.index("m")]
                break
        for f in self.fields:
            if arrays[f.name].shape != f.dims(n, m):
                raise ValueError(f"layout {self.name}: {f.name} has shape "
                                 f"{arrays[f.name].shape}, expected {f.dims(n, m)}")  # fmt: skip
        if not self.fields:
            return np.zeros(0)
        return np.concatenate([arrays[f.name].ravel() for f in self.fields])

    def views(self, vector: NDArray[np.float64], n: int) -> Any:
        """``vector``'s fields as named views (:attr:`view`), each in its shape (a scalar
        field as a 0-d view)."""
        m = self.neurons(vector.shape[0], n)
        off = self.offsets(n, m)
        return self.view(*(vector[slice(*off[f.name])].reshape(f.dims(n, m))
                           for f in self.fields))  # fmt: skip

    def unpack_source(self, vector: str, n: int) -> str:
        """A Python expression building :attr:`view` from the vector named ``vector``: the
        offsets as literals for ``n`` joints, in terms of a variable ``m`` where a field
        has neurons (the generated kernel modules' unpacking)."""
        parts, fixed, per = [], 0, 0
        for f in self.fields:
            start = _linear(fixed, per)
            fixed += f.size(n, 0)
            per += f.per_neuron(n)
            stop = _linear(fixed, per)
            if f.shape == ():
                parts.append(f"{vector}[{start}]")
            elif len(f.shape) == 1:
                parts.append(f"{vector}[{start}:{stop}]")
            else:
                dims = ", ".join("m" if d == "m" else str(f.dims(n, 1)[i])
                                 for i, d in enumerate(f.shape))  # fmt: skip
                parts.append(f"{vector}[{start}:{stop}].reshape(({dims}))")
        return f"{self.name}({', '.join(parts)})"

    def neurons_source(self, size: str, n: int) -> str:
        """A Python expression for the neurons of a vector of the size that expression
        ``size`` gives (:meth:`neurons`, for ``n`` joints): what the generated unpacking
        reads ``m`` from."""
        fixed, per = self.size(n, 0), sum(f.per_neuron(n) for f in self.fields)
        if not per:
            return "0"
        return f"({size} - {fixed}) // {per}" if fixed else f"{size} // {per}"

    def size_source(self, n: int, m: str = "m") -> str:
        """A Python expression for the size, for ``n`` joints and neurons ``m``."""
        return _linear(self.size(n, 0), sum(f.per_neuron(n) for f in self.fields), m)


def _linear(fixed: int, per: int, m: str = "m") -> str:
    """``fixed + per * m`` as short as it gets."""
    if not per:
        return str(fixed)
    term = m if per == 1 else f"{per} * {m}"
    return f"{fixed} + {term}" if fixed else term


def __getattr__(name: str) -> type:
    """A declared layout's view type by its name (how pickle, and so Numba's cache, finds
    it); the declaring component must have been imported."""
    try:
        return _VIEWS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
