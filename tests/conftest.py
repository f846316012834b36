"""Shared test helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_notebook(name: str, timeout_s: int = 600, **env: str) -> object:
    """Execute ``notebooks/<name>`` top to bottom with ``LEDGEPOSE_NB_*`` env settings.

    Notebooks read small settings from environment variables (e.g. ``LEDGEPOSE_NB_SMALL=1``)
    so that the test suite runs them quickly. Returns the executed notebook.
    """
    import nbformat
    from nbclient import NotebookClient

    path = REPO / "notebooks" / name
    nb = nbformat.read(path, as_version=4)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update({"LEDGEPOSE_NB_SMALL": "1", "MPLBACKEND": "Agg", **env})
    try:
        NotebookClient(nb, timeout=timeout_s, kernel_name="python3",
                       resources={"metadata": {"path": str(path.parent)}}).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


@pytest.fixture
def notebook_runner():
    """The :func:`run_notebook` helper as a fixture."""
    return run_notebook
