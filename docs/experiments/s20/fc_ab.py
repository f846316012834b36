"""The FC-128 / FC-4096 A/B of the twentieth session: each network of a training run, alone
and behind the shipped refiner, on the landmark bench's default scenes (5,004 boards, 556 per
brightness 10..90, 500 fakes, 500 empty; seed 101).

    python docs/experiments/s20/fc_ab.py RUN_DIR ... [--json OUT]

Each RUN_DIR is a ``ledgepose train landmarks`` run; its ``best.pt`` is scored (torch, 2
threads), with the shipped network in the same run as the baseline.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from ledgepose.models.landmark_net import LandmarkNet, LandmarkNetConfig, count_parameters

from ledgepose.bench.landmarks import (
    DEFAULT_EMPTY,
    DEFAULT_FAKE,
    DEFAULT_PER_LEVEL,
    DEFAULT_SEED,
    _with_network,
    make_scenes,
    score_detector,
)
from ledgepose.landmarks import LandmarkDetector


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+")
    p.add_argument("--json", default="/tmp/lp-s20/fc_ab.json")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--n-per-level", type=int, default=DEFAULT_PER_LEVEL)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    small = args.n_per_level != DEFAULT_PER_LEVEL  # a smoke run: fewer of everything
    frames, truths = make_scenes(args.n_per_level, 5 if small else DEFAULT_FAKE, DEFAULT_SEED,
                                 5 if small else DEFAULT_EMPTY, progress=True)
    refined = LandmarkDetector.from_pretrained(threads=args.threads)
    nets = {"shipped": LandmarkDetector.from_pretrained(threads=args.threads,
                                                        refine=False).model}
    info = {"shipped": {}}
    for run in args.runs:
        blob = torch.load(Path(run) / "best.pt", map_location="cpu", weights_only=True)
        cfg = LandmarkNetConfig(**blob["config"])
        net = LandmarkNet(cfg)
        net.load_state_dict({k: v for k, v in blob["model"].items() if k != "n_averaged"})
        nets[run] = net
        info[run] = {"epoch": blob["epoch"], "val": blob["metrics"], "fc": cfg.fc_features}
    out = {}
    for name, net in nets.items():
        row = {"parameters": count_parameters(net), **info[name]}
        t0 = time.time()
        alone = LandmarkDetector(net, threads=args.threads)
        row["alone"] = score_detector(alone, frames, truths, progress=f"{name} alone")
        row["with_refiner"] = score_detector(_with_network(alone.model, refined, "torch",
                                                           args.threads), frames, truths,
                                             progress=f"{name} + refiner")
        row["seconds"] = time.time() - t0
        out[name] = row
        a, r = row["alone"], row["with_refiner"]
        print(f"| {name} | {row['parameters'] / 1e6:.2f} M | {100 * a['accuracy']:.2f} % | "
              f"{a['mean_iou']:.3f} | {100 * a['worst_brightness_accuracy']:.1f} % | "
              f"{100 * a['fake_as_circles_rate']:.1f} % | {100 * r['accuracy']:.2f} % | "
              f"{100 * r['worst_brightness_accuracy']:.1f} % | "
              f"{100 * r['empty_accepted_rate']:.1f} % |", flush=True)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
