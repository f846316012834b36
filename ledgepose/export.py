"""ONNX export of the project's networks and an onnxruntime runner with CPU threads set.

``export_onnx`` writes one self-contained ``.onnx`` file (weights inside, pinned opset,
dynamic batch, string metadata). ``OnnxRunner`` loads it with the thread and spinning
settings that suit a pipeline sharing the cores with classical code (LSD).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["OPSET", "export_onnx", "OnnxRunner", "read_metadata"]

OPSET = 17


def export_onnx(model: torch.nn.Module, path: str | Path, input_shape: Sequence[int],
                metadata: Mapping[str, Any] | None = None, input_name: str = "images",
                output_names: Sequence[str] = ("output",), dynamic_hw: bool = False,
                opset: int = OPSET) -> Path:
    """Export ``model`` (eval mode, float32) to ``path`` and check the file with ``onnx``.

    Args:
        model: a module taking one ``(B, C, H, W)`` float tensor.
        input_shape: example ``(B, C, H, W)``; the batch axis is always dynamic.
        metadata: key/values stored as ONNX ``metadata_props`` (non-strings JSON-encoded).
        dynamic_hw: also make H and W dynamic (fully convolutional models).

    Returns:
        The path written.
    """
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model = model.eval().float()
    example = torch.zeros(tuple(input_shape), dtype=torch.float32)
    axes = {0: "batch", 2: "height", 3: "width"} if dynamic_hw else {0: "batch"}
    dynamic_axes = {input_name: axes, **{n: {0: "batch"} for n in output_names}}
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (example,), str(path), input_names=[input_name],
                          output_names=list(output_names), dynamic_axes=dynamic_axes,
                          opset_version=opset, dynamo=False, do_constant_folding=True)
    model.train(was_training)
    proto = onnx.load(str(path))
    for key, value in (metadata or {}).items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = key, value if isinstance(value, str) else json.dumps(value)
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata stored by :func:`export_onnx` (JSON values decoded)."""
    import onnxruntime as ort

    meta = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_modelmeta()
    out: dict[str, Any] = {}
    for key, value in meta.custom_metadata_map.items():
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


class OnnxRunner:
    """An onnxruntime CPU session with threads set.

    Args:
        path: the ``.onnx`` file.
        threads: intra-op threads (default: ``LEDGEPOSE_THREADS`` or 2).
        spinning: let idle threads spin; off by default because LSD shares the cores.
        optimization: ``"extended"`` or ``"all"`` graph optimisation (measure; NCHWc layouts of
            ``"all"`` sometimes regress).
    """

    def __init__(self, path: str | Path, threads: int | None = None, spinning: bool = False,
                 optimization: str = "extended") -> None:
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"ONNX model not found: {path}")
        levels = {"extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
                  "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                  "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC}
        if optimization not in levels:
            raise ValueError(f"optimization must be one of {sorted(levels)}, got {optimization!r}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads or int(os.environ.get("LEDGEPOSE_THREADS", "2"))
        opts.inter_op_num_threads = 1
        opts.graph_optimization_level = levels[optimization]
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ValueError(f"could not load ONNX model {path}: {exc}") from None
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.path = path

    def __call__(self, x: np.ndarray | torch.Tensor) -> list[np.ndarray]:
        """Run on a ``(B, C, H, W)`` float32 batch; returns the outputs as numpy arrays."""
        arr = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
        return self.session.run(self.output_names, {self.input_name: arr.astype(np.float32)})
