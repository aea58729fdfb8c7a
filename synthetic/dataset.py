"""`SyntheticCapture`: a known motion seen by a placed camera, its clean and noisy keypoints, and how it was made.

Lengths are in the motion's file units (metres for the built-in motions); pixels as in `capture.Track2D`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bvh
from capture import COCO17, Camera, CaptureError, JointMap, Layout, Track2D
from capture.markers import marker_colors

from .errors import SyntheticError
from .motion_comparison import rules_joint_map
from .noise import NoiseConfig, NoiseTruth, add_noise
from .placement import CameraPlacement, place_camera
from .projection import keypoint_positions, project_points
from .proportions import Proportions, proportioned


@dataclass(frozen=True, eq=False)
class SyntheticCapture:
    """Everything a round trip needs.

    Attributes:
        motion: the truth motion (file units, its own skeleton).
        camera: the placed camera (world = the motion's world).
        joint_map: keypoint -> joint (+ offset) used to make the keypoints.
        clean: projected keypoints ``[frames, keypoints, 2]``, score 1.
        noisy: ``clean`` after the noise model.
        noise: the noise settings; noise_truth: what the noise did.
        marker_colors: ``[keypoints, 3]`` RGB uint8 marker colour of each keypoint in the video.
        points_world: ``[frames, keypoints, 3]`` keypoint world positions (NaN where unmapped).
        name: the built-in motion's name or the source file's path.
        proportions: the segment factors the source motion was re-proportioned by (None: its own skeleton).
    """

    motion: bvh.Motion
    camera: Camera
    joint_map: JointMap
    clean: Track2D
    noisy: Track2D
    noise: NoiseConfig
    noise_truth: NoiseTruth
    marker_colors: np.ndarray
    points_world: np.ndarray
    name: str = ""
    proportions: Proportions | None = None

    @property
    def layout(self) -> Layout:
        return self.joint_map.layout


def default_joint_map(motion: bvh.Motion, layout: Layout = COCO17, *, source: str = "motion") -> JointMap:
    """The joint map of ``motion``'s skeleton by name rules, with its rest pose (all channels zero) as reference.

    This is the map `solver.fit` derives by default from the same skeleton, so a round trip fits exactly the points
    the capture was made of. SyntheticError (naming the unmapped keypoints and the skeleton's joints) when the
    skeleton cannot be mapped.
    """
    try:
        return rules_joint_map(motion, layout)
    except CaptureError as err:
        raise SyntheticError(f"{source}: {err}") from None


def make_capture(
    motion: bvh.Motion,
    *,
    layout: Layout = COCO17,
    joint_map: JointMap | None = None,
    placement: CameraPlacement = CameraPlacement(),
    noise: NoiseConfig | None = None,
    name: str = "",
    camera: Camera | None = None,
    proportions: Proportions | None = None,
) -> SyntheticCapture:
    """Place a camera (`synthetic.place_camera` where ``placement`` says), project, add noise (`synthetic.add_noise`).

    ``joint_map`` defaults to `default_joint_map` for ``layout``. ``proportions``: the motion is first
    re-proportioned (`synthetic.proportioned`: the same channel values on a body built otherwise), and that is the
    truth. The motion is passed through BVH text once, so ``capture.motion`` (and every keypoint) is exactly what
    ``truth.bvh`` holds. ``camera``: film with this camera instead of placing one (``placement`` is then
    unused; several people seen by one camera).
    """
    if motion.num_frames == 0:
        raise SyntheticError(f"{name or 'motion'}: the motion has no frames")
    jm = default_joint_map(motion, layout, source=name or "motion") if joint_map is None else joint_map
    if proportions is not None:
        motion = proportioned(motion, proportions, jm)
    motion = bvh.loads(bvh.dumps(motion))  # the truth is exactly what truth.bvh will hold
    camera = camera if camera is not None else place_camera(motion, jm, placement)
    points = keypoint_positions(motion, jm)
    xy, _ = project_points(points, camera)
    score = np.where(np.isfinite(xy[..., 0]), 1.0, np.nan)
    clean = Track2D(jm.layout, xy, score, motion.fps, camera.width, camera.height)
    config = NoiseConfig() if noise is None else noise
    noisy, truth = add_noise(clean, config, points_cam=camera.to_camera(points))
    return SyntheticCapture(
        motion=motion,
        camera=camera,
        joint_map=jm,
        clean=clean,
        noisy=noisy,
        noise=config,
        noise_truth=truth,
        marker_colors=marker_colors(jm.layout),
        points_world=points,
        name=name,
        proportions=proportions,
    )
