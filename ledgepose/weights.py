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

__all__ = ["weights_dir", "sha256_file", "read_manifest", "write_manifest", "manifest_entry",
           "listed_file", "ship_listed_file", "read_torch_kind"]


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


def listed_file(key: str, default_name: str, what: str) -> Path | None:
    """A shipped side file (the pair ranker, the pose verifier): the file that the top-level
    entry ``key`` of ``weights_dir() / "manifest.json"`` lists (``default_name`` when the
    entry or its ``file`` is missing), checked against the entry's sha256; ``None`` when no
    such file is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (names ``what`` and the manifest).
    """
    man_path = weights_dir() / "manifest.json"
    entry = (json.loads(man_path.read_text()).get(key) if man_path.is_file() else None) or {}
    path = weights_dir() / (entry.get("file") or default_name)
    if not path.is_file():
        return None
    return check_file(path, entry.get("sha256") or None, f"{what} (listed in {man_path})")


def ship_listed_file(src: str | Path, out_dir: str | Path, name: str, key: str,
                     fields: dict[str, Any]) -> Path:
    """Copy ``src`` into ``out_dir`` as ``name`` (unless it is that file) and list it as the
    top-level entry ``key`` of ``out_dir / "manifest.json"``: ``file``, ``sha256``, ``bytes``,
    then ``fields``. Returns the shipped path."""
    import shutil

    out_dir = Path(out_dir)
    dst = out_dir / name
    if Path(src).resolve() != dst.resolve():
        shutil.copyfile(src, dst)
    man_path = out_dir / "manifest.json"
    man = json.loads(man_path.read_text())
    man[key] = {"file": dst.name, "sha256": sha256_file(dst), "bytes": dst.stat().st_size,
                **fields}
    write_manifest(man_path, man)
    return dst


def save_or_ship(save: Any, out: str | Path | None, name: str, ship: Any) -> Path:
    """What a trainer does with its result: ``save(path)`` it to ``out`` (parent folders made)
    or, with no ``out``, save it as ``name`` in a temporary folder and ``ship(path)`` it into
    the weights folder (which lists it in the manifest). Returns where it went."""
    if out:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        save(path)
        return path
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        save(Path(tmp) / name)
        return Path(ship(Path(tmp) / name))


def read_torch_kind(path: str | Path, kind: str, what: str,
                    features: tuple[str, ...] | None = None,
                    patch_hw: tuple[int, int] | None = None) -> dict[str, Any]:
    """The dict a torch file of ``kind`` holds (``torch.load(..., weights_only=True)``, so no
    code in it runs), for the side files that are torch files (the patch ranker, the patch
    pose verifier); ``ValueError`` naming ``what`` and the file when it is missing, cannot be
    read, or is not a dict whose ``"kind"`` is ``kind``; with ``features`` and ``patch_hw``
    (what this version computes), also when the file was trained on others."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file not found: {path}")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds on a bad file
        raise ValueError(f"{what} file {path} cannot be read: {exc}") from None
    if not isinstance(d, dict) or d.get("kind") != kind:
        raise ValueError(f"{path} is not a {what} file")
    for key, want, name in (("features", features, "features"),
                            ("patch_hw", patch_hw, "patches of rows x cols")):
        if want is None:
            continue
        have = d.get(key)
        if have is None or tuple(have) != tuple(want):
            raise ValueError(f"{what} {path} was trained on {name} {have}; this version "
                             f"computes {list(want) if key == 'features' else tuple(want)}")
    return d
