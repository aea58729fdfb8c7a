"""Camera placement around a motion: azimuth, distance, height and field of view; framing checks.

Conventions: lengths in the motion's file units, along the file's up axis (`synthetic.projection.subject_frame`).
``azimuth_deg`` 0 puts the camera in front of the subject's initial facing; positive azimuths move it toward the
subject's left (counter-clockwise seen from above), so 90 looks at the subject's left side. The camera looks at the
centre of the motion's bounding box (all keypoints, all frames) with the file's up axis up in the image.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

import bvh
from capture import Camera, JointMap

from .errors import SyntheticError
from .projection import SubjectFrame, keypoint_positions, project_points, subject_frame

DEFAULT_MARGIN = 0.05


@dataclass(frozen=True)
class CameraPlacement:
    """Where a synthetic camera stands and what it sees (`place_camera`, `synthetic.make_capture`,
    `synthetic.make_people_capture`); lengths in the motion's file units.

    Attributes:
        azimuth_deg: degrees around the up axis; 0 = in front of the subject's initial facing, 90 = its left.
        distance: horizontal distance from the motion's centre. Default: the smallest distance at which every
            keypoint of every frame stays inside the image with ``margin`` to spare.
        camera_height: height of the camera centre above the floor; default 0.72 of the figure's height (about
            chest height).
        fov_deg: horizontal field of view in degrees; width, height: image size in pixels.
        distortion: optional OpenCV ``(k1, k2, p1, p2, k3)``.
        margin: fraction of the image width/height kept free on each side by the default distance.
    """

    azimuth_deg: float = 0.0
    distance: float | None = None
    camera_height: float | None = None
    fov_deg: float = 50.0
    width: int = 1280
    height: int = 720
    distortion: np.ndarray | tuple[float, ...] | None = None
    margin: float = DEFAULT_MARGIN

    def lens(self) -> Camera:
        """The camera's intrinsics (at the origin): SyntheticError for values no camera has."""
        for label, value in (("distance", self.distance), ("camera height", self.camera_height)):
            if value is not None and not np.isfinite(value):
                raise SyntheticError(f"{label} must be a finite number, got {value!r}")
        if self.distance is not None and self.distance <= 0:
            raise SyntheticError(f"distance must be positive (file units), got {self.distance}")
        if not 1.0 <= self.fov_deg < 179.0:
            raise SyntheticError(f"field of view must be between 1 and 179 degrees, got {self.fov_deg}")
        if self.width < 16 or self.height < 16:
            raise SyntheticError(f"image size must be at least 16x16 pixels, got {self.width}x{self.height}")
        base = Camera.from_fov(self.width, self.height, self.fov_deg)
        if self.distortion is None:
            return base
        return Camera(
            self.width, self.height, base.fx, base.fy, base.cx, base.cy, distortion=np.asarray(self.distortion)
        )

    def height_above_floor(self, stature: float) -> float:
        """The camera centre's height for a figure ``stature`` tall (``camera_height``, or 0.72 of the stature)."""
        return 0.72 * stature if self.camera_height is None else float(self.camera_height)


class SyntheticWarning(UserWarning):
    """A synthetic capture is usable but not what was asked for (keypoints leave the frame)."""


@dataclass(frozen=True)
class Framing:
    """How much of a motion a camera sees.

    Attributes:
        inside: ``[frames, keypoints]`` True where the keypoint is in front of the camera and inside the image.
        mapped: ``[frames, keypoints]`` True where the keypoint exists (mapped joint).
    """

    inside: np.ndarray
    mapped: np.ndarray

    @property
    def frames_out(self) -> int:
        """Frames with at least one mapped keypoint outside the image."""
        return int(np.sum(np.any(self.mapped & ~self.inside, axis=1)))

    @property
    def keypoints_out(self) -> int:
        """Keypoint observations (frame, keypoint) outside the image or behind the camera."""
        return int(np.sum(self.mapped & ~self.inside))

    @property
    def sees_nothing(self) -> bool:
        return not bool(np.any(self.inside))


