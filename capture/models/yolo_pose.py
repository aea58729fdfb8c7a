"""Ultralytics YOLOv8 / YOLO11 pose models (bottom-up: every person of the frame in one pass).

Input ``images`` float32 ``[N, 3, 640, 640]``, RGB / 255, centred letterbox padded with 114. Output either raw
``[N, 5 + 3K, anchors]`` (decoded with score > 0.25 and NMS at IoU 0.7) or, exported with ``nms=True``,
``[N, max_det, 6 + 3K]``. The ``kpt_shape`` and ``imgsz`` metadata props are Python literals stored as strings.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import CaptureError
from .base import Person
from .families import layout_for, literal_metadata
from .postprocess import decode_yolo_nms, decode_yolo_raw
from .preprocess import letterbox, to_nchw, unletterbox
from .session import Session

DYNAMIC_BATCH = 4
"""Frames per call for a model with a dynamic batch axis (larger batches gain little on a CPU)."""


def input_hw(session: Session, default: tuple[int, int] = (640, 640)) -> tuple[int, int]:
    """``(height, width)`` of an NCHW model input: its static shape, else the ``imgsz`` metadata, else ``default``."""
    shape = session.inputs[0].shape
    h, w = (shape[2], shape[3]) if len(shape) == 4 else (None, None)
    if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0:
        return h, w
    imgsz = literal_metadata(session, "imgsz")
    if isinstance(imgsz, int):
        return imgsz, imgsz
    if isinstance(imgsz, (list, tuple)) and len(imgsz) == 2:
        return int(imgsz[0]), int(imgsz[1])
    return default


class YoloPoseModel:
    """A `PoseModel` over an Ultralytics pose ONNX file; hint boxes are ignored (bottom-up)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        out = session.outputs[0].shape
        c, n = (out[1], out[2]) if len(out) == 3 else (None, None)
        kpt = literal_metadata(session, "kpt_shape")
        if isinstance(kpt, (list, tuple)) and len(kpt) >= 1:
            k = int(kpt[0])
        elif isinstance(c, int) and isinstance(n, int) and n > c and (c - 5) % 3 == 0:
            k = (c - 5) // 3  # raw [N, 5 + 3K, anchors]
        elif isinstance(n, int) and (n - 6) % 3 == 0:
            k = (n - 6) // 3  # NMS inside [N, max_det, 6 + 3K]
        else:
            raise CaptureError(f"{session.source}: cannot tell the number of keypoints ({session.describe()})")
        self.layout = layout_for(k, session.source)
        self.num_keypoints = k
        self.input_h, self.input_w = input_hw(session)
        self.batch_size = session.preferred_batch(DYNAMIC_BATCH)
        self.name = f"{session.name} (yolo-pose)"

    def __call__(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None] | None = None
    ) -> list[list[Person]]:
        if not len(frames):
            return []
        boxed = [letterbox(f, self.input_h, self.input_w) for f in frames]
        x = to_nchw([b[0] for b in boxed], rgb=True, scale=1 / 255)
        (out,) = self.session.run_batched(self.session.inputs[0].name, x, self.batch_size)[:1]
        results = []
        for i, (_, lb) in enumerate(boxed):
            k3 = 3 * self.num_keypoints
            if out.shape[1] == 5 + k3:  # raw head (decided on the real shape: the axes may be dynamic)
                det = decode_yolo_raw(out[i], self.num_keypoints)
            elif out.shape[2] == 6 + k3:
                det = decode_yolo_nms(out[i], self.num_keypoints)
            else:
                raise CaptureError(
                    f"{self.session.source}: output of shape {list(out.shape)} fits neither [N, {5 + k3}, anchors]"
                    f" nor [N, max_det, {6 + k3}]"
                )
            people = []
            for j in range(len(det.scores)):
                box = unletterbox(det.boxes[j].reshape(2, 2), lb).reshape(4)
                people.append(Person(box, float(det.scores[j]), unletterbox(det.xy[j], lb), det.kp_score[j]))
            results.append(people)
        return results
