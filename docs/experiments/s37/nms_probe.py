import functools, sys
import ledgepose.bench.detector as bd
from ledgepose.detector import DetectorConfig, LedgeDetector
samples = bd.render_samples(550, 100, 100)
det = LedgeDetector.from_pretrained(runtime="onnx", threads=2)
for iou in (0.2, 0.3, 0.45, 0.6):
    bd.DetectorConfig = functools.partial(DetectorConfig, iou_threshold=iou)
    rep = bd.evaluate_samples(det, samples)
    print(iou, {g: (round(m["ap50"], 3), round(m["recall"], 3), round(m.get("fp_per_negative", float("nan")), 3)) for g, m in rep.items() if g.startswith(("source", "axis:0"))})
