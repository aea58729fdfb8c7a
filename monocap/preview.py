"""The fit preview video: the input with keypoints and the fitted skeleton on top, beside a side view in 3D.

Layout of each output frame (BGR, 8 bit): on the left the input frame, with the detected keypoints (green dots,
layout edges in thin green) and the fitted skeleton re-projected into the image (red bones between each joint and
its parent, red joint dots); on the right a panel as tall as the video and as wide (plus one column when the
video's width is odd, so the mp4's sizes are even; an odd height gets one black row at the bottom) showing the
fitted world positions from the subject's side: an orthographic projection onto the world Z-Y plane (Z to the
right, Y up), with the floor (y = 0) as a grey line. The panel's scale is fixed for the whole video (from the
tallest frame, floor included) and it follows the figure horizontally (centred on each frame's mean z), so the
skeleton neither drifts out nor changes size (`side_view_mapping`). A joint the fit held planted in a frame (a
foot contact, `solver.FitDiagnostics.planted`) is ringed in both panels. Colours: keypoints ``KEYPOINT_BGR``,
fitted skeleton ``SKELETON_BGR``, planted joints ``PLANTED_BGR``, floor ``FLOOR_BGR``.

Output is an mp4 (``mp4v``) written through `monocap.outputs.atomic_output`; frames are streamed from an iterator.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from capture import Track2D

from .errors import MonocapError
from .outputs import atomic_output

KEYPOINT_BGR = (0, 220, 0)
SKELETON_BGR = (0, 0, 255)
PLANTED_BGR = (0, 220, 255)  # yellow
FLOOR_BGR = (160, 160, 160)
PANEL_BGR = (40, 40, 40)
MARGIN = 0.1  # fraction of the panel left free around the figure


def side_view_mapping(fitted_world: np.ndarray, panel_size: int) -> tuple[float, float, np.ndarray]:
    """How the side panel maps world (z, y) to panel pixels: ``(scale px/unit, floor row, centre z [frames])``.

    Pixel of a point: ``col = panel_size / 2 + scale * (z - centre_z[frame])``, ``row = floor_row - scale * y``.
    """
    w = np.asarray(fitted_world, dtype=np.float64)
    finite = np.all(np.isfinite(w), axis=-1)  # [frames, joints]
    rows = finite.any(axis=1)
    count = finite.sum(axis=1)
    z = np.where(finite, w[..., 2], 0.0)
    centre = z.sum(axis=1) / np.maximum(count, 1)
    if rows.any():
        y = w[..., 1][finite]
        top, bottom = max(float(y.max()), 0.0), min(float(y.min()), 0.0)
        zmax = np.where(finite, w[..., 2], -np.inf).max(axis=1)[rows]
        zmin = np.where(finite, w[..., 2], np.inf).min(axis=1)[rows]
        depth = float((zmax - zmin).max())
    else:
        top, bottom, depth = 1.0, 0.0, 1.0
    extent = max(top - bottom, depth, 1e-6)
    scale = panel_size * (1.0 - 2 * MARGIN) / extent
    floor_row = panel_size * (1.0 - MARGIN) + scale * bottom
    return scale, floor_row, centre


def _point(p: np.ndarray) -> tuple[int, int] | None:
    if not np.all(np.isfinite(p)) or np.any(np.abs(p) > 1e6):
        return None
    return int(np.rint(p[0])), int(np.rint(p[1]))


def _draw_skeleton(cv2, image: np.ndarray, pts: np.ndarray, parents: Sequence[int], colour, thickness: int) -> None:
    for j, p in enumerate(parents):
        a = _point(pts[j])
        if a is None:
            continue
        if p >= 0:
            b = _point(pts[p])
            if b is not None:
                cv2.line(image, a, b, colour, thickness, cv2.LINE_AA)
        cv2.circle(image, a, thickness + 1, colour, -1, cv2.LINE_AA)


def _draw_planted(cv2, image: np.ndarray, pts: np.ndarray, radius: int) -> None:
    for q in pts:
        p = _point(q)
        if p is not None:
            cv2.circle(image, p, radius, PLANTED_BGR, 2, cv2.LINE_AA)


def _draw_keypoints(cv2, image: np.ndarray, track: Track2D, t: int, sx: float, sy: float) -> None:
    if t >= track.num_frames:
        return
    xy = track.xy[t] * np.array([sx, sy])
    for a, b in track.layout.edge_indices:
        pa, pb = _point(xy[a]), _point(xy[b])
        if pa is not None and pb is not None:
            cv2.line(image, pa, pb, KEYPOINT_BGR, 1, cv2.LINE_AA)
    for k in range(track.num_keypoints):
        p = _point(xy[k])
        if p is not None:
            cv2.circle(image, p, 3, KEYPOINT_BGR, -1, cv2.LINE_AA)


def write_preview(
    video_frames: Iterable[np.ndarray],
    out_path: str | os.PathLike[str],
    *,
    fps: float,
    track: Track2D,
    fitted_xy: np.ndarray,
    parents: Sequence[int],
    fitted_world: np.ndarray,
    progress: Callable[[int], None] | None = None,
    planted: np.ndarray | None = None,
) -> int:
    """Write the preview mp4 and return the number of frames written.

    Args:
        video_frames: the input frames, BGR ``[height, width, 3]`` uint8, streamed.
        out_path: the ``.mp4`` to write (atomically).
        fps: frame rate of the output.
        track: the detected keypoints (pixels of the track's image size; scaled to the frames' size if different).
        fitted_xy: the fitted joints re-projected to the image ``[frames, joints, 2]`` (pixels, NaN to skip).
        parents: parent index per joint ``[joints]`` (-1 for a root).
        fitted_world: the fitted joints' world positions ``[frames, joints, 3]`` (Y up, floor at y = 0).
        progress: called with 1 after each frame.
        planted: joints held planted per frame ``[frames, joints]`` bool (ringed); None: none.

    Frames beyond ``fitted_xy``'s length are not written (the preview shows what was fitted).
    """
    import cv2

    xy = np.asarray(fitted_xy, dtype=np.float64)
    world = np.asarray(fitted_world, dtype=np.float64)
    joints = len(parents)
    if xy.ndim != 3 or xy.shape[1:] != (joints, 2) or world.shape != xy.shape[:2] + (3,):
        raise MonocapError(
            f"preview: fitted_xy {xy.shape} and fitted_world {world.shape} must be [frames, {joints}, 2] and "
            f"[frames, {joints}, 3]"
        )
    if not (np.isfinite(fps) and fps > 0):
        raise MonocapError(f"preview: fps must be positive, got {fps!r}")
    held = np.zeros(xy.shape[:2], dtype=bool) if planted is None else np.asarray(planted, dtype=bool)
    if held.shape != xy.shape[:2]:
        raise MonocapError(f"preview: planted {held.shape} must be [frames, {joints}] like fitted_xy")
    mapping: list[Any] = []  # (scale, floor row, centre z) of the side panel, fixed at the first frame

    def draw(t: int, image: np.ndarray, panel: int) -> np.ndarray:
        if not mapping:
            mapping.extend(side_view_mapping(world, panel))
        scale, floor_row, centre = mapping
        h, w = image.shape[:2]
        _draw_keypoints(cv2, image, track, t, w / track.width, h / track.height)
        _draw_skeleton(cv2, image, xy[t], parents, SKELETON_BGR, 2)
        _draw_planted(cv2, image, xy[t][held[t]], max(6, h // 80))
        side = np.empty((h, panel, 3), dtype=np.uint8)
        side[:] = PANEL_BGR
        row = int(np.rint(floor_row))
        cv2.line(side, (0, row), (panel - 1, row), FLOOR_BGR, 1)
        font = max(0.4, h / 1000)
        for n, text in enumerate(("side view (Z-Y)", "red: fit", "green: detected", "yellow: planted")):
            at = (6, int(40 * font * (n + 1)))
            cv2.putText(side, text, at, cv2.FONT_HERSHEY_SIMPLEX, font, FLOOR_BGR, 1, cv2.LINE_AA)
        side_xy = np.stack(
            [panel / 2 + scale * (world[t, :, 2] - centre[t]), floor_row - scale * world[t, :, 1]], axis=-1
        )
        _draw_skeleton(cv2, side, side_xy, parents, SKELETON_BGR, 2)
        _draw_planted(cv2, side, side_xy[held[t]], max(6, h // 80))
        return side

    with atomic_output(out_path) as tmp:
        frames = itertools.islice(video_frames, xy.shape[0])
        written = write_beside_panel(frames, tmp, fps=fps, name=out_path, draw=draw, progress=progress)
        if written == 0:
            raise MonocapError(f"{out_path}: no frames to write (the video gave none, or nothing was fitted)")
    return written


def write_beside_panel(
    video_frames: Iterable[np.ndarray],
    path: str,
    *,
    fps: float,
    name: str | os.PathLike[str],
    draw: Callable[[int, np.ndarray, int], np.ndarray],
    progress: Callable[[int], None] | None = None,
) -> int:
    """Stream ``video_frames`` to the mp4 (``mp4v``) ``path``, each beside a panel; returns the frames written.

    Each frame is made BGR uint8 with an even height (one black row added at the bottom when odd); ``draw(t, image,
    panel)`` draws on frame ``t``'s ``image`` in place and returns the panel, BGR ``[height, panel, 3]`` uint8, where
    ``panel`` is the height plus one when the width is odd (so the mp4's sizes are even). MonocapError, naming
    ``name``, when OpenCV cannot open the writer; likewise when a frame's size differs from the first's.
    """
    import cv2

    written, writer, size = 0, None, (0, 0)
    try:
        for t, frame in enumerate(video_frames):
            image = np.ascontiguousarray(frame, dtype=np.uint8)
            if image.ndim == 2:
                image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            if image.shape[0] % 2:  # the mp4 encoder needs even sizes: pad one black row
                image = np.concatenate([image, np.zeros_like(image[:1])], axis=0)
            h, w = image.shape[:2]
            panel = h + (w % 2)
            if writer is None:
                writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w + panel, h))
                if not writer.isOpened():
                    raise MonocapError(f"{name}: cannot open an mp4 video writer (OpenCV's mp4v codec)")
                size = (w, h)
            elif (w, h) != size:
                raise MonocapError(f"preview: frame {t} is {w}x{h}, earlier frames were {size[0]}x{size[1]}")
            writer.write(np.concatenate([image, draw(t, image, panel)], axis=1))
            written += 1
            if progress is not None:
                progress(1)
    finally:
        if writer is not None:
            writer.release()
    return written
