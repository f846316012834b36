"""Seconds per training step of one pose-verifier patch network (AdamW, batch 256, two
40 x 32 patch channels, 24 features, one thread): the shipped layout and the twice-as-wide
one, float32 or bfloat16 autocast, contiguous or channels-last patches; the median of 15
steps after 5 warm-up ones.

usage: python step_time.py
"""

from __future__ import annotations

import time

import numpy as np
import torch
from ledgepose.models.pose_verifier import PoseVerifierNet


def step_ms(channels: tuple[int, int, int], hidden: int, bf16: bool, last: bool) -> float:
    torch.manual_seed(0)
    net = PoseVerifierNet(24, channels, hidden, 0.1, 2)
    fmt = torch.channels_last if last else torch.contiguous_format
    net = net.to(memory_format=fmt)
    opt = torch.optim.AdamW(net.parameters(), 1e-3)
    x = torch.randn(256, 2, 40, 32).contiguous(memory_format=fmt)
    feats, y = torch.randn(256, 24), (torch.rand(256) < 0.3).float()
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = net(x, feats)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(out.float(), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times[5:]))


def main() -> None:
    torch.set_num_threads(1)
    print("| network | float32 | float32, channels-last | bf16 | bf16, channels-last |")
    print("|---|---|---|---|---|")
    for channels, hidden in (((16, 32, 64), 64), ((32, 64, 128), 128)):
        cells = [f"{step_ms(channels, hidden, bf, cl):.0f} ms"
                 for bf, cl in ((False, False), (False, True), (True, False), (True, True))]
        print(f"| {channels}, hidden {hidden} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