def framing(points_world: np.ndarray, camera: Camera, margin: float = 0.0) -> Framing:
    """Which keypoints ``[frames, keypoints, 3]`` the camera sees inside the image shrunk by ``margin`` (a
    fraction of each side)."""
    xy, depth = project_points(points_world, camera)
    mx, my = margin * camera.width, margin * camera.height
    with np.errstate(invalid="ignore"):
        inside = (
            (depth > 0)
            & (xy[..., 0] >= mx)
            & (xy[..., 0] <= camera.width - mx)
            & (xy[..., 1] >= my)
            & (xy[..., 1] <= camera.height - my)
        )
    return Framing(inside=inside, mapped=np.all(np.isfinite(points_world), axis=-1))


def _camera_at(base: Camera, frame: SubjectFrame, azimuth_deg: float, distance: float, height: float) -> Camera:
    a = math.radians(azimuth_deg)
    direction = math.cos(a) * frame.forward + math.sin(a) * frame.left
    target = frame.centre
    ground = target - frame.up * float(target @ frame.up - frame.floor)
    eye = ground + direction * distance + frame.up * height
    return base.look_at(eye, target, frame.up)


def place_camera(
    motion: bvh.Motion,
    joint_map: JointMap,
    placement: CameraPlacement = CameraPlacement(),
) -> Camera:
    """A camera around the subject where ``placement`` says, looking at the motion's centre (``motion``,
    ``joint_map``: what is filmed, the keypoints of ``joint_map`` over all frames).

    Warns `SyntheticWarning` (saying how many frames and keypoints) when, with the given options, keypoints leave
    the image; raises SyntheticError when the camera sees no keypoint at all, or for bad values.
    """
    base = placement.lens()
    azimuth_deg, distance, fov_deg = placement.azimuth_deg, placement.distance, placement.fov_deg
    points = keypoint_positions(motion, joint_map)
    frame = subject_frame(motion, joint_map, points)
    h = placement.height_above_floor(frame.stature)
    if distance is None:
        distance = _fitting_distance(base, frame, points, azimuth_deg, h, placement.margin)
    camera = _camera_at(base, frame, azimuth_deg, float(distance), h)
    seen = framing(points, camera)
    if seen.sees_nothing:
        raise SyntheticError(
            f"the camera (azimuth {azimuth_deg:g} deg, distance {distance:g}, height {h:g} file units, field of "
            f"view {fov_deg:g} deg) sees none of the keypoints; leave --distance and --camera-height out (the "
            "default frames the whole motion), or use a larger distance or a wider field of view (1-179 degrees)"
        )
    if seen.keypoints_out:
        warnings.warn(
            f"{seen.keypoints_out} keypoints in {seen.frames_out} of {points.shape[0]} frames are outside the image "
            "or behind the camera; leave --distance out to frame the whole motion",
            SyntheticWarning,
            stacklevel=2,
        )
    return camera


def _fitting_distance(
    base: Camera, frame: SubjectFrame, points: np.ndarray, azimuth_deg: float, height: float, margin: float
) -> float:
    """The smallest distance (bisection on a log scale) at which every keypoint is inside the image margin."""
    extent = float(np.nanmax(np.linalg.norm(points - frame.centre, axis=-1)))
    extent = max(extent, 1e-6)

    def fits(d: float) -> bool:
        cam = _camera_at(base, frame, azimuth_deg, d, height)
        f = framing(points, cam, margin)
        return f.keypoints_out == 0

    lo, hi = 0.05 * extent, 4.0 * extent
    while not fits(hi):
        hi *= 2.0
        if hi > 1e4 * extent:
            raise SyntheticError(
                f"no camera distance frames the motion with a {margin:.0%} margin at this field of view and height"
            )
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
        if hi / lo < 1.001:
            break
    return hi
