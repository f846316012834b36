"""Command line over the estimator: ``ledgepose detect``, ``ledgepose batch``, ``ledgepose demo``.

``batch DIR --out results.jsonl`` walks ``DIR`` recursively, takes every PNG/TIFF/JPEG/NPY
file in sorted order of its path relative to ``DIR``, and writes one JSON line per file::

    {"path": "sub/f_0001.png", "error": null, "pose": {...}}     # pose found
    {"path": "sub/f_0002.png", "error": null, "pose": null}      # read fine, no ledge
    {"path": "sub/bad.png", "error": "could not decode ...", "pose": null}

Reliability: every row is one ``os.write`` of a complete line on a file opened with
``O_APPEND``, then ``fsync``; a killed run loses at most the frames in flight and leaves
at worst a trailing partial line, which ``--resume`` cuts off before it appends. ``--resume``
skips every path already in the file (error rows included: a bad file stays one error row),
so no row is ever duplicated. With ``--workers N`` frames run in N processes and rows are
still written in input order (results wait in a reorder buffer). Exit status: 0 when every
file was read, 1 when some failed (also failures of an earlier run in a resumed file), 2 on
usage errors (bad arguments, a missing folder, an unreadable camera or altitude file, an
existing ``--out`` without ``--resume`` / ``--overwrite``).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import io
import json
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.camera import Camera
from ledgepose.checks import describe
from ledgepose.io import IMAGE_SUFFIXES, read_frame
from ledgepose.pipeline import MAX_RETRY_GROWTH
from ledgepose.types import RUNTIMES

__all__ = [
    "cli_detect", "cli_batch", "cli_demo", "list_frames", "read_altitude_file", "read_times_file",
    "value_for", "resolve_camera", "load_rows", "RowWriter", "process_file", "default_estimator",
    "CSV_COLUMNS", "sample_dir",
]

DEFAULT_FACTORY = "ledgepose.batch:default_estimator"
CSV_COLUMNS = (
    "path", "error", "score", "orientation_deg", "width_px", "width_m", "yaw_deg",
    "center_x_m", "center_y_m", "center_z_m", "sigma_orientation_deg", "sigma_width_m",
    "box_x1", "box_y1", "box_x2", "box_y2",
)


class UsageError(Exception):
    """A command-line problem: exit status 2."""


# ---------------------------------------------------------------------------- inputs
def list_frames(root: str | Path, exclude: Iterable[str | Path] = ()) -> list[str]:
    """Frame files under ``root`` (recursive), as POSIX paths relative to ``root``, sorted.

    Suffixes (case-insensitive): those of :data:`ledgepose.io.IMAGE_SUFFIXES`. Paths inside
    any ``exclude`` folder (e.g. an overlay folder placed inside ``root``) are left out.
    """
    root = Path(root)
    skip = [Path(e).resolve() for e in exclude]
    out = []
    for p in root.rglob("*"):
        if p.suffix.lower() not in IMAGE_SUFFIXES or not p.is_file():
            continue
        rp = p.resolve()
        if any(rp == s or s in rp.parents for s in skip):
            continue
        out.append(p.relative_to(root).as_posix())
    return sorted(out)


def _read_name_table(path: str | Path, what: str, field: str,
                     check: Callable[[float], str | None]) -> dict[str, float]:
    """``file name, value`` rows of a CSV (a header row allowed, ``#`` comments and blank
    lines skipped) -> ``{name: value}``; ``check`` returns why a value is bad, or None.
    Errors name the file, the line and ``what`` was wrong."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{what} file not found: {path}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{what} file {path} could not be read: {exc}") from None
    out: dict[str, float] = {}
    for lineno, row in enumerate(csv.reader(io.StringIO(text)), 1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        if len(row) < 2:
            raise UsageError(f"{what} file {path} line {lineno}: expected 'file,{field}'")
        name, value = row[0].strip(), row[1].strip()
        try:
            v = float(value)
        except ValueError:
            if lineno == 1:  # header
                continue
            raise UsageError(f"{what} file {path} line {lineno}: {what} {value!r} "
                             "is not a number") from None
        why = check(v)
        if why:
            raise UsageError(f"{what} file {path} line {lineno}: {what} {why}, got {v}")
        out[name.replace("\\", "/")] = v
    return out


def read_altitude_file(path: str | Path) -> dict[str, float]:
    """Altitudes from a CSV of ``file name, altitude_m`` rows (a header row is allowed).

    Names may be paths relative to the batch folder or bare file names.

    Raises:
        UsageError: missing or unreadable file, a row without two fields, a bad altitude.
    """
    return _read_name_table(path, "altitude", "altitude_m",
                            lambda v: None if math.isfinite(v) and v > 0 else "must be > 0")


def read_times_file(path: str | Path) -> dict[str, float]:
    """Frame times from a CSV of ``file name, t_s`` rows (seconds on any clock: a flight
    log's timestamps or offsets from the first frame; a header row is allowed), for
    ``ledgepose track --times``. Names as in :func:`read_altitude_file`.

    Raises:
        UsageError: missing or unreadable file, a row without two fields, a time that is
            not a finite number.
    """
    return _read_name_table(path, "time", "t_s",
                            lambda v: None if math.isfinite(v) else "must be finite")


def value_for(rel: str, table: dict[str, float]) -> float | None:
    """The value of the frame at path ``rel`` (relative to the batch folder) in a table of
    :func:`read_altitude_file` / :func:`read_times_file`: by its path, else by its bare
    file name; ``None`` when neither is listed."""
    if rel in table:
        return table[rel]
    return table.get(rel.rsplit("/", 1)[-1])


def resolve_camera(value: str | None) -> Camera | None:
    """``--camera``: a preset name (:meth:`Camera.presets`) or a calibration YAML/JSON file."""
    if value is None:
        return None
    if value in Camera.presets():
        return Camera.preset(value)
    if Path(value).is_file():
        try:
            return Camera.from_file(value)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    raise UsageError(f"--camera {value!r} is neither a preset ({', '.join(Camera.presets())}) "
                     "nor a calibration file")


# ---------------------------------------------------------------------------- output
def _finite(obj: Any) -> Any:
    """NaN/inf -> None so that every line is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def row_line(row: dict[str, Any]) -> bytes:
    """One row as a complete JSON line (bytes ending in a newline)."""
    return (json.dumps(_finite(row), allow_nan=False, separators=(",", ":")) + "\n").encode()


def load_rows(path: str | Path, repair: bool = True) -> list[dict[str, Any]]:
    """Rows of a JSON Lines results file; the longest valid prefix of complete lines.

    With ``repair`` the file is truncated after that prefix (a torn last line of a killed run,
    or anything after the first line that does not parse), so that appending is safe.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    rows, good = [], 0
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            break
        if not isinstance(row, dict) or "path" not in row:
            break
        rows.append(row)
        good += len(line)
    if repair and good < len(data):
        print(f"ledgepose batch: {path}: dropped {len(data) - good} bytes of an incomplete "
              "or invalid tail", file=sys.stderr)
        os.truncate(path, good)
    return rows


class RowWriter:
    """Appends rows to a JSON Lines file: one ``os.write`` per complete line, then ``fsync``."""

    def __init__(self, path: str | Path, fsync: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self.fsync = fsync

    def write(self, row: dict[str, Any]) -> None:
        line = row_line(row)
        n = os.write(self.fd, line)
        if n != len(line):  # disk full: cut the partial line so the file stays valid
            os.ftruncate(self.fd, os.lseek(self.fd, 0, os.SEEK_END) - n)
            raise OSError(f"short write to {self.path} ({n} of {len(line)} bytes)")
        if self.fsync:
            os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _csv_values(row: dict[str, Any]) -> list[Any]:
    pose = row.get("pose") or {}
    center = pose.get("center_m") or [None] * 3
    box = pose.get("box") or [None] * 4
    vals = [row.get("path"), row.get("error") or ""]
    vals += [pose.get(k) for k in ("score", "orientation_deg", "width_px", "width_m", "yaw_deg")]
    vals += list(center) + [pose.get("sigma_orientation_deg"), pose.get("sigma_width_m")]
    vals += list(box)
    return ["" if v is None else v for v in vals]


def write_csv(rows: list[dict[str, Any]], path: str | Path) -> None:
    """All rows as CSV (:data:`CSV_COLUMNS`), written to a temporary file then renamed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for row in rows:
            w.writerow(_csv_values(row))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


# ---------------------------------------------------------------------------- work
def default_estimator(runtime: str = "onnx", threads: int | None = None) -> Any:
    """The shipped estimator; ``threads``: the detector's CPU threads (default: its own)."""
    from ledgepose.pipeline import LedgePoseEstimator

    kwargs: dict[str, Any] = {"threads": int(threads)} if threads else {}
    return LedgePoseEstimator.from_pretrained(runtime=runtime, **kwargs)


def _load_factory(spec: str) -> Any:
    module, _, name = spec.partition(":")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise UsageError(f"--estimator {spec!r} could not be loaded: {exc}") from None
    if not callable(fn):
        raise UsageError(f"--estimator {spec!r} is not callable")
    return fn


def process_file(estimator: Any, root: str | Path, rel: str, camera: Camera | None,
                 altitude_m: float | None, overlays: str | Path | None = None) -> dict[str, Any]:
    """One batch row for ``root/rel``: read, estimate, optionally draw; never raises for a
    bad file (the reason goes into ``error``)."""
    try:
        frame = read_frame(Path(root) / rel)
        if overlays is None:
            pose = estimator(frame, camera=camera, altitude_m=altitude_m)
        else:
            pose, debug = estimator(frame, camera=camera, altitude_m=altitude_m,
                                    return_debug=True)
            _write_overlay(frame, pose, debug, Path(overlays) / rel)
        return {"path": rel, "error": None, "pose": None if pose is None else pose.to_dict()}
    except Exception as exc:  # noqa: BLE001 - one bad file must not end a flight's batch
        reason = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
        return {"path": rel, "error": reason or type(exc).__name__, "pose": None}


def _write_overlay(frame: np.ndarray, pose: Any, debug: Any, target: Path) -> None:
    import cv2

    from ledgepose.overlay import draw_overlay

    rgb = draw_overlay(frame, pose, debug)
    target = target.with_suffix(".png")
    target.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(target), rgb[..., ::-1]):
        raise OSError(f"could not write overlay {target}")


@dataclass(frozen=True)
class _Job:
    root: str
    camera: Camera | None
    overlays: str | None
    factory: str
    runtime: str
    threads: int
    min_score: float | None = None
    retry_growth: float | None = None
    pair_alternatives: int | None = None


_WORKER: dict[str, Any] = {}


def with_overrides(est: Any, min_score: float | None = None,
                   retry_growth: float | None = None,
                   pair_alternatives: int | None = None) -> Any:
    """``est`` with ``config.min_score`` / ``config.retry_growth`` /
    ``config.pair_alternatives`` replaced (``None``: left as it is; see
    :class:`ledgepose.pipeline.PipelineConfig`).

    Raises:
        UsageError: the estimator has no such ``config`` field to replace.
    """
    changes: dict[str, Any] = {k: float(v) for k, v in (("min_score", min_score),
                                                        ("retry_growth", retry_growth))
                               if v is not None}
    if pair_alternatives is not None:
        changes["pair_alternatives"] = int(pair_alternatives)
    if not changes:
        return est
    cfg = getattr(est, "config", None)
    for key in changes:
        if cfg is None or not hasattr(cfg, key):
            raise UsageError(f"--{key.replace('_', '-')}: the estimator ({describe(est)}) "
                             f"has no config.{key}")
    est.config = replace(cfg, **changes)
    return est


def _init_worker(job: _Job) -> None:
    import cv2
    import torch

    from ledgepose.workers import exit_with_parent

    if mp.parent_process() is not None:  # a pool worker (not the in-process run)
        exit_with_parent()

    torch.set_num_threads(job.threads)
    cv2.setNumThreads(job.threads)
    _WORKER["job"] = job
    try:
        _WORKER["est"] = with_overrides(
            _load_factory(job.factory)(runtime=job.runtime, threads=job.threads),
            job.min_score, job.retry_growth, job.pair_alternatives)
    except (ValueError, OSError) as exc:  # missing / corrupt weights: say so, no traceback
        raise UsageError(f"could not load the estimator: {exc}") from None


def _work(item: tuple[str, float | None]) -> dict[str, Any]:
    job: _Job = _WORKER["job"]
    return process_file(_WORKER["est"], job.root, item[0], job.camera, item[1], job.overlays)


def _results(job: _Job, items: list[tuple[str, float | None]],
             workers: int) -> Iterator[dict[str, Any]]:
    """Rows in input order. With workers, frames run in a process pool, at most
    ``4 * workers`` in flight, and finished rows wait in a reorder buffer until every row
    before them is out."""
    if workers <= 1:
        _init_worker(job)
        yield from map(_work, items)
        return
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")  # fork after torch/onnxruntime threads start can hang
    todo = iter(enumerate(items))
    pending: dict[Any, int] = {}
    ready: dict[int, dict[str, Any]] = {}
    nxt = 0
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(job,)) as pool:
        def refill() -> None:
            while len(pending) + len(ready) < 4 * workers:
                k, item = next(todo, (None, None))
                if item is None:
                    return
                pending[pool.submit(_work, item)] = k

        refill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    ready[pending.pop(fut)] = fut.result()
                except BrokenProcessPool:
                    raise UsageError("a worker process died or could not load the estimator; "
                                     "the rows written so far are kept (--resume continues)"
                                     ) from None
            while nxt in ready:
                yield ready.pop(nxt)
                nxt += 1
            refill()


