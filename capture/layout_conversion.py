"""A `Track2D` in another keypoint layout, keypoints matched by name."""

from __future__ import annotations

import numpy as np

from .layouts import Layout
from .track import Track2D


def convert_layout(track: Track2D, layout: Layout) -> Track2D:
    """The track in another layout, keypoints matched by name; keypoints ``layout`` has and ``track`` lacks are
    missing (NaN)."""
    if layout.name == track.layout.name:
        return track
    xy = np.full((track.num_frames, layout.num_keypoints, 2), np.nan)
    score = np.full((track.num_frames, layout.num_keypoints), np.nan)
    for i, name in enumerate(layout.keypoints):
        if name in track.layout.keypoints:
            j = track.layout.keypoints.index(name)
            xy[:, i] = track.xy[:, j]
            score[:, i] = track.score[:, j]
    return Track2D(layout, xy, score, track.fps, track.width, track.height)
