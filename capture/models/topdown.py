"""Top-down pose models: a person box per person (hint box, detector or full frame), an affine crop of it as the
model input, and keypoints mapped back from the crop. The family-specific output decoding lives in
`rtmpose.RTMPoseModel` and `heatmap.HeatmapModel`.

Input ``[N, 3, H, W]`` float32 RGB normalised with the ImageNet mean/std (0-255 scale), crop = box centre,
box size x 1.25 grown to the input aspect ratio (see `preprocess.crop_for_box`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import CaptureError
from .base import Person
from .detector import PersonDetector
from .preprocess import RTMPOSE_MEAN, RTMPOSE_STD, Crop, crop_for_box, crop_image, to_nchw, uncrop
from .session import Session
from .yolo_pose import DYNAMIC_BATCH

MAX_PEOPLE = 8
"""Most detector boxes per frame that get a pose (best scores first)."""


class TopDownModel:
    """Shared machinery of top-down `PoseModel`s. Subclasses set ``family`` and implement ``_decode``.

    Person boxes per frame: the hint box when the caller gives one, else the detector's boxes (when there is a
    detector), else the whole frame. Person score: the detector's score, else the mean keypoint score.
    """

    family = "top-down"

    def __init__(self, session: Session, *, detector: str | None = None, threads: int | None = None) -> None:
        self.session = session
        shape = session.inputs[0].shape
        if len(shape) != 4 or not all(isinstance(d, int) and d > 0 for d in shape[2:]):
            raise CaptureError(
                f"{session.source}: a top-down model needs a fixed [N,3,H,W] input ({session.describe()})"
            )
        self.input_size = (int(shape[3]), int(shape[2]))  # (width, height)
        self.detector = PersonDetector(detector, threads=threads) if detector else None
        self.batch_size = session.preferred_batch(DYNAMIC_BATCH)
        self.name = f"{session.name} ({self.family})" + (f" + {self.detector.session.name}" if self.detector else "")

    def _decode(self, outputs: list[np.ndarray], index: int) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints ``[K, 2]`` in model-input pixels and scores ``[K]`` of crop ``index`` of a batch's outputs."""
        raise NotImplementedError

    def _boxes(self, frame: np.ndarray, hint: np.ndarray | None) -> list[tuple[np.ndarray, float | None]]:
        if hint is not None and np.all(np.isfinite(hint)):
            return [(np.asarray(hint, dtype=np.float64).reshape(4), None)]
        if self.detector is not None:
            return [(d[:4], float(d[4])) for d in self.detector(frame)[:MAX_PEOPLE]]
        h, w = frame.shape[:2]
        return [(np.array([0.0, 0.0, w, h]), None)]

    def __call__(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None] | None = None
    ) -> list[list[Person]]:
        hints = list(boxes) if boxes is not None else [None] * len(frames)
        items: list[tuple[int, np.ndarray, float | None, Crop]] = []
        crops = []
        for i, frame in enumerate(frames):
            for box, score in self._boxes(frame, hints[i]):
                crop = crop_for_box(box, self.input_size)
                items.append((i, box, score, crop))
                crops.append(crop_image(frame, crop))
        results: list[list[Person]] = [[] for _ in frames]
        if not crops:
            return results
        x = to_nchw(crops, rgb=True, mean=RTMPOSE_MEAN, std=RTMPOSE_STD)
        outs = self.session.run_batched(self.session.inputs[0].name, x, self.batch_size)
        for j, (i, box, score, crop) in enumerate(items):
            xy, kp_score = self._decode(outs, j)
            person_score = score if score is not None else float(np.mean(kp_score))
            results[i].append(Person(box, person_score, uncrop(xy, crop), kp_score))
        return results