# ---------------------------------------------------------------------------- batch
@dataclass
class BatchSummary:
    """Counts of one ``batch`` run (over the whole output file, resumed rows included)."""

    rows: int = 0
    poses: int = 0
    no_ledge: int = 0
    failed: int = 0
    skipped: int = 0
    processed: int = 0
    no_altitude: int = 0
    elapsed_s: float = 0.0

    def count(self, row: dict[str, Any]) -> None:
        self.rows += 1
        if row.get("error"):
            self.failed += 1
        elif row.get("pose") is None:
            self.no_ledge += 1
        else:
            self.poses += 1

    def line(self) -> str:
        fps = self.processed / self.elapsed_s if self.elapsed_s > 0 else 0.0
        note = (f"; {self.no_altitude} frames not in the altitude file (pixel results only)"
                if self.no_altitude else "")
        return (f"done {self.rows} files: {self.poses} with a ledge, {self.no_ledge} no ledge, "
                f"{self.failed} failed ({self.skipped} already done, {self.processed} run now); "
                f"time {self.elapsed_s:.1f} s ({fps:.1f} frames/s){note}")


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="ledgepose batch", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)


def run_batch(root: str | Path, out: str | Path, *, csv_path: str | Path | None = None,
              overlays: str | Path | None = None, camera: Camera | None = None,
              altitude_m: float | None = None, altitude_table: dict[str, float] | None = None,
              workers: int = 1, resume: bool = False, overwrite: bool = False,
              factory: str = DEFAULT_FACTORY, runtime: str = "onnx",
              min_score: float | None = None, retry_growth: float | None = None,
              pair_alternatives: int | None = None, progress: bool = True) -> BatchSummary:
    """Library form of ``ledgepose batch`` (see the module docstring for the guarantees).
    ``min_score``, ``retry_growth`` and ``pair_alternatives`` replace the estimator's
    ``config`` fields of those names (``None``: its defaults).

    Raises:
        UsageError: ``root`` is not a folder, or ``out`` holds rows and neither ``resume``
            nor ``overwrite`` is set.
    """
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise UsageError(f"DIR is not a folder: {root}")
    if out.exists() and out.stat().st_size > 0 and not (resume or overwrite):
        raise UsageError(f"--out {out} already holds results; pass --resume to continue it "
                         "or --overwrite to start again")
    if overwrite and not resume and out.exists():
        out.unlink()
    summary = BatchSummary()
    done_rows = load_rows(out) if resume else []
    done = {r["path"] for r in done_rows}
    for r in done_rows:
        summary.count(r)
    exclude = [p for p in (overlays,) if p is not None]
    files = [f for f in list_frames(root, exclude) if f not in done]
    summary.skipped = len(done_rows)
    table = altitude_table or {}
    items = [(f, value_for(f, table) if table else altitude_m) for f in files]
    summary.no_altitude = sum(a is None for _, a in items) if table else 0
    threads = max(1, (os.cpu_count() or 2) // max(1, workers))
    job = _Job(str(root), camera, None if overlays is None else str(overlays), factory,
               runtime, threads, min_score, retry_growth, pair_alternatives)
    t0 = time.perf_counter()
    with RowWriter(out) as writer, _progress(len(items), progress) as bar:
        for row in _results(job, items, workers):
            writer.write(row)
            summary.count(row)
            summary.processed += 1
            bar.update(1)
            if row["error"]:
                bar.set_postfix(failed=summary.failed, refresh=False)
    summary.elapsed_s = time.perf_counter() - t0
    if csv_path is not None:
        write_csv(load_rows(out, repair=False), csv_path)
    return summary


def _in_range(lo: float, hi: float) -> Any:
    """An argparse ``type``: a number in ``[lo, hi]``, else a usage error naming the text."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must lie in [{lo:g}, {hi:g}], got {text!r}")
        return v

    return parse


_unit = _in_range(0.0, 1.0)
_growth = _in_range(0.0, MAX_RETRY_GROWTH)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _count(text: str) -> int:
    """An argparse ``type``: an integer >= 1 (``--workers``, ``--pair-alternatives``)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace | int:
    """Parsed arguments, or the exit status argparse asked for (2 on errors, 0 for --help)."""
    try:
        return parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else 2


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--camera", metavar="PRESET|calib.yaml",
                   help="camera preset name or OpenCV calibration YAML/JSON (metric results)")
    p.add_argument("--runtime", choices=RUNTIMES, default="onnx",
                   help="detector runtime (default onnx = onnxruntime; onnx-int8: the shipped "
                        "INT8 model)")
    p.add_argument("--min-score", type=_unit, default=None, metavar="S",
                   help="report poses scoring at least S in [0, 1] (default: the shipped "
                        "pose verifier's threshold with --camera and an altitude, else "
                        "ledgepose.pipeline.UNVERIFIED_MIN_SCORE; both chosen for <= 2 %% "
                        "false poses on rendered frames; lower finds more ledges and more "
                        "false ones)")
    p.add_argument("--retry-growth", type=_growth, default=None, metavar="G",
                   help="when the verifier withholds a pose, search its box grown by G (a "
                        "fraction of its size) once more (default 0: off; 0.3 raised success "
                        "from 45.7 to 49.7 %% on the rendered pipeline bench, at ~25 %% less "
                        "throughput)")
    p.add_argument("--pair-alternatives", type=_count, default=None, metavar="K",
                   help="with --camera and an altitude, the pose verifier chooses among the "
                        "pair search's K best pairs of a box (default 3; 1 is faster and "
                        "returns the search's best pair)")
    p.add_argument("--estimator", default=DEFAULT_FACTORY, metavar="MODULE:FACTORY",
                   help="advanced: a callable (runtime=..., threads=...) -> estimator; "
                        "default: the shipped model")


