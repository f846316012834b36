"""Whether bfloat16 autocast pays on this CPU, measured rather than assumed.

bf16 autocast halves a training step on CPUs with AMX or AVX-512 BF16 and is many times
slower where the CPU lacks them (emulated: refiner steps of 128 crops ran at 40 crops/s on
an AVX2-only AMD EPYC against 320 in float32, two threads). Every trainer's default is
``"auto"``: time a few steps both ways on the model being trained and keep the faster.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import torch

__all__ = ["BF16_MODES", "measure_autocast", "choose_bf16"]

BF16_MODES = ("auto", "on", "off")


def measure_autocast(model: torch.nn.Module, shape: Sequence[int], steps: int = 3,
                     extra: Sequence[torch.Tensor] = ()) -> dict[str, float]:
    """Seconds per training step (forward + backward) in fp32 and bf16 autocast, best of
    ``steps`` after one warm-up, on random channels-last input of ``shape`` ``(B, C, H, W)``
    (``extra``: further inputs passed after it, e.g. a feature vector per row); the model's
    weights and gradients are restored."""
    state = {k: v.clone() for k, v in model.state_dict().items()}
    was_training = model.training
    model.train()
    x = torch.rand(*shape).contiguous(memory_format=torch.channels_last)
    out: dict[str, float] = {}
    for mode in ("fp32", "bf16"):
        times = []
        for _ in range(steps + 1):
            t0 = time.perf_counter()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=mode == "bf16"):
                y = model(x, *extra)
            y.float().square().mean().backward()
            times.append(time.perf_counter() - t0)
        out[mode] = min(times[1:])
    model.load_state_dict(state)
    model.zero_grad(set_to_none=True)
    model.train(was_training)
    return out


def choose_bf16(mode: str | bool, model: torch.nn.Module, shape: Sequence[int],
                log: Callable[[str], None] = print, extra: Sequence[torch.Tensor] = ()
                ) -> tuple[bool, dict[str, float]]:
    """Resolve a ``bf16`` setting: ``"on"`` / ``True``, ``"off"`` / ``False``, or ``"auto"``
    (bf16 when :func:`measure_autocast` times it at least 5 % faster, with ``extra`` the
    model's further inputs; logged).

    Returns:
        ``(use_bf16, timings)`` (timings empty unless measured).

    Raises:
        ValueError: an unknown mode.
    """
    if isinstance(mode, bool):
        return mode, {}
    if mode not in BF16_MODES:
        raise ValueError(f"bf16 must be one of {BF16_MODES}, got {mode!r}")
    if mode != "auto":
        return mode == "on", {}
    t = measure_autocast(model, shape, extra=extra)
    use = t["bf16"] < 0.95 * t["fp32"]
    log(f"autocast check: fp32 {t['fp32']:.3f} s/step, bf16 {t['bf16']:.3f} s/step "
        f"(input {tuple(shape)}) -> {'bf16' if use else 'fp32'}")
    return use, t
