"""Helpers shared by several test files (import as ``from helpers import ...``)."""

from __future__ import annotations

import os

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
