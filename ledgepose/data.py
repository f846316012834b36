"""Label formats that labelImg writes: YOLO txt and Pascal VOC XML.

YOLO txt: one line per object, ``class cx cy w h`` normalised by the image size; an empty
file for an image with no object. VOC XML: ``<annotation>`` with ``<size>`` and one
``<object><name/><bndbox><xmin/>...</bndbox></object>`` per box, pixel coordinates.
Boxes at this API are ``(x1, y1, x2, y2)`` float pixels.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = [
    "write_yolo_labels", "read_yolo_labels", "write_voc_xml", "read_voc_xml", "read_labels",
    "find_label_file",
]


def _check_boxes(boxes: Sequence, name: str = "boxes") -> np.ndarray:
    arr = np.asarray(boxes, np.float64).reshape(-1, 4) if len(boxes) else np.zeros((0, 4))
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} holds non-finite coordinates")
    return arr


def write_yolo_labels(path: str | Path, boxes: Sequence, classes: Sequence[int],
                      width: int, height: int) -> None:
    """Write YOLO txt labels. ``boxes`` ``(N, 4)`` xyxy pixels, ``classes`` ``(N,)`` ints."""
    arr = _check_boxes(boxes)
    if len(classes) != len(arr):
        raise ValueError(f"got {len(arr)} boxes but {len(classes)} classes")
    lines = []
    for (x1, y1, x2, y2), c in zip(arr, classes, strict=True):
        cx, cy = (x1 + x2) / 2 / width, (y1 + y2) / 2 / height
        w, h = (x2 - x1) / width, (y2 - y1) / height
        lines.append(f"{int(c)} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}")
    Path(path).write_text("\n".join(lines) + ("\n" if lines else ""))


def read_yolo_labels(path: str | Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Read YOLO txt labels -> ``(boxes (N, 4) float32 xyxy pixels, classes (N,) int64)``.

    Raises:
        ValueError: a line that is not ``class cx cy w h`` (names the file and line number).
    """
    boxes, classes = [], []
    for i, line in enumerate(Path(path).read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 5:
            raise ValueError(f"{path}:{i}: expected 'class cx cy w h', got {len(parts)} fields")
        try:
            c = int(parts[0])
            cx, cy, w, h = (float(p) for p in parts[1:])
        except ValueError:
            raise ValueError(f"{path}:{i}: non-numeric YOLO label") from None
        boxes.append([(cx - w / 2) * width, (cy - h / 2) * height,
                      (cx + w / 2) * width, (cy + h / 2) * height])
        classes.append(c)
    return (np.asarray(boxes, np.float32).reshape(-1, 4), np.asarray(classes, np.int64))


def write_voc_xml(path: str | Path, image_name: str, boxes: Sequence, names: Sequence[str],
                  width: int, height: int, depth: int = 1) -> None:
    """Write a Pascal VOC annotation as labelImg does (pixel xyxy, rounded to integers)."""
    arr = _check_boxes(boxes)
    root = ET.Element("annotation")
    ET.SubElement(root, "filename").text = image_name
    size = ET.SubElement(root, "size")
    for key, val in (("width", width), ("height", height), ("depth", depth)):
        ET.SubElement(size, key).text = str(int(val))
    for (x1, y1, x2, y2), name in zip(arr, names, strict=True):
        obj = ET.SubElement(root, "object")
        ET.SubElement(obj, "name").text = name
        ET.SubElement(obj, "difficult").text = "0"
        bb = ET.SubElement(obj, "bndbox")
        for key, val in (("xmin", x1), ("ymin", y1), ("xmax", x2), ("ymax", y2)):
            ET.SubElement(bb, key).text = str(int(round(val)))
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=False)


def read_voc_xml(path: str | Path) -> tuple[np.ndarray, list[str], tuple[int, int]]:
    """Read a VOC XML file -> ``(boxes (N, 4) float32, names, (width, height))``."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not valid VOC XML ({exc})") from None
    try:
        size = root.find("size")
        wh = (int(size.findtext("width")), int(size.findtext("height")))
        boxes, names = [], []
        for obj in root.iter("object"):
            bb = obj.find("bndbox")
            boxes.append([float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")])
            names.append(obj.findtext("name"))
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"{path}: VOC XML misses size or bndbox fields") from None
    return np.asarray(boxes, np.float32).reshape(-1, 4), names, wh


def find_label_file(image_path: str | Path) -> Path | None:
    """The label next to an image as labelImg lays it out: ``labels/<stem>.txt`` beside an
    ``images/`` folder, ``<stem>.txt`` or ``<stem>.xml`` beside the image. ``None`` if absent."""
    p = Path(image_path)
    candidates = [p.with_suffix(".txt"), p.with_suffix(".xml")]
    if p.parent.name == "images":
        base = p.parent.parent
        candidates = [base / "labels" / f"{p.stem}.txt", base / "annotations" / f"{p.stem}.xml",
                      *candidates]
    return next((c for c in candidates if c.is_file()), None)


def read_labels(image_path: str | Path, width: int, height: int,
                class_names: Sequence[str] = ("ledge",)) -> tuple[np.ndarray, np.ndarray]:
    """Boxes and class indices for an image from whichever label file sits beside it.

    Returns empty arrays when there is no label file (a negative frame). VOC names outside
    ``class_names`` raise ``ValueError`` naming the file.
    """
    label = find_label_file(image_path)
    if label is None:
        return np.zeros((0, 4), np.float32), np.zeros((0,), np.int64)
    if label.suffix == ".txt":
        return read_yolo_labels(label, width, height)
    boxes, names, _ = read_voc_xml(label)
    unknown = sorted(set(names) - set(class_names))
    if unknown:
        raise ValueError(f"{label}: unknown class names {unknown}; expected {list(class_names)}")
    return boxes, np.asarray([list(class_names).index(n) for n in names], np.int64)
