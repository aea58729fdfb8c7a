"""`Motion`: a skeleton plus channel values per frame, as stored in a BVH file.

Conventions: ``values [frames, channels]`` are float64, angles in **degrees**, positions in the file's units, in
the column order of `Skeleton.channel_start`. ``frame_time`` is in seconds. World quantities follow
`bvh.kinematics` (the roots' parent frame is the world; nothing is assumed about units or up axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import BVHError
from .kinematics import forward_kinematics, transform_points
from .rotations import (
    ORDERS,
    axis_rotation,
    euler_to_matrix,
    matrix_to_euler_continuous,
    quaternion_to_matrix,
)
from .skeleton import Skeleton


def local_rotations_from_values(skeleton: Skeleton, values_deg: Any) -> Any:
    """Per-joint local rotations ``[frames, joints, 3, 3]`` from channel values ``[frames, channels]`` (degrees).

    numpy or jax. Joints without rotation channels get the identity.
    """
    xp = _xp_of(values_deg)
    frames = values_deg.shape[0]
    eye = xp.broadcast_to(xp.eye(3, dtype=values_deg.dtype), (frames, 3, 3))
    per_joint: list[Any] = [eye] * skeleton.num_joints
    groups: dict[str, list[int]] = {}
    for j in range(skeleton.num_joints):
        groups.setdefault(skeleton.rotation_order(j), []).append(j)
    for order, joints in groups.items():
        if not order:
            continue
        cols = [c for j in joints for c in skeleton.rotation_columns[j]]
        angles = xp.deg2rad(values_deg[:, cols]).reshape(frames, len(joints), len(order))
        if order in ORDERS:
            mats = euler_to_matrix(angles, order)
        else:  # one or two rotation channels: the product in listed order
            mats = xp.broadcast_to(xp.eye(3, dtype=values_deg.dtype), (frames, len(joints), 3, 3))
            for i, axis in enumerate(order):
                mats = xp.matmul(mats, axis_rotation("XYZ".index(axis), angles[..., i]))
        for n, j in enumerate(joints):
            per_joint[j] = mats[:, n]
    return xp.stack(per_joint, axis=1)


def local_translations_from_values(skeleton: Skeleton, values: Any) -> Any:
    """Per-joint local translations ``[frames, joints, 3]``: OFFSET, with position channels replacing it."""
    xp = _xp_of(values)
    cols = skeleton.position_columns
    frames = values.shape[0]
    out = xp.broadcast_to(xp.asarray(skeleton.offsets, dtype=values.dtype), (frames, skeleton.num_joints, 3))
    if not np.any(cols >= 0):
        return out
    has = xp.asarray(cols >= 0)
    gathered = values[:, np.where(cols >= 0, cols, 0)]
    return xp.where(has[None], gathered, out)


def _xp_of(x: Any) -> Any:
    from ._xp import namespace

    return namespace(x)


REST_SPREAD_MIN = 0.2  # the root must lie at least this share of the figure's extent from either end
# a branch of the pelvis other than the largest (the upper body) must point away from it by more than 60 degrees
BRANCH_COS_MAX = 0.5


def rest_pose_spreads(skeleton: Skeleton) -> bool:
    """Whether the rest pose (all rotations zero) looks like a figure posed about its root.

    A standing or T-posed character has limbs on both sides of its root along its longest extent (feet below,
    head above); a skeleton whose OFFSETs all point one way (some exporters, e.g. Rokoko, keep the whole pose in
    the rotations) has its pelvis at one end. True when, along the axis of largest extent of the positions of the
    pelvis (the first joint with three or more children) and its descendants, the pelvis lies at least
    `REST_SPREAD_MIN` of that extent from both ends, and every branch of the pelvis of two joints or more points
    away from the largest one (the upper body; the angle between their mean directions from the pelvis above 60
    degrees, `BRANCH_COS_MAX`): a Bandai Namco skeleton's OFFSETs run along each bone's own x axis, which spreads
    its joints about the pelvis but lays the left leg along the spine.
    """
    pos = skeleton.rest_positions()
    children = skeleton.children
    # the body's centre: the first joint where three or more chains branch (the pelvis), else the first root; a
    # floor-level root above it (joint_Root -> Hips) is left out
    centre = next((j for j in range(skeleton.num_joints) if len(children[j]) >= 3), skeleton.roots[0])
    body = [j for j in range(skeleton.num_joints) if _descends(skeleton.parents, j, centre)]
    if len(body) < 3:
        return True
    pts = pos[body]
    axis = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)[2][0]
    along = pts @ axis
    lo, hi = float(along.min()), float(along.max())
    if hi - lo < 1e-9:
        return True
    r = (float(pos[centre] @ axis) - lo) / (hi - lo)
    if not REST_SPREAD_MIN <= r <= 1.0 - REST_SPREAD_MIN:
        return False
    branches = [[j for j in body if _descends(skeleton.parents, j, c)] for c in children[centre]]
    branches = sorted((b for b in branches if len(b) >= 2), key=len, reverse=True)
    heads = [pos[b].mean(axis=0) - pos[centre] for b in branches]
    norms = [float(np.linalg.norm(h)) for h in heads]
    if len(branches) < 2 or norms[0] < 1e-9:
        return True
    upper = heads[0] / norms[0]
    return all(n < 1e-9 or float(h @ upper) < BRANCH_COS_MAX * n for h, n in zip(heads[1:], norms[1:], strict=True))


def _descends(parents: tuple[int, ...], joint: int, ancestor: int) -> bool:
    while joint >= 0:
        if joint == ancestor:
            return True
        joint = parents[joint]
    return False


def reference_rotations(motion: Motion) -> np.ndarray:
    """Local rotations ``[joints, 3, 3]`` of the pose that stands for "neutral" on ``motion``'s skeleton.

    The rest pose (identity everywhere) when it is posed about its root (`rest_pose_spreads`), or when the motion
    has no frames; otherwise the first frame's local rotations with the roots' rotations reset to identity (so it
    describes the body's shape, not where it faces). Solvers and joint-map rules read body directions (up, left,
    forward, how knees bend) off this pose.
    """
    sk = motion.skeleton
    eye = np.broadcast_to(np.eye(3), (sk.num_joints, 3, 3)).copy()
    if motion.num_frames == 0 or rest_pose_spreads(sk):
        return eye
    local = np.array(local_rotations_from_values(sk, motion.values[:1])[0])
    local[list(sk.roots)] = np.eye(3)
    return local


@dataclass(frozen=True, eq=False)
class Motion:
    """A BVH animation.

    Attributes:
        skeleton: the hierarchy.
        frame_time: seconds per frame (the file's ``Frame Time``, kept exactly).
        values: channel values ``[frames, channels]``, float64, degrees and file units. Stored read-only: a
            read-only float64 array is kept as given, anything else is copied.
    """

    skeleton: Skeleton
    frame_time: float
    values: np.ndarray

    def __post_init__(self) -> None:
        given = self.values
        if isinstance(given, np.ndarray) and given.dtype == np.float64 and not given.flags.writeable:
            values = given  # already read-only float64 (as the parser hands it over): no copy
        else:
            values = np.array(given, dtype=np.float64)
        if values.ndim == 1 and values.size == 0:
            values = values.reshape(0, self.skeleton.num_channels)
        if values.ndim != 2 or values.shape[1] != self.skeleton.num_channels:
            raise BVHError(
                f"values have shape {values.shape}; expected [frames, {self.skeleton.num_channels}] for this skeleton"
            )
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise BVHError(f"Frame Time must be a positive number of seconds, got {self.frame_time!r}")
        values.flags.writeable = False
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "frame_time", float(self.frame_time))

    @property
    def num_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(self.num_frames - 1, 0) * self.frame_time

    def joint_values(self, joint: int | str) -> np.ndarray:
        """The channel values of one joint ``[frames, its channels]``, in the file's channel order."""
        j = self.skeleton.index(joint) if isinstance(joint, str) else joint
        start = self.skeleton.channel_start[j]
        return self.values[:, start : start + len(self.skeleton.channels[j])]

    def local_rotations(self) -> np.ndarray:
        """``R_parent_joint`` per frame ``[frames, joints, 3, 3]``."""
        return local_rotations_from_values(self.skeleton, self.values)

    def local_translations(self) -> np.ndarray:
        """``t_parent_joint`` per frame ``[frames, joints, 3]`` (OFFSET, replaced by position channels)."""
        return local_translations_from_values(self.skeleton, self.values)

    def world_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """World ``(positions [frames, joints, 3], rotations [frames, joints, 3, 3])``."""
        return forward_kinematics(self.skeleton.parents, self.local_rotations(), self.local_translations())

    def world_positions(self) -> np.ndarray:
        """World joint positions ``[frames, joints, 3]`` in file units."""
        return self.world_transforms()[0]

    def world_rotations(self) -> np.ndarray:
        """World joint rotations ``[frames, joints, 3, 3]``."""
        return self.world_transforms()[1]

    def end_site_positions(self) -> np.ndarray:
        """World End Site positions ``[frames, end_sites, 3]``."""
        sites = self.skeleton.end_sites
        positions, rotations = self.world_transforms()
        if not sites:
            return np.zeros((self.num_frames, 0, 3))
        local = np.stack([s.offset for s in sites])
        return transform_points(positions, rotations, [s.parent for s in sites], local)

    def slice(self, start: int = 0, stop: int | None = None, step: int = 1) -> Motion:
        """Frames ``start:stop:step`` (frame time multiplied by ``step``)."""
        return Motion(self.skeleton, self.frame_time * step, self.values[start:stop:step])

    @classmethod
    def from_rotations(
        cls,
        skeleton: Skeleton,
        root_positions: np.ndarray,
        rotations: np.ndarray,
        frame_time: float,
        *,
        translations: np.ndarray | None = None,
    ) -> Motion:
        """Channel values from per-frame joint rotations, in each joint's own channel order.

        Args:
            skeleton: the target hierarchy (kept unchanged).
            root_positions: ``[frames, 3]`` for the first root, or ``[frames, roots, 3]`` for every root, file
                units; written to the roots' position channels (ignored for a root without them).
            rotations: local rotations ``R_parent_joint`` as matrices ``[frames, joints, 3, 3]`` or quaternions
                ``[frames, joints, 4]`` ``(w, x, y, z)``.
            frame_time: seconds per frame.
            translations: optional ``[frames, joints, 3]`` local translations for non-root position channels
                (default: each joint's OFFSET, which is what such channels hold in real files).

        Euler angles are chosen frame by frame nearest to the previous frame's (see
        `bvh.rotations.matrix_to_euler_continuous`), so curves have no 360-degree jumps.
        """
        rot = np.asarray(rotations, dtype=np.float64)
        if rot.ndim == 3 and rot.shape[-1] == 4:
            rot = quaternion_to_matrix(rot)
        j = skeleton.num_joints
        if rot.ndim != 4 or rot.shape[1:] != (j, 3, 3):
            raise BVHError(f"rotations have shape {rot.shape}; expected [frames, {j}, 3, 3] or [frames, {j}, 4]")
        frames = rot.shape[0]
        values = np.zeros((frames, skeleton.num_channels))
        groups: dict[str, list[int]] = {}
        for joint in range(j):
            order = skeleton.rotation_order(joint)
            if order:
                if order not in ORDERS:
                    raise BVHError(
                        f"joint {skeleton.names[joint]!r} has rotation channels {order!r}; from_rotations needs "
                        f"three distinct axes ({', '.join(ORDERS)})"
                    )
                groups.setdefault(order, []).append(joint)
        for order, joints in groups.items():
            angles = np.rad2deg(matrix_to_euler_continuous(rot[:, joints], order))
            cols = [list(skeleton.rotation_columns[k]) for k in joints]
            values[:, np.asarray(cols)] = angles
        trans = np.broadcast_to(skeleton.offsets, (frames, j, 3)).copy()
        if translations is not None:
            trans[:] = np.asarray(translations, dtype=np.float64)
        roots = skeleton.roots
        rp = np.asarray(root_positions, dtype=np.float64)
        if rp.ndim == 2:
            rp = rp[:, None, :]
        if rp.shape[0] != frames or rp.shape[2] != 3 or rp.shape[1] not in (1, len(roots)):
            raise BVHError(f"root_positions have shape {np.shape(root_positions)}; expected [{frames}, 3]")
        for n, root in enumerate(roots[: rp.shape[1]]):
            trans[:, root] = rp[:, n]
        cols = skeleton.position_columns
        for joint, axis in zip(*np.nonzero(cols >= 0), strict=True):
            values[:, cols[joint, axis]] = trans[:, joint, axis]
        return cls(skeleton, frame_time, values)
