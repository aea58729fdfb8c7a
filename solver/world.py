"""The output's world frame when the camera's pose is unknown: Y up and the floor at y = 0. Positions in skeleton
units.

The floor is one plane for the whole clip, fitted to the lowest point of every foot on every frame the fit held it
planted (`solver.contacts`; the ankle joint, the joints below it and their End Sites), robustly (points beyond
`PLANE_TRIM` times the median residual dropped, twice): its normal is the world's up (which fixes the camera's pitch
and roll) and its height the floor's, less the sole's thickness. Where the planted points do not span a plane (a
squat on the spot: their spread across the second direction under `MIN_SPREAD` of the stature; or a normal more
than `MAX_TILT_DEG` from the body's mean up) the up is the body's mean up direction (mid-hip to mid-shoulder; the
feet-to-hips direction was tried and was no better) turned to the nearest direction that the camera's x axis is
level with (`level_camera_up`: a camera without roll, as a tripod or a phone held upright films; a sideways lean of
the body then shows instead of tilting the world; the lean toward or away from the camera still does), and the floor
still the planted feet's median lowest point; with no planted foot at all, the lowest foot points' 10th percentile
over frames.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import Camera

from .model import BodyModel

PLANE_TRIM = 3.0
MIN_SPREAD = 0.08  # of the stature: the planted points' RMS spread across the plane's second direction
MAX_TILT_DEG = 25.0
SOLE = 0.012  # of the stature: the sole below the lowest foot point


def level_and_floor(
    model: BodyModel,
    pos: np.ndarray,
    rot: np.ndarray,
    local: np.ndarray,
    camera: Camera,
    planted: dict[str, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, Camera]:
    """Rotate the provisional world so that up is +Y and shift it so that the floor is at y = 0 (module
    docstring); ``planted``: per keypoint name, ``[frames]`` whether the fit held it planted."""
    d = model.joint_map.as_dict()
    names = list(model.skeleton.names)

    def joint(key: str) -> int:
        return names.index(d[key].joint)

    up_vec = (
        pos[:, joint("left_shoulder")]
        + pos[:, joint("right_shoulder")]
        - pos[:, joint("left_hip")]
        - pos[:, joint("right_hip")]
    )
    up = np.mean(up_vec / np.linalg.norm(up_vec, axis=1, keepdims=True), axis=0)
    up /= np.linalg.norm(up)
    sk = model.skeleton
    rest_pos, _ = bvh.forward_kinematics(sk.parents, model.reference, sk.offsets)
    rest_height = float(rest_pos[:, 1].max() - rest_pos[:, 1].min()) if model.rest_up[1] > 0.9 else 1.0
    feet = [joint(k) for k in ("left_ankle", "right_ankle")]
    foot_points = [_foot_points(sk, pos, rot, f) for f in feet]  # each [frames, points, 3]
    plane = _floor_plane(foot_points, planted or {}, up, rest_height)
    stand = _standing(planted or {}, pos.shape[0])
    up = plane[0] if plane is not None else level_camera_up(up, camera)
    target = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, target)
    s, c = np.linalg.norm(axis), float(up @ target)
    level = np.eye(3) if s < 1e-9 else np.asarray(axis_angle_to_matrix(axis / s * np.arctan2(s, c)))
    pos = pos @ level.T
    rot = np.einsum("ij,fkjl->fkil", level, rot)
    local = local.copy()
    local[:, model.root] = np.einsum("ij,fjl->fil", level, local[:, model.root])
    low_each = np.stack([np.min(p @ level.T[:, 1], axis=1) for p in foot_points], axis=1)  # [frames, 2]
    if stand.any():
        floor = float(np.median(low_each[stand])) - SOLE * rest_height
    else:
        floor = float(np.percentile(low_each.min(axis=1), 10)) - SOLE * rest_height
    shift = np.array([0.0, -floor, 0.0])
    pos = pos + shift
    new_R = camera.R_cam_world @ level.T
    new_t = camera.t_cam_world - new_R @ shift
    return pos, rot, local, replace(camera, R_cam_world=new_R, t_cam_world=new_t)


def level_camera_up(up: np.ndarray, camera: Camera) -> np.ndarray:
    """The unit direction nearest ``up [3]`` (world frame) that is perpendicular to ``camera``'s x axis (the
    world's up of a camera without roll); ``up`` itself where it nearly lies along that axis (a body lying across
    the image says nothing about the roll)."""
    x_axis = np.asarray(camera.R_cam_world, dtype=np.float64)[0]
    level = up - (up @ x_axis) * x_axis
    norm = float(np.linalg.norm(level))
    return up if norm < 0.5 * float(np.linalg.norm(up)) else level / norm


def _foot_points(sk: bvh.Skeleton, pos: np.ndarray, rot: np.ndarray, ankle: int) -> np.ndarray:
    """``[frames, points, 3]``: the ankle joint, the joints below it and their End Sites."""
    below = sorted(_descendants(sk, [ankle]))
    out = [pos[:, below]]
    sites = [s for s in sk.end_sites if s.parent in set(below)]
    if sites:
        out.append(bvh.transform_points(pos, rot, [s.parent for s in sites], np.stack([s.offset for s in sites])))
    return np.concatenate(out, axis=1)


def _standing(planted: dict[str, np.ndarray], frames: int) -> np.ndarray:
    """``[frames, 2]`` whether the left and right foot were held planted (any of its keypoints)."""
    cols = []
    for side in ("left", "right"):
        held = [np.asarray(v, dtype=bool) for k, v in planted.items() if k.startswith(f"{side}_")]
        cols.append(np.any(held, axis=0) if held else np.zeros(frames, dtype=bool))
    return np.stack(cols, axis=1)


def _floor_plane(
    foot_points: list[np.ndarray], planted: dict[str, np.ndarray], up: np.ndarray, stature: float
) -> tuple[np.ndarray, float] | None:
    """``(unit normal [3] toward ``up``, offset)`` of the plane through the planted feet's lowest points, or None
    when they do not span one (module docstring)."""
    stand = _standing(planted, foot_points[0].shape[0])
    if stand.sum() < 6:
        return None
    normal = up
    for _ in range(2):  # the lowest point along the current normal, then the plane through them
        pts = []
        for side, p in enumerate(foot_points):
            f = np.nonzero(stand[:, side])[0]
            h = p[f] @ normal
            pts.append(p[f, np.argmin(h, axis=1)])
        points = np.concatenate(pts)
        keep = np.ones(len(points), dtype=bool)
        for _ in range(2):
            centre = points[keep].mean(axis=0)
            _, s, vt = np.linalg.svd(points[keep] - centre, full_matrices=False)
            n = vt[2] if vt[2] @ up > 0 else -vt[2]
            r = np.abs((points - centre) @ n)
            keep = r <= PLANE_TRIM * max(float(np.median(r[keep])), 1e-3 * stature)
        spread = s[1] / np.sqrt(max(int(keep.sum()), 1))
        if spread < MIN_SPREAD * stature or np.degrees(np.arccos(np.clip(n @ up, -1.0, 1.0))) > MAX_TILT_DEG:
            return None
        normal = n
    return normal, float(centre @ normal)


def _descendants(skeleton: bvh.Skeleton, joints: list[int]) -> set[int]:
    out = set(joints)
    for j, p in enumerate(skeleton.parents):
        if p in out:
            out.add(j)
    return out
