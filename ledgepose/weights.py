"""Shipped weights on disk: where they live, their sha256, and the manifests that list them.

Shared by the ledge detector (``models/weights/manifest.json``) and the landmark detector
(``models/weights/landmarks_manifest.json``); both manifests are
``{"default": name, "models": {name: {"file", "sha256", ...}}}``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

__all__ = ["weights_dir", "sha256_file", "read_manifest", "write_manifest", "manifest_entry"]


def weights_dir() -> Path:
    """The folder of shipped weights (``ledgepose/models/weights``, editable or installed)."""
    import ledgepose.models

    return Path(ledgepose.models.__file__).resolve().parent / "weights"


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_file(path: str | Path, sha256: str | None, what: str) -> Path:
    """``path`` as a :class:`Path` after checking that it is a file and, when ``sha256`` is
    given, that its digest matches. ``ValueError`` names ``what``, the path and, on a
    mismatch, both digests."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    if sha256 is not None:
        got = sha256_file(path)
        if got != sha256:
            raise ValueError(f"{what} {path} are corrupt: sha256 mismatch, the file has {got}, "
                             f"the manifest lists {sha256} (damaged or replaced file)")
    return path


def read_manifest(path: str | Path, what: str) -> dict[str, Any]:
    """Read a weights manifest; ``ValueError`` naming ``what`` and the path when it is
    missing, not JSON, or lacks ``default`` / ``models``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} manifest not found: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} manifest {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict) or "default" not in data or "models" not in data:
        raise ValueError(f"{what} manifest {path} lacks 'default' / 'models'")
    return data


def write_manifest(path: str | Path, manifest: dict[str, Any]) -> None:
    """Write a manifest atomically (a temporary file, then ``os.replace``), indented JSON."""
    import os

    path = Path(path)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    os.replace(tmp, path)


def manifest_entry(manifest: dict[str, Any], name: str | None, base: Path,
                   what: str) -> tuple[str, dict[str, Any], Path]:
    """``(name, entry, weights path)`` of model ``name`` (default: the manifest's default);
    ``ValueError`` "unknown <what> '<name>'" listing the names the manifest has."""
    name = name or manifest["default"]
    if name not in manifest["models"]:
        raise ValueError(f"unknown {what} {name!r}; the manifest has "
                         f"{sorted(manifest['models'])}")
    entry = manifest["models"][name]
    return name, entry, base / entry["file"]
