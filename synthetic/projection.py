"""Projection of a motion's keypoints through a camera, and the subject's own frame (up, forward, left).

Conventions: world points in the motion's file units and axes; the up axis is `bvh.guess_units`'s (``"+Y"``,
``"+Z"``, ...). A keypoint's world position is its joint's world position plus the joint-map offset rotated by the
joint's world rotation (`bvh.transform_points`). Pixels and camera frame follow `capture.Camera` (OpenCV). A
keypoint the joint map does not cover, or one behind the camera (depth <= 0), is missing (NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bvh
from capture import Camera, JointMap, Track2D

from .errors import SyntheticError


def keypoint_positions(motion: bvh.Motion, joint_map: JointMap) -> np.ndarray:
    """World positions of the layout's keypoints ``[frames, keypoints, 3]`` (file units), NaN where unmapped."""
    kp, joints, offsets = joint_map.resolve(motion.skeleton.names)
    positions, rotations = motion.world_transforms()
    out = np.full((motion.num_frames, joint_map.layout.num_keypoints, 3), np.nan)
    out[:, kp] = bvh.transform_points(positions, rotations, joints, offsets)
    return out


def project_points(points_world: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``[..., 2]`` and depths ``[...]`` (camera z, world units) of world points ``[..., 3]``.

    Points behind the camera (depth <= 0) get NaN pixels.
    """
    depth = camera.to_camera(points_world)[..., 2]
    xy = camera.project(points_world)
    xy[~(depth > 0)] = np.nan
    return xy, depth


def project_motion(motion: bvh.Motion, camera: Camera, joint_map: JointMap) -> Track2D:
    """The clean keypoint track of ``motion`` seen by ``camera``: ``xy [frames, keypoints, 2]``, score 1.

    Distortion is applied when the camera has it. Unmapped keypoints and keypoints behind the camera are missing.
    """
    xy, _ = project_points(keypoint_positions(motion, joint_map), camera)
    score = np.where(np.isfinite(xy[..., 0]), 1.0, np.nan)
    return Track2D(joint_map.layout, xy, score, motion.fps, camera.width, camera.height)


_AXIS_VECTORS = {
    "+X": (1.0, 0.0, 0.0),
    "-X": (-1.0, 0.0, 0.0),
    "+Y": (0.0, 1.0, 0.0),
    "-Y": (0.0, -1.0, 0.0),
    "+Z": (0.0, 0.0, 1.0),
    "-Z": (0.0, 0.0, -1.0),
}


SOLE = 0.012  # height of the toe joints above the floor, as a fraction of stature (Winter; the default skeleton)


@dataclass(frozen=True)
class SubjectFrame:
    """Where the subject is and which way it faces, in world (file) units.

    Attributes:
        up: unit up vector ``[3]`` (the file's up axis).
        forward: unit horizontal vector ``[3]`` the subject faces in the first frame.
        left: unit horizontal vector ``[3]`` to the subject's left (``left = up x forward``).
        floor: height of the floor along ``up``: the lowest joint, End Site or keypoint over the motion, less
            `SOLE` of the stature (the toe joints' height above the sole).
        stature: the figure's height in the first frame along ``up``.
        centre: centre of the bounding box of every keypoint over the motion ``[3]``.
        metres_per_unit: from `bvh.guess_units` (NaN when the unit is unknown).
    """

    up: np.ndarray
    forward: np.ndarray
    left: np.ndarray
    floor: float
    stature: float
    centre: np.ndarray
    metres_per_unit: float


def subject_frame(motion: bvh.Motion, joint_map: JointMap, points: np.ndarray | None = None) -> SubjectFrame:
    """The subject's frame from its first frame (facing) and all frames (floor, centre).

    ``points``: keypoint world positions ``[frames, keypoints, 3]`` when already computed.
    """
    guess = bvh.guess_units(motion)
    up = np.asarray(_AXIS_VECTORS[guess.up_axis])
    pts = keypoint_positions(motion, joint_map) if points is None else points
    layout = joint_map.layout
    first = pts[0]
    left = np.zeros(3)
    for a, b in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")):
        if a in layout.keypoints and b in layout.keypoints:
            d = first[layout.index(a)] - first[layout.index(b)]
            if np.all(np.isfinite(d)):
                left += d
    left -= up * float(left @ up)
    if np.linalg.norm(left) < 1e-12:
        raise SyntheticError("cannot tell which way the subject faces: its hips and shoulders are not mapped")
    left /= np.linalg.norm(left)
    forward = np.cross(left, up)
    joints_world = np.concatenate([motion.world_positions(), motion.end_site_positions()], axis=1)
    every = np.concatenate([pts.reshape(-1, 3), joints_world.reshape(-1, 3)])
    every = every[np.all(np.isfinite(every), axis=1)]
    heights = every @ up
    lo, hi = every.min(axis=0), every.max(axis=0)
    return SubjectFrame(
        up=up,
        forward=forward,
        left=left,
        floor=float(heights.min()) - SOLE * float(guess.height),
        stature=float(guess.height),
        centre=0.5 * (lo + hi),
        metres_per_unit=float(guess.metres_per_unit),
    )
