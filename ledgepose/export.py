"""ONNX export of the project's networks and an onnxruntime runner with CPU threads set.

``export_onnx`` writes one self-contained ``.onnx`` file (weights inside, pinned opset,
dynamic batch, string metadata). ``quantize_int8`` turns such a file into a static INT8
model (QDQ, per-channel weights, activations calibrated on representative inputs).
``OnnxRunner`` loads either with the thread and spinning settings that suit a pipeline
sharing the cores with classical code (LSD).
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["OPSET", "export_onnx", "quantize_int8", "OnnxRunner", "read_metadata"]

OPSET = 17


def export_onnx(model: torch.nn.Module, path: str | Path, input_shape: Sequence[int],
                metadata: Mapping[str, Any] | None = None, input_name: str = "images",
                output_names: Sequence[str] = ("output",), dynamic_hw: bool = False,
                opset: int = OPSET, more_inputs: Mapping[str, Sequence[int]] | None = None
                ) -> Path:
    """Export ``model`` (eval mode, float32) to ``path`` and check the file with ``onnx``.

    Args:
        model: a module taking one ``(B, C, H, W)`` float tensor (and ``more_inputs``).
        input_shape: example ``(B, C, H, W)``; the batch axis is always dynamic.
        metadata: key/values stored as ONNX ``metadata_props`` (non-strings JSON-encoded).
        dynamic_hw: also make H and W dynamic (fully convolutional models).
        more_inputs: further float inputs the model takes after the first, in order: name
            -> example shape (``(B, ...)``, the batch axis dynamic).

    Returns:
        The path written.
    """
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    was_training = model.training
    model = model.eval().float()
    shapes = {input_name: tuple(input_shape), **{k: tuple(v) for k, v in
                                                  (more_inputs or {}).items()}}
    examples = tuple(torch.zeros(sh, dtype=torch.float32) for sh in shapes.values())
    axes = {0: "batch", 2: "height", 3: "width"} if dynamic_hw else {0: "batch"}
    dynamic_axes = {input_name: axes, **{k: {0: "batch"} for k in list(shapes)[1:]},
                    **{n: {0: "batch"} for n in output_names}}
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, examples, str(path), input_names=list(shapes),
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


def quantize_int8(src: str | Path, dst: str | Path, calibration: Sequence[np.ndarray], *,
                  keep_float: Sequence[str] = ("first", "last"),
                  op_types: Sequence[str] = ("Conv", "Gemm", "MatMul"),
                  metadata: Mapping[str, Any] | None = None) -> Path:
    """Static INT8 quantisation of an ONNX model with onnxruntime's tooling.

    QDQ format, weights int8 per output channel, activations uint8 with min/max ranges
    calibrated on ``calibration``. Dynamic quantisation is not offered: it turns Conv into
    ConvInteger, which is often several times slower on CPU. Only
    ``op_types`` are quantised (decode arithmetic, sigmoid/exp, stays float). The metadata of
    ``src`` is kept, plus ``quantization`` (the settings) and any ``metadata`` given.

    Args:
        src: a float32 model written by :func:`export_onnx`.
        dst: where to write the INT8 model.
        calibration: input batches ``(B, C, H, W)`` float32, preprocessed exactly as at
            inference (a few hundred representative frames is plenty).
        keep_float: ``"first"``: keep the convolution that reads the network input in float
            (the raw image range quantises worst); ``"last"``: keep the layer that writes an
            output in float (box regression and scores); node names are allowed too.
        op_types: the operator types to quantise.

    Returns:
        ``dst``.

    Raises:
        ValueError: ``src`` is missing or unreadable, or ``calibration`` is empty or has a
            batch whose shape does not fit the model's input.
    """
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise ValueError(f"ONNX model not found: {src}")
    batches = [np.ascontiguousarray(b, dtype=np.float32) for b in calibration]
    if not batches:
        raise ValueError("calibration must hold at least one input batch")
    try:
        proto = onnx.load(str(src))
    except Exception as exc:  # onnx raises DecodeError and friends
        raise ValueError(f"could not read ONNX model {src}: {exc}") from None
    graph_in = proto.graph.input[0]
    dims = [d.dim_value or None for d in graph_in.type.tensor_type.shape.dim]
    for k, b in enumerate(batches):
        fixed = [(d, n) for d, n in zip(dims[1:], b.shape[1:], strict=False) if d is not None]
        if b.ndim != len(dims) or any(d != n for d, n in fixed):
            raise ValueError(f"calibration batch {k} has shape {b.shape}; the model "
                             f"{src.name} takes {tuple(d or -1 for d in dims)}")
    exclude = _float_nodes(proto, keep_float)

    class _Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter(batches)

        def get_next(self) -> dict[str, np.ndarray] | None:
            b = next(self._it, None)
            return None if b is None else {graph_in.name: b}

    dst.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dst.parent) as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        out = Path(tmp) / dst.name
        quantize_static(str(pre), str(out), _Reader(), quant_format=QuantFormat.QDQ,
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, op_types_to_quantize=list(op_types),
                        nodes_to_exclude=exclude, calibrate_method=CalibrationMethod.MinMax)
        q = onnx.load(str(out))
        del q.metadata_props[:]
        n_inputs = int(sum(len(b) for b in batches))
        settings = {"format": "QDQ", "weights": "int8 per channel", "activations": "uint8",
                    "calibration": "minmax", "calibration_inputs": n_inputs,
                    "float_nodes": exclude, "op_types": list(op_types)}
        props = {p.key: p.value for p in proto.metadata_props}
        props.update({"quantization": json.dumps(settings)})
        props.update({k: v if isinstance(v, str) else json.dumps(v)
                      for k, v in (metadata or {}).items()})
        for key, value in props.items():
            prop = q.metadata_props.add()
            prop.key, prop.value = key, value
        onnx.save(q, str(out))
        os.replace(out, dst)
    return dst


def _float_nodes(proto: Any, keep_float: Sequence[str]) -> list[str]:
    """Names of the nodes :func:`quantize_int8` leaves in float."""
    names = {n.name for n in proto.graph.node}
    inputs = {i.name for i in proto.graph.input}
    outputs = {o.name for o in proto.graph.output}
    out: list[str] = []
    for key in keep_float:
        if key == "first":
            out += [n.name for n in proto.graph.node
                    if n.op_type == "Conv" and n.input and n.input[0] in inputs]
        elif key == "last":
            # the last Conv/Gemm before the outputs: walk back from each output
            producer = {o: n for n in proto.graph.node for o in n.output}
            for name in outputs:
                seen, stack = set(), [name]
                while stack:
                    t = stack.pop()
                    node = producer.get(t)
                    if node is None or node.name in seen:
                        continue
                    seen.add(node.name)
                    if node.op_type in ("Conv", "Gemm", "MatMul"):
                        out.append(node.name)
                        continue
                    stack.extend(node.input)
        elif key in names:
            out.append(key)
        else:
            raise ValueError(f"keep_float: {key!r} is neither 'first', 'last' nor a node name")
    return sorted(set(out))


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
        return self.run({self.input_name: x})

    def run(self, feeds: Mapping[str, np.ndarray | torch.Tensor]) -> list[np.ndarray]:
        """Run on named float32 inputs (a model with several); the outputs as numpy arrays."""
        arrays = {}
        for name, x in feeds.items():
            arr = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
            # no copy when it is float32 already (astype always copies); onnxruntime reads
            # any C-contiguous float32 array
            arrays[name] = np.ascontiguousarray(arr, dtype=np.float32)
        return self.session.run(self.output_names, arrays)


def session_or_none(model: torch.nn.Module, name: str, input_shape: Sequence[int],
                    input_name: str, output_names: Sequence[str], what: str,
                    more_inputs: Mapping[str, Sequence[int]] | None = None) -> OnnxRunner | None:
    """``model`` exported to a temporary file and opened as a one-thread
    :class:`OnnxRunner` (what the learned side models run in), or ``None`` with a
    ``RuntimeWarning`` naming ``what`` when the export or onnxruntime fails (the caller then
    runs the model in torch)."""
    try:
        with tempfile.TemporaryDirectory(prefix="ledgepose-") as tmp:
            path = export_onnx(model, Path(tmp) / name, input_shape, input_name=input_name,
                               output_names=output_names, more_inputs=more_inputs)
            return OnnxRunner(path, threads=1)
    except Exception as exc:  # torch.onnx and onnxruntime raise their own types
        warnings.warn(f"{what}: onnxruntime unavailable ({exc}); running it in torch",
                      RuntimeWarning, stacklevel=4)
        return None
