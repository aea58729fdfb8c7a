"""Helpers shared by several test files (import as ``from helpers import ...``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def read_frames(path: str | os.PathLike[str]) -> list[np.ndarray]:
    """Every frame of the video ``path``, decoded by OpenCV (BGR ``[height, width, 3]`` uint8), in order."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def write_openpose_frame(path: Path, flat: list[float] | None) -> None:
    """One OpenPose frame file at ``path``: one person with ``pose_keypoints_2d`` ``flat`` (x, y, c per part), or
    nobody (None)."""
    people = [] if flat is None else [{"person_id": [-1], "pose_keypoints_2d": flat}]
    path.write_text(json.dumps({"version": 1.3, "people": people}))
