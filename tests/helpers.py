"""Helpers shared by several test files (import as ``from helpers import ...``)."""

from __future__ import annotations

import http.server
import json
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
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


class FileHandler(http.server.BaseHTTPRequestHandler):
    """Serves the bytes of ``files`` by path (404 for the rest) and logs every request's path in ``hits``; each
    subclass declares its own two (class attributes) and calls `requested` in ``do_GET``."""

    files: dict[str, bytes]
    hits: list[str]

    def requested(self) -> bytes | None:
        """The requested file's bytes, logged; None after sending 404 for a path not served."""
        self.hits.append(self.path)
        data = self.files.get(self.path)
        if data is None:
            self.send_error(404, "Not Found")
        return data

    def log_message(self, *args: object) -> None:  # keep pytest's output clean
        pass


@contextmanager
def local_server(handler: type[http.server.BaseHTTPRequestHandler]) -> Iterator[str]:
    """An HTTP server on 127.0.0.1 (a free port) answering with ``handler`` on a thread, for the block: its URL."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join()


# A standing figure, 17 COCO keypoints, in units of its height, origin at the hips' midpoint.
FIGURE = np.array(
    [[0.0, -0.45], [-0.03, -0.47], [0.03, -0.47], [-0.06, -0.45], [0.06, -0.45], [-0.12, -0.33], [0.12, -0.33],
     [-0.18, -0.15], [0.18, -0.15], [-0.2, 0.0], [0.2, 0.0], [-0.08, 0.0], [0.08, 0.0], [-0.09, 0.25],
     [0.09, 0.25], [-0.1, 0.5], [0.1, 0.5]]
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class Det:
    """One detection as the trackers take it (box, score, keypoints ``[17, 2]``, their scores); ``who``: the
    identity the test gave it."""

    box: np.ndarray
    score: float
    xy: np.ndarray
    kp_score: np.ndarray
    who: str = ""


def walk_capture():  # -> synthetic.SyntheticCapture
    """The built-in walk, 50 frames at 30 fps, filmed from azimuth 45 without noise or occlusion (the solver
    tests' capture; the camera is known)."""
    import synthetic

    motion = synthetic.builtin_motion("walk", duration=50 / 30.0, fps=30.0)
    return synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=45.0), noise=synthetic.NoiseConfig(occlusion=False)
    )
