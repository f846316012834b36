"""The ``ledgepose`` command line: one entry point, thin over the library.

Each sub-command forwards its remaining arguments to a ``cli(argv) -> int`` function in the
module that owns the work, so the parser of each command lives beside its code.
Exit status: 0 success, 1 some inputs failed, 2 usage errors.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["main", "COMMANDS"]

# (command, target) -> "module:function"; target None means the command takes no target word.
COMMANDS: dict[tuple[str, str | None], str] = {
    ("synth", "thermal"): "ledgepose.synth.thermal:cli",
    ("synth", "landmarks"): "ledgepose.synth.landmarks:cli",
    ("train", "ledge"): "ledgepose.train.ledge:cli",
    ("train", "landmarks"): "ledgepose.train.landmarks:cli",
    ("train", "landmark-refiner"): "ledgepose.train.landmark_refiner:cli",
    ("train", "landmark-thresholds"): "ledgepose.train.landmark_thresholds:cli",
    ("train", "ledge-refiner"): "ledgepose.train.ledge_refiner:cli",
    ("train", "pair-ranker"): "ledgepose.train.pair_ranker:cli",
    ("train", "edge-offsets"): "ledgepose.train.edge_offsets:cli",
    ("train", "pose-verifier"): "ledgepose.train.pose_verifier:cli",
    ("train", "cross-section"): "ledgepose.train.cross_section:cli",
    ("train", "rerank-rule"): "ledgepose.train.rerank_rule:cli",
    ("export", "ledge"): "ledgepose.detector:cli_export",
    ("export", "landmarks"): "ledgepose.landmarks:cli_export",
    ("bench", "geometry"): "ledgepose.bench.geometry:cli",
    ("bench", "detector"): "ledgepose.bench.detector:cli",
    ("bench", "pipeline"): "ledgepose.bench.pipeline:cli",
    ("bench", "landmarks"): "ledgepose.bench.landmarks:cli",
    ("bench", "track"): "ledgepose.bench.track:cli",
    ("detect", None): "ledgepose.batch:cli_detect",
    ("batch", None): "ledgepose.batch:cli_batch",
    ("track", None): "ledgepose.track:cli",
    ("demo", None): "ledgepose.batch:cli_demo",
}


def _usage() -> str:
    lines = ["usage: ledgepose COMMAND [TARGET] [options]", "", "commands:"]
    for (cmd, target) in COMMANDS:
        lines.append(f"  ledgepose {cmd}{' ' + target if target else ''} ...")
    lines.append("")
    lines.append("Run 'ledgepose COMMAND [TARGET] --help' for the options of one command.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to the owning module; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    key: tuple[str, str | None] | None = None
    if (cmd, None) in COMMANDS:
        key = (cmd, None)
    elif rest and (cmd, rest[0]) in COMMANDS:
        key, rest = (cmd, rest[0]), rest[1:]
    if key is None:
        targets = sorted(t for (c, t) in COMMANDS if c == cmd and t)
        hint = f" (targets: {', '.join(targets)})" if targets else ""
        print(f"ledgepose: unknown command {' '.join(argv[:2])!r}{hint}\n\n{_usage()}",
              file=sys.stderr)
        return 2
    module, func = COMMANDS[key].split(":")
    try:
        fn = getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as exc:
        print(f"ledgepose: command {' '.join(k for k in key if k)!r} is not available: {exc}",
              file=sys.stderr)
        return 2
    try:
        return int(fn(rest) or 0)
    except SystemExit as exc:  # argparse exits 2 on usage errors
        return int(exc.code) if isinstance(exc.code, int) else 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
