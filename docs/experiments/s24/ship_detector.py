"""Ship a `ledgepose train ledge` fine-tune as the default detector, in place of the shipped
weights of the same name, keeping the near-axis rule and the lineage of the training
stages, then quantise it to the shipped INT8 model (`ship_int8`).

    python docs/experiments/s24/ship_detector.py RUN_DIR BENCH.json "TRAIN COMMAND" "DATA" \
        [WEIGHTS_DIR]

RUN_DIR: the training run's folder (best.pt, config.json, history.json); BENCH.json: a
`ledgepose bench detector --weights RUN_DIR/best.pt --json BENCH.json` of those weights (the
manifest's bench metrics); TRAIN COMMAND: the command that trained it; DATA: its data in
words; WEIGHTS_DIR: the weights folder to ship into (default: the package's). Run from the
repository root with the project installed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ledgepose.detector import (
    load_weights,
    read_manifest,
    ship_int8,
    weights_dir,
    write_shipped_weights,
)


def _is_stage(key: str) -> bool:
    """A training stage's record in the manifest's recipe (``stage1``, ``stage2``, ...)."""
    return key.startswith("stage") and key[5:].isdigit()


def main(run: Path, bench_json: Path, command: str, data: str, out: Path) -> int:
    man_path = out / "manifest.json"
    man = read_manifest(man_path)
    name = man["default"]
    old = man["models"][name]
    history = json.loads((run / "history.json").read_text())
    payload = load_weights(run / "best.pt")
    bench = json.loads(bench_json.read_text())
    if bench["score_threshold"] != old["score_threshold"] or \
            bench.get("axis_score_threshold") != old.get("axis_score_threshold"):
        raise SystemExit(f"{bench_json}: measured at other thresholds than the shipped ones")
    stages = {k: v for k, v in old["training"].items() if _is_stage(k)}
    n = len(stages) + 1
    previous = {k: v for k, v in old["training"].items() if not _is_stage(k)}
    stage = {"what": f"fine-tuned from stage {n - 1}'s shipped weights (`--init`)",
             "command": command, "data": data,
             "config": json.loads((run / "config.json").read_text()),
             "epochs_run": len(history), "images_seen": history[-1]["seen"],
             "wall_minutes": round(history[-1]["elapsed_min"], 1),
             "best_epoch": payload["metrics"].get("epoch"),
             "hardware": "2 shared CPU cores (AMD EPYC, AVX-512 with BF16, no AMX), "
                         "torch 2.13 CPU"}
    training = {**stage, "optimizer": previous.get("optimizer"),
                **stages, f"stage{n - 1}": stages.get(f"stage{n - 1}", previous),
                f"stage{n}": stage}
    metrics = {"validation": payload["metrics"],
               "validation_note": "the training run's own validation frames (its --val-family)",
               "bench": bench["accuracy"], "latency": bench["latency"],
               "bench_command": f"ledgepose bench detector --weights best.pt --json "
                                f"{bench_json.name} (load average "
                                f"{bench['load_avg_1min']:.1f} before)"}
    keep = {k: old[k] for k in ("axis_threshold_choice",) if k in old}
    path = write_shipped_weights(run / "best.pt", name, training, metrics,
                                 score_threshold=old["score_threshold"],
                                 axis_score_threshold=old.get("axis_score_threshold"),
                                 axis_window_deg=old.get("axis_window_deg", 10.0), notes=keep,
                                 out_dir=out)
    print(f"wrote {path}")
    int8 = ship_int8(name, out_dir=out)
    print(f"wrote {int8}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) not in (5, 6):
        raise SystemExit(__doc__)
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], sys.argv[4],
                  Path(sys.argv[5]) if len(sys.argv) == 6 else weights_dir()))
