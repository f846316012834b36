"""Packaging contract: one distribution, mapped subpackages, no top-level models/geometry,
and the doctests in the public modules run."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil
import subprocess
import sys

import pytest

import ledgepose as lp


def test_no_toplevel_models_or_geometry(tmp_path):
    # From a neutral folder (the repo root itself would put its folders on sys.path).
    code = ("import importlib.util, ledgepose.models, ledgepose.geometry;"
            "print(importlib.util.find_spec('models'), importlib.util.find_spec('geometry'))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["None", "None"]


def test_mapped_subpackages_import():
    import ledgepose.geometry
    import ledgepose.models
    assert ledgepose.models.__name__ == "ledgepose.models"
    assert lp.geometry is ledgepose.geometry


def test_public_names():
    for name in ("Camera", "LedgePose", "Detection", "Landmark", "read_frame"):
        assert name in lp.__all__ and getattr(lp, name) is not None
    assert lp.LANDMARK_CLASSES == ("t_shape", "h_shape", "eight_squares", "concentric_circles",
                                   "h_in_circles")


def _modules():
    for pkg in (lp, importlib.import_module("ledgepose.geometry"),
                importlib.import_module("ledgepose.models")):
        yield pkg.__name__
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            yield info.name


@pytest.mark.parametrize("module", sorted(set(_modules())))
def test_doctests(module):
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} doctest(s) failed in {module}"
