"""`Track2D`: one person's 2D keypoints over time.

Conventions: pixels, origin at the top-left corner of the image, x right, y down (the centre of the top-left pixel
is (0.5, 0.5) only by the detector's convention; we store what the detector gives). A missing keypoint has
``xy = NaN`` and ``score = NaN``; scores are in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import CaptureError
from .layouts import Layout


@dataclass(frozen=True, eq=False)
class Track2D:
    """2D keypoints of one subject.

    Attributes:
        layout: the keypoint layout (names and order of the second axis).
        xy: positions ``[frames, keypoints, 2]`` in pixels, NaN where missing.
        score: confidence ``[frames, keypoints]`` in [0, 1], NaN where missing.
        fps: frames per second of the source.
        width, height: image size in pixels.
    """

    layout: Layout
    xy: np.ndarray
    score: np.ndarray
    fps: float
    width: int
    height: int

    def __post_init__(self) -> None:
        xy = np.array(self.xy, dtype=np.float64)
        score = np.array(self.score, dtype=np.float64)
        k = self.layout.num_keypoints
        if xy.ndim != 3 or xy.shape[1:] != (k, 2):
            raise CaptureError(f"xy has shape {xy.shape}; expected [frames, {k}, 2] for layout {self.layout.name}")
        if score.shape != xy.shape[:2]:
            raise CaptureError(f"score has shape {score.shape}; expected {xy.shape[:2]}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise CaptureError(f"fps must be a positive number, got {self.fps!r}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise CaptureError(f"image size must be positive, got {self.width}x{self.height}")
        missing = ~np.all(np.isfinite(xy), axis=-1)
        xy[missing] = np.nan
        score[missing] = np.nan
        for a in (xy, score):
            a.flags.writeable = False
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "score", score)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def num_frames(self) -> int:
        return int(self.xy.shape[0])

    @property
    def num_keypoints(self) -> int:
        return int(self.xy.shape[1])

    @property
    def valid(self) -> np.ndarray:
        """``[frames, keypoints]`` True where the keypoint is present."""
        return np.isfinite(self.score)

    def times(self) -> np.ndarray:
        """Time of each frame in seconds ``[frames]``."""
        return np.arange(self.num_frames) / self.fps

    def slice(self, start: int = 0, stop: int | None = None, step: int = 1) -> Track2D:
        """Frames ``start:stop:step`` (fps divided by ``step``)."""
        return replace(self, xy=self.xy[start:stop:step], score=self.score[start:stop:step], fps=self.fps / step)

    def with_values(self, xy: np.ndarray, score: np.ndarray | None = None) -> Track2D:
        """The same track with new positions (and scores)."""
        return replace(self, xy=xy, score=self.score if score is None else score)
