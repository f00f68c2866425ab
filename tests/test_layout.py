"""ftcarm.components.layout: offsets, sizes, packing and the generated unpacking, from one
declaration."""

from __future__ import annotations

import numpy as np
import pytest

from ftcarm import components
from ftcarm.components import layout
from ftcarm.components.layout import Field, Layout

DEMO = Layout("demo_params", (Field("lam", ("n",)), Field("width"), Field("mu", ("n", "m")),
                              Field("flag", (1,))))  # fmt: skip


def test_offsets_sizes_and_neurons():
    assert DEMO.offsets(4, 3) == {"lam": (0, 4), "width": (4, 5), "mu": (5, 17),
                                  "flag": (17, 18)}  # fmt: skip
    assert DEMO.size(4, 3) == 18 and DEMO.size(4) == 6
    assert DEMO.neurons(18, 4) == 3 and DEMO.neurons(6, 4) == 0
    with pytest.raises(ValueError, match="not its size"):
        DEMO.neurons(19, 4)


def test_pack_and_views_round_trip():
    mu = np.arange(12.0).reshape(4, 3)
    v = DEMO.pack({"lam": [1, 2, 3, 4], "width": 10.0, "mu": mu, "flag": [1.0]}, 4)
    assert v.tolist() == [1, 2, 3, 4, 10, *mu.ravel(), 1]
    views = DEMO.views(v, 4)
    assert np.array_equal(views.mu, mu) and float(views.width) == 10.0
    views.mu[0, 0] = -1.0  # a view: writes through
    assert v[5] == -1.0
    with pytest.raises(ValueError, match="mu has shape"):
        DEMO.pack({"lam": [1, 2, 3, 4], "width": 1.0, "mu": np.zeros((3, 4)), "flag": [0]}, 4)
    with pytest.raises(ValueError, match="missing"):
        DEMO.pack({"lam": [1, 2, 3, 4]}, 4)


def test_generated_unpacking_reads_the_declared_offsets():
    """The expression the kernel modules hold gives the same views as :meth:`Layout.views`."""
    src = DEMO.unpack_source("p", 4)
    assert src == ("demo_params(p[0:4], p[4], p[5:5 + 4 * m].reshape((4, m)), "
                   "p[5 + 4 * m:6 + 4 * m])")  # fmt: skip
    v = np.arange(DEMO.size(4, 3), dtype=float)
    m = eval(DEMO.neurons_source("p.shape[0]", 4), {"p": v})
    got = eval(src, {"p": v, "m": m, "demo_params": DEMO.view})
    for a, b in zip(got, DEMO.views(v, 4), strict=True):
        assert np.array_equal(a, b)
    assert layout.demo_params is DEMO.view  # found by name (Numba's cache)


def test_bad_declarations():
    with pytest.raises(ValueError, match="neither a count"):
        Field("x", ("k",))
    with pytest.raises(ValueError, match="given twice"):
        Layout("twice", (Field("a"), Field("a")))
    with pytest.raises(ValueError, match="no scalar"):
        Layout("writes", (Field("a"),), writable=True)


@pytest.mark.parametrize("name", list(components.CONTROLLERS))
def test_every_controller_packs_its_declared_layout(name):
    """A controller's packed parameters and initial state have its layout's sizes, for the
    neurons its parameters set (ESO's 3n + 1 state is no network: zero neurons)."""
    spec = components.controller_spec(name)
    params, ctx = spec.default_params(4), components.Context(4)
    m = spec.neurons(params)
    p = spec.packed(params, ctx)
    assert p.size == spec.layout.params.size(4, m)
    assert spec.layout.state.neurons(spec.initial_state(params, ctx).size, 4) == m
    views = spec.layout.params.views(p, 4)
    values = spec.pack(params, ctx)
    for f in spec.layout.params.fields:
        assert np.array_equal(getattr(views, f.name), np.asarray(values[f.name], dtype=float))
