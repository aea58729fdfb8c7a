"""Random virtual cameras around a subject, for the lifter's training samples.

Training code only. World: Y up, metres. Camera frame: OpenCV (x right, y down, z forward), ``x_cam = R (x_world -
C)``, with ``R`` a proper rotation (det +1): a frame made by flipping one axis alone is a mirror image, and a lifter
trained on mirror images learns every depth the wrong way round. Images are described by the tangents of their
half fields of view (camera-normalised coordinates), which is all the lifter's input depends on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UP = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class CameraRanges:
    """The distribution cameras are drawn from.

    Attributes:
        fov_long_deg: field of view across the image's long side, uniform in this range (degrees).
        portrait: share of portrait images.
        aspects: long / short side ratios, drawn uniformly.
        body_fill: the body's height as a share of the image's height, uniform in this range (sets the distance).
        min_distance: metres, at least.
        height: the camera's height above the floor, uniform (metres).
        offset: where the body is in the image: the aim point moves by up to this share of the half image,
            uniformly, across and along.
        roll_deg: std of the camera's roll (degrees).
    """

    fov_long_deg: tuple[float, float] = (35.0, 95.0)
    portrait: float = 0.35
    aspects: tuple[float, ...] = (16 / 9, 4 / 3)
    body_fill: tuple[float, float] = (0.3, 0.95)
    min_distance: float = 1.2
    height: tuple[float, float] = (0.2, 2.6)
    offset: float = 0.45
    roll_deg: float = 2.0


@dataclass(frozen=True)
class Cameras:
    """A batch of cameras.

    Attributes:
        R: ``[n, 3, 3]`` world to camera rotations (det +1); C: ``[n, 3]`` centres, world metres.
        tan_half: ``[n, 2]`` tangents of the half fields of view across x and y (the image's extent in
            camera-normalised coordinates).
    """

    R: np.ndarray
    C: np.ndarray
    tan_half: np.ndarray

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Points ``[n, ..., 3]`` (world) in each camera's frame ``[n, ..., 3]``."""
        n = points.shape[0]
        flat = points.reshape(n, -1, 3) - self.C[:, None, :]
        return np.matmul(flat, np.swapaxes(self.R, 1, 2)).reshape(points.shape)


def look_at(eye: np.ndarray, target: np.ndarray, roll: np.ndarray | None = None) -> np.ndarray:
    """Rotations ``[n, 3, 3]`` of cameras at ``eye [n, 3]`` looking at ``target [n, 3]`` with world +Y up in the
    image (rows: x right, y down, z forward), turned by ``roll [n]`` radians about their axis."""
    z = target - eye
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(z, UP)
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-9)
    y = np.cross(z, x)
    if roll is not None:
        c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
        x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z], axis=1)


def random_cameras(
    rng: np.random.Generator, centre: np.ndarray, floor: np.ndarray, stature: np.ndarray, ranges: CameraRanges
) -> Cameras:
    """One camera per subject: the subject's centre ``[n, 3]`` (the mid-hip), its floor height ``[n]`` and stature
    ``[n]`` (metres); azimuth uniform all round, the rest from ``ranges``."""
    n = centre.shape[0]
    fov = np.radians(rng.uniform(*ranges.fov_long_deg, n))
    aspect = np.asarray(ranges.aspects)[rng.integers(0, len(ranges.aspects), n)]
    t_long = np.tan(fov / 2)
    portrait = rng.random(n) < ranges.portrait
    tan_x = np.where(portrait, t_long / aspect, t_long)
    tan_y = np.where(portrait, t_long, t_long / aspect)
    fill = rng.uniform(*ranges.body_fill, n)
    distance = np.maximum(stature / (2.0 * tan_y * fill), ranges.min_distance)
    az = rng.uniform(0.0, 2.0 * np.pi, n)
    cam_height = floor + rng.uniform(*ranges.height, n)
    eye = centre + distance[:, None] * np.stack([np.cos(az), np.zeros(n), np.sin(az)], axis=1)
    eye[:, 1] = cam_height
    # aim near the body so that it stands anywhere in the middle of the image
    body = centre + np.array([0.0, 0.1, 0.0]) * stature[:, None]
    view = body - eye
    dist = np.linalg.norm(view, axis=-1)
    right = np.cross(view / dist[:, None], UP)
    right /= np.maximum(np.linalg.norm(right, axis=-1, keepdims=True), 1e-9)
    up = np.cross(right, view / dist[:, None])
    ox = rng.uniform(-ranges.offset, ranges.offset, n) * tan_x * dist
    oy = rng.uniform(-ranges.offset, ranges.offset, n) * tan_y * dist * 0.5
    target = body + ox[:, None] * right + oy[:, None] * up
    roll = np.radians(rng.normal(0.0, ranges.roll_deg, n))
    return Cameras(look_at(eye, target, roll), eye, np.stack([tan_x, tan_y], axis=1))