def _batch_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose batch",
                                description="Ledge pose for every frame under a folder.")
    p.add_argument("dir", metavar="DIR", help="folder of frames (searched recursively)")
    p.add_argument("--out", required=True, help="JSON Lines results file (one row per file)")
    p.add_argument("--csv", help="also write the results as CSV")
    p.add_argument("--overlays", metavar="DIR", help="write an overlay PNG per frame here")
    alt = p.add_mutually_exclusive_group()
    alt.add_argument("--altitude", type=_positive, metavar="M", help="altitude, metres")
    alt.add_argument("--altitude-file", metavar="F.csv",
                     help="CSV of 'file name, altitude_m' rows (per frame)")
    p.add_argument("--workers", type=_count, default=1, metavar="N",
                   help="worker processes (default 1)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted --out file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_common(p)
    return p


def unverified_hint(camera: Camera | None, altitude_given: bool, min_score: float | None
                    ) -> str | None:
    """A line for the user when poses will go unverified at the default threshold (no
    camera or no altitude, no ``--min-score``), else ``None``."""
    if min_score is not None or (camera is not None and altitude_given):
        return None
    from ledgepose.pipeline import UNVERIFIED_MIN_SCORE

    missing = " and ".join(name for name, have in (("--camera", camera is not None),
                                                    ("--altitude", altitude_given))
                           if not have)
    return (f"note: without {missing} the pose verifier cannot score poses; their detector x "
            f"geometry score must reach the unverified threshold (the shipped estimator's: "
            f"{UNVERIFIED_MIN_SCORE:g}: 1-2 % false poses but few poses on rendered "
            f"frames); pass {missing}, or a lower --min-score")


def cli_batch(argv: list[str]) -> int:
    """``ledgepose batch DIR --out results.jsonl ...``; returns the exit status (0/1/2)."""
    args = _parse(_batch_parser(), argv)
    if isinstance(args, int):
        return args
    try:
        camera = resolve_camera(args.camera)
        table = read_altitude_file(args.altitude_file) if args.altitude_file else None
        _load_factory(args.estimator)
        hint = unverified_hint(camera, args.altitude is not None or table is not None,
                               args.min_score)
        if hint:
            print(f"ledgepose batch: {hint}", file=sys.stderr)
        summary = run_batch(
            args.dir, args.out, csv_path=args.csv, overlays=args.overlays, camera=camera,
            altitude_m=args.altitude, altitude_table=table, workers=args.workers,
            resume=args.resume, overwrite=args.overwrite, factory=args.estimator,
            runtime=args.runtime, min_score=args.min_score, retry_growth=args.retry_growth,
            pair_alternatives=args.pair_alternatives, progress=not args.quiet)
    except UsageError as exc:
        print(f"ledgepose batch: error: {exc}", file=sys.stderr)
        return 2
    print(f"ledgepose batch: {summary.line()}; results: {args.out}", file=sys.stderr)
    return 1 if summary.failed else 0


# ---------------------------------------------------------------------------- detect
def cli_detect(argv: list[str]) -> int:
    """``ledgepose detect FRAME [--overlay out.png] [--camera ...] [--altitude M]``: prints
    the pose as JSON (``null`` when no ledge is seen). Exit 1 when the frame cannot be read."""
    p = argparse.ArgumentParser(prog="ledgepose detect",
                                description="Ledge pose in one frame, printed as JSON.")
    p.add_argument("frame", metavar="FRAME", help="PNG/TIFF/JPEG/NPY thermal frame")
    p.add_argument("--overlay", metavar="out.png", help="write an overlay image")
    p.add_argument("--altitude", type=_positive, metavar="M", help="altitude, metres")
    p.add_argument("--all", action="store_true", help="print every ledge found (a list)")
    _add_common(p)
    args = _parse(p, argv)
    if isinstance(args, int):
        return args
    try:
        camera = resolve_camera(args.camera)
        factory = _load_factory(args.estimator)
    except UsageError as exc:
        print(f"ledgepose detect: error: {exc}", file=sys.stderr)
        return 2
    try:
        frame = read_frame(args.frame)
        est = with_overrides(factory(runtime=args.runtime, threads=None), args.min_score,
                             args.retry_growth, args.pair_alternatives)
        result, debug = est(frame, camera=camera, altitude_m=args.altitude, all=args.all,
                            return_debug=True)
    except UsageError as exc:
        print(f"ledgepose detect: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"ledgepose detect: {exc}", file=sys.stderr)
        return 1
    if args.overlay:
        best = result[0] if args.all and result else (None if args.all else result)
        _write_overlay(frame, best, debug, Path(args.overlay))
    payload = [r.to_dict() for r in result] if args.all else \
        (None if result is None else result.to_dict())
    hint = unverified_hint(camera, args.altitude is not None, args.min_score)
    if hint and not result:
        print(f"ledgepose detect: no pose; {hint}", file=sys.stderr)
    print(json.dumps(_finite(payload), indent=2, allow_nan=False))
    return 0


# ---------------------------------------------------------------------------- demo
def sample_dir() -> Path:
    """The bundled sample folder (frames, truth JSON, ``calib.yaml``, ``altitude.csv``)."""
    return Path(__file__).resolve().parent / "samples"


def _truth(sample: Path, rel: str) -> dict[str, Any] | None:
    path = (sample / rel).with_suffix(".json")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data.get("ledge") if isinstance(data, dict) else None


def _demo_table(rows: list[dict[str, Any]], sample: Path) -> str:
    head = f"{'frame':<22}{'orient deg':>11}{'truth':>8}{'width m':>9}{'truth':>8}{'score':>7}"
    lines = [head, "-" * len(head)]
    for row in rows:
        pose, truth = row.get("pose") or {}, _truth(sample, row["path"]) or {}

        def num(d: dict[str, Any], k: str, fmt: str) -> str:
            v = d.get(k)
            return "-" if v is None else format(v, fmt)

        if not row.get("error") and not pose:
            what = "no ledge" + ("" if truth else " (truth: none)")
            lines.append(f"{row['path']:<22}{what:>11}")
            continue
        lines.append(f"{row['path']:<22}{num(pose, 'orientation_deg', '.1f'):>11}"
                     f"{num(truth, 'orientation_deg', '.1f'):>8}{num(pose, 'width_m', '.3f'):>9}"
                     f"{num(truth, 'width_m', '.3f'):>8}{num(pose, 'score', '.2f'):>7}"
                     + (f"  error: {row['error']}" if row.get("error") else ""))
    return "\n".join(lines)


def cli_demo(argv: list[str]) -> int:
    """``ledgepose demo [--out DIR]``: the shipped estimator on the bundled sample frames;
    writes ``DIR/results.jsonl`` and ``DIR/overlays/*.png`` and prints pose vs truth."""
    p = argparse.ArgumentParser(prog="ledgepose demo",
                                description="Run the estimator on the bundled sample frames.")
    p.add_argument("--out", default="ledgepose_demo", metavar="DIR",
                   help="output folder (default ./ledgepose_demo)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_common(p)
    args = _parse(p, argv)
    if isinstance(args, int):
        return args
    sample, out = sample_dir(), Path(args.out)
    try:
        camera = resolve_camera(args.camera or str(sample / "calib.yaml"))
        table = read_altitude_file(sample / "altitude.csv")
        _load_factory(args.estimator)
        summary = run_batch(sample, out / "results.jsonl", csv_path=out / "results.csv",
                            overlays=out / "overlays", camera=camera, altitude_table=table,
                            overwrite=True, factory=args.estimator, runtime=args.runtime,
                            min_score=args.min_score, retry_growth=args.retry_growth,
                            pair_alternatives=args.pair_alternatives,
                            progress=not args.quiet)
    except UsageError as exc:
        print(f"ledgepose demo: error: {exc}", file=sys.stderr)
        return 2
    print(_demo_table(load_rows(out / "results.jsonl", repair=False), sample))
    print(f"\n{summary.line()}\nresults: {out / 'results.jsonl'}  overlays: {out / 'overlays'}")
    return 1 if summary.failed else 0
