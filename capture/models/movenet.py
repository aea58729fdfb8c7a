"""MoveNet single-pose (Lightning 192, Thunder 256): NHWC ``[1, S, S, 3]`` RGB 0-255 input (int32, or float32 in
some ports), the frame letterboxed (centred, padded with black, like ``tf.image.resize_with_pad``); output
``[1, 1, 17, 3]`` = ``(y, x, score)`` normalised to the input. One person per frame; hint boxes are ignored.
The person box is the box of the keypoints scoring above `KEYPOINT_THRESHOLD`, its score their mean score."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import CaptureError
from ..layouts import COCO17
from .base import Person
from .postprocess import decode_movenet, keypoint_box
from .preprocess import letterbox, unletterbox
from .session import Session

KEYPOINT_THRESHOLD = 0.3
"""MoveNet's usual keypoint confidence threshold."""


class MoveNetModel:
    """A `PoseModel` over a MoveNet single-pose ONNX file (fixed batch 1: one call per frame, several in flight)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        shape = session.inputs[0].shape
        if len(shape) != 4 or not isinstance(shape[1], int) or shape[1] <= 0:
            raise CaptureError(f"{session.source}: MoveNet needs a fixed [1,S,S,3] input ({session.describe()})")
        self.size = int(shape[1])
        self.dtype = np.int32 if "int" in session.inputs[0].type else np.float32
        self.layout = COCO17
        self.batch_size = session.preferred_batch(1)  # fixed batch 1: several calls at once
        self.name = f"{session.name} (movenet)"

    def __call__(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None] | None = None
    ) -> list[list[Person]]:
        if not len(frames):
            return []
        boxed = [letterbox(frame, self.size, self.size, pad=0) for frame in frames]
        x = np.stack([np.ascontiguousarray(img[:, :, ::-1]) for img, _ in boxed]).astype(self.dtype)
        (out,) = self.session.run_batched(self.session.inputs[0].name, x, self.batch_size)[:1]
        results = []
        for (_, lb), o in zip(boxed, out, strict=True):
            xy_norm, score = decode_movenet(np.asarray(o).reshape(-1, 3)[:17])
            xy = unletterbox(xy_norm * self.size, lb)
            ok = score > KEYPOINT_THRESHOLD
            if not ok.any():
                results.append([])
                continue
            box = keypoint_box(xy, ok)
            results.append([Person(box, float(score[ok].mean()), xy, score)])
        return results
