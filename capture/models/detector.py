"""Person detectors for top-down pose models: YOLOX and RTMDet ONNX files as rtmlib runs them.

Input ``[1, 3, 640, 640]`` float32 BGR, letterboxed into the top-left corner (``int`` resize, pad 114); YOLOX takes
raw 0-255 values, RTMDet subtracts mean (103.53, 116.28, 123.675) and divides by std (57.375, 57.12, 58.395) (BGR).
Outputs either ``dets [1, N, 5]`` (``x1, y1, x2, y2, score``) and ``labels [1, N]`` (mmdeploy end2end, NMS inside),
or raw YOLOX ``[1, anchors, 5 + classes]`` (grid offsets, log sizes, objectness and class scores; strides 8, 16, 32).
Class 0 is "person"; boxes with score <= 0.3 are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import CaptureError
from .postprocess import nms
from .preprocess import letterbox, to_nchw
from .session import Session
from .yolo_pose import input_hw

DETECTOR_KINDS = ("yolox", "rtmdet")
DETECTOR_SCORE = 0.3
"""Person score below which a detector box is dropped (rtmlib's default)."""
_RTMDET_MEAN = (103.53, 116.28, 123.675)
_RTMDET_STD = (57.375, 57.12, 58.395)


def _yolox_grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    grids, strides = [], []
    for s in (8, 16, 32):
        gy, gx = np.mgrid[0 : h // s, 0 : w // s]
        grids.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
        strides.append(np.full((gx.size, 1), s))
    return np.concatenate(grids).astype(np.float64), np.concatenate(strides).astype(np.float64)


def decode_yolox_raw(output: np.ndarray, input_h: int, input_w: int, iou_threshold: float = 0.45) -> np.ndarray:
    """Person boxes ``[N, 5]`` (``x1, y1, x2, y2, score`` in input pixels) from raw YOLOX rows ``[anchors, 5 + C]``."""
    rows = np.asarray(output, dtype=np.float64)
    grid, stride = _yolox_grid(input_h, input_w)
    if len(grid) != len(rows):
        raise CaptureError(f"YOLOX output has {len(rows)} anchors; a {input_w}x{input_h} input gives {len(grid)}")
    xy = (rows[:, :2] + grid) * stride
    wh = np.exp(np.clip(rows[:, 2:4], None, 50)) * stride
    score = rows[:, 4] * rows[:, 5]
    boxes = np.concatenate([xy - wh / 2, xy + wh / 2], axis=1)
    ok = score > DETECTOR_SCORE
    boxes, score = boxes[ok], score[ok]
    keep = nms(boxes, score, iou_threshold)
    return np.concatenate([boxes[keep], score[keep, None]], axis=1)


class PersonDetector:
    """Person boxes in frame pixels from a YOLOX or RTMDet ONNX model (``kind`` from ``"kind:path"``, else from the
    file name: ``rtmdet`` in it means RTMDet, otherwise YOLOX)."""

    def __init__(self, spec: str, *, threads: int | None = None) -> None:
        kind, _, rest = spec.partition(":")
        if kind.lower() in DETECTOR_KINDS and rest:
            self.kind, path = kind.lower(), rest
        else:
            path = spec
            self.kind = "rtmdet" if "rtmdet" in Path(spec).name.lower() else "yolox"
        self.session = Session(path, threads=threads, calls_in_flight=False)  # one frame per call
        shapes = [o.shape for o in self.session.outputs]
        last = shapes[0][-1] if shapes and len(shapes[0]) == 3 else None
        self.raw = len(shapes) == 1 and isinstance(last, int) and last > 5
        if not self.raw and last != 5:
            raise CaptureError(
                f"{self.session.source}: not a YOLOX/RTMDet person detector ({self.session.describe()}); expected "
                "dets [1,N,5] + labels [1,N], or raw YOLOX [1,anchors,5+classes]"
            )
        self.input_h, self.input_w = input_hw(self.session)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """Person boxes ``[N, 5]`` (``x1, y1, x2, y2, score``, frame pixels) in one BGR frame, best first."""
        img, lb = letterbox(frame, self.input_h, self.input_w, centred=False)
        if self.kind == "rtmdet":
            x = to_nchw([img], rgb=False, mean=_RTMDET_MEAN, std=_RTMDET_STD)
        else:
            x = to_nchw([img], rgb=False)
        outs = self.session.run({self.session.inputs[0].name: x})
        if self.raw:
            dets = decode_yolox_raw(outs[0][0], self.input_h, self.input_w)
        else:
            dets = np.asarray(outs[0][0], dtype=np.float64).reshape(-1, 5)
            if len(outs) > 1:
                dets = dets[np.asarray(outs[1][0]).reshape(-1) == 0]
            dets = dets[dets[:, 4] > DETECTOR_SCORE]
        dets = dets[np.argsort(-dets[:, 4], kind="stable")]
        dets[:, :4] /= lb.ratio
        h, w = frame.shape[:2]
        dets[:, [0, 2]] = np.clip(dets[:, [0, 2]], 0, w)
        dets[:, [1, 3]] = np.clip(dets[:, [1, 3]], 0, h)
        return dets
