"""The output's world frame when the camera's pose is unknown: Y up (the body's mean up direction) and the floor at
y = 0 (the lowest foot points, less the sole's thickness). Positions in skeleton units."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import Camera

from .model import BodyModel


def level_and_floor(
    model: BodyModel, pos: np.ndarray, rot: np.ndarray, local: np.ndarray, camera: Camera
) -> tuple[np.ndarray, np.ndarray, np.ndarray, Camera]:
    """Rotate the provisional world so the body's mean up is +Y and shift so the lowest foot points are at y=0."""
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
    target = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, target)
    s, c = np.linalg.norm(axis), float(up @ target)
    level = np.eye(3) if s < 1e-9 else np.asarray(axis_angle_to_matrix(axis / s * np.arctan2(s, c)))
    pos = pos @ level.T
    rot = np.einsum("ij,fkjl->fkil", level, rot)
    local = local.copy()
    local[:, model.root] = np.einsum("ij,fjl->fil", level, local[:, model.root])
    feet = [joint(k) for k in ("left_ankle", "right_ankle")]
    sk = model.skeleton
    sites = [s for s in sk.end_sites if s.parent in _descendants(sk, feet)]
    points = [pos[:, feet, 1]]
    if sites:
        site_world = bvh.transform_points(pos, rot, [s.parent for s in sites], np.stack([s.offset for s in sites]))
        points.append(site_world[..., 1])
    low = np.min(np.concatenate(points, axis=1), axis=1)
    rest_pos, _ = bvh.forward_kinematics(sk.parents, model.reference, sk.offsets)
    rest_height = float(rest_pos[:, 1].max() - rest_pos[:, 1].min()) if model.rest_up[1] > 0.9 else 1.0
    sole = 0.012 * rest_height
    floor = float(np.percentile(low, 10)) - sole
    shift = np.array([0.0, -floor, 0.0])
    pos = pos + shift
    new_R = camera.R_cam_world @ level.T
    new_t = camera.t_cam_world - new_R @ shift
    return pos, rot, local, replace(camera, R_cam_world=new_R, t_cam_world=new_t)


def _descendants(skeleton: bvh.Skeleton, joints: list[int]) -> set[int]:
    out = set(joints)
    for j, p in enumerate(skeleton.parents):
        if p in out:
            out.add(j)
    return out
