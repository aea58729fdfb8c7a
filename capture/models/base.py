"""The pose-model interface every adapter implements, and the `Person` it returns.

Conventions: frames are BGR uint8 ``[H, W, 3]`` (OpenCV order); every coordinate a model returns is in pixels of
the original frame, x right, y down, origin at the top-left corner of the image (the project's convention: pixel
``(row i, column j)`` has its centre at ``(j + 0.5, i + 0.5)``; published models are decoded by their own published
rules). Scores are in ``[0, 1]``; a keypoint the model reports as absent has ``xy = NaN`` and score 0 (the marker
model does this), other models always return finite positions with their own scores, which callers threshold.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..layouts import Layout


@dataclass(frozen=True, eq=False)
class Person:
    """One person found in one frame.

    Attributes:
        box: ``[4]`` float ``x1, y1, x2, y2`` in pixels of the original frame.
        score: person confidence in ``[0, 1]``.
        xy: ``[keypoints, 2]`` float keypoint positions in pixels of the original frame (in the model's layout).
        kp_score: ``[keypoints]`` float keypoint confidences in ``[0, 1]``.
    """

    box: np.ndarray
    score: float
    xy: np.ndarray
    kp_score: np.ndarray


@runtime_checkable
class PoseModel(Protocol):
    """A pose model: frames in, people out.

    Attributes:
        name: what was loaded, for messages and sidecars (``"yolo11n-pose.onnx (yolo-pose)"``).
        layout: the keypoint layout of every `Person.xy` it returns.
        batch_size: frames per inference call it prefers (1 for a fixed-batch model).
    """

    name: str
    layout: Layout
    batch_size: int

    def __call__(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None] | None = None
    ) -> list[list[Person]]:
        """Every person found in each frame.

        Args:
            frames: BGR uint8 frames ``[H, W, 3]`` each.
            boxes: an optional hint box ``[4]`` (``x1, y1, x2, y2``) per frame, from the tracker; top-down models
                use it instead of running their person detector, bottom-up models ignore it.

        Returns:
            per frame, the list of people found (possibly empty).
        """
        ...
