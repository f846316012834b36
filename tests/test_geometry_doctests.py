"""The docstring examples of the geometry modules run (kornia style: examples are doctests)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["segments", "merge", "projection", "search", "refine", "estimate", "lines"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(f"ledgepose.geometry.{name}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
