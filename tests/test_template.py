"""The loop template is an importable module whose needs are declared
(:mod:`ftcarm.codegen.provided`) and checked when a kernel module instantiates it."""

from __future__ import annotations

import builtins
import dis
from pathlib import Path

import pytest

from ftcarm import codegen, load_arm
from ftcarm.codegen import provided, template


def global_reads(fn) -> set[str]:
    return {i.argval for i in dis.get_instructions(fn) if i.opname in ("LOAD_GLOBAL", "LOAD_NAME")}


def test_the_template_reads_only_declared_names() -> None:
    """Every global a piece reads is declared (provided), the template's own (added to the
    kernel module), another piece or a builtin: nothing else is resolved in a kernel module."""
    pieces = {name for name, _ in template.PIECES}
    known = set(provided.NAMES) | set(template._OWN) | pieces | set(dir(builtins))
    for name in pieces:
        assert global_reads(template.SOURCES[name]) <= known, name
    # and each declaration is read by some piece (none is stale)
    read = set().union(*(global_reads(template.SOURCES[name]) for name in pieces))
    assert set(provided.NAMES) <= read


def namespace(tmp_path: Path) -> dict:
    """A kernel module's globals with every declared name (the placeholders themselves)."""
    path = tmp_path / "ftcarm_kernels_fake.py"
    path.write_text("")
    ns = {name: getattr(provided, name) for name in provided.NAMES}
    ns.update(__name__="ftcarm_kernels_fake", __file__=str(path))
    return ns


def test_instantiate_defines_the_pieces_in_the_module(tmp_path: Path) -> None:
    ns = namespace(tmp_path)
    template.instantiate(ns)  # compiles nothing yet (Numba compiles on the first call)
    for name, _ in template.PIECES:
        fn = ns[name].py_func
        assert fn.__globals__ is ns and fn.__module__ == "ftcarm_kernels_fake"
        assert fn.__code__.co_filename == ns["__file__"]  # Numba caches beside the module
    assert ns["np"] is template.np and ns["OK"] == template.OK


@pytest.mark.parametrize(
    ("change", "said"),
    [
        (lambda ns: ns.pop("fault_force"), "no fault_force"),
        (lambda ns: ns.update(nominal_terms=lambda nom, q, dq, M, C, G: None),
         "nominal_terms takes 6 arguments, not 7"),
        (lambda ns: ns.update(NJ=4.0), "NJ is a float, not a int"),
        (lambda ns: ns.update(OK=7), "OK is not the template's"),
    ],
)  # fmt: skip
def test_a_module_that_lacks_a_need_is_a_clear_error(tmp_path: Path, change, said) -> None:
    ns = namespace(tmp_path)
    change(ns)
    with pytest.raises(template.KernelModuleError, match=said) as info:
        template.instantiate(ns)
    assert "ftcarm cache clear" in str(info.value) and ns["__file__"] in str(info.value)
    assert "run_chunk" not in ns


def test_a_generated_module_holds_no_template_source() -> None:
    """The kernel module instantiates the template; it pastes none of its functions."""
    st = codegen.model_structure(load_arm("paper"))
    src = codegen.module_source(
        codegen.Parts(st, st, "ftcarm.components.controllers.pd_g", (), "rosw2", 1)
    )
    assert "instantiate(globals(), njit)" in src
    for name, _ in template.PIECES:
        assert f"def {name}(" not in src
    assert "noqa: F821" not in src
