"""Estimator factories for `ledgepose bench pipeline --estimator pvf19:NAME`
(PYTHONPATH=docs/experiments/s19): every pose returned (min_score 0), so that the bench
JSON's per-frame scores can be swept offline (docs/experiments/s18/sweep.py).

altK: the verifier chooses among the pair search's K best candidates of a box
(PipelineConfig(pair_alternatives=K)); alt1 is the search's best, as before; altK_nogap
without the ranker gap (SearchConfig.alternative_max_gap)."""

from dataclasses import replace

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config


def _est(runtime, threads, k, max_gap=None):
    gcfg = None
    if max_gap is not None:  # the ranker gap of the further pairs (default: the shipped one)
        base = default_geometry_config()
        gcfg = replace(base, search=replace(base.search, alternative_max_gap=max_gap))
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads, geometry_config=gcfg,
        config=PipelineConfig(min_score=0.0, pair_alternatives=k))


def alt1(runtime="onnx", threads=1):
    return _est(runtime, threads, 1)


def alt2(runtime="onnx", threads=1):
    return _est(runtime, threads, 2)


def alt3(runtime="onnx", threads=1):
    return _est(runtime, threads, 3)


def alt4(runtime="onnx", threads=1):
    return _est(runtime, threads, 4)


def alt2_nogap(runtime="onnx", threads=1):
    """alt2 with every second pair offered (no ranker gap): gate.py's input."""
    return _est(runtime, threads, 2, float("inf"))


def alt3_nogap(runtime="onnx", threads=1):
    return _est(runtime, threads, 3, float("inf"))


def k1(runtime="onnx", threads=1):
    """The shipped estimator (its thresholds) with the pair search's best pair only, as
    before the nineteenth session: the pipeline bench's baseline."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(pair_alternatives=1))


def k1_torch(runtime="onnx", threads=1):
    """The estimator as shipped before the nineteenth session: the search's best pair, the
    patch verifier's networks in torch eager."""
    est = k1(runtime, threads)
    est.verifier.runtime = "torch"
    return est


def k2_torch(runtime="onnx", threads=1):
    """The verifier choosing among two pairs, its networks in torch eager."""
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)
    est.verifier.runtime = "torch"
    return est


def pv19(runtime="onnx", threads=1):
    """alt2 with the verifier refit on both pairs' poses (``train pose-verifier
    --alternatives 2``; the file in ``PV19``, default runs/pv19/pose_verifier.pt)."""
    import os

    from ledgepose.verifier import load_verifier

    est = _est(runtime, threads, 2)
    est.verifier = load_verifier(os.environ.get("PV19", "runs/pv19/pose_verifier.pt"))
    return est


def int8(runtime="onnx", threads=1):
    """alt2 on the shipped INT8 detector (``runtime="onnx-int8"``, whatever the bench asks)."""
    return _est("onnx-int8", threads, 2)
