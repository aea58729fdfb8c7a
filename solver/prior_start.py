"""Starting poses from the learned prior: the limbs swung onto the prior's bone directions.

`limbs_from_prior` takes starting unknowns (a root pose and a body pose, e.g. the neutral one) and, per frame and
limb bone the prior speaks for (upper arm, forearm, thigh, shank; proximal first), turns the joint that carries
the bone by the shortest rotation that takes the bone's current world direction onto the prior's
(`solver.prior_term`); bones whose prior weight is 0 keep their start. The per-frame solves then start inside the
prior's basin, so a limb whose depth side the image cannot tell starts on the side the prior says (the objective
still decides). Rotations as in `solver.model`: axis-angle, radians, relative to the reference pose.
"""

from __future__ import annotations

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle

from .model import BodyModel, world_pose

LIMB_BONES = tuple(
    f"{s}_{a}_{b}" for a, b in (("shoulder", "elbow"), ("hip", "knee"), ("elbow", "wrist"), ("knee", "ankle"))
    for s in ("left", "right")
)  # fmt: skip


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[frames, 3, 3]``: the shortest rotations taking unit vectors ``a`` onto ``b`` (``[frames, 3]``)."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    angle = np.arctan2(s, c)
    unit = axis / np.maximum(s, 1e-12)[:, None]
    return np.asarray(axis_angle_to_matrix(unit * angle[:, None]))


def limbs_from_prior(
    model: BodyModel,
    bone_names: tuple[str, ...],
    x: np.ndarray,
    r_root: np.ndarray,
    dirs: np.ndarray,
    dir_w: np.ndarray,
) -> np.ndarray:
    """``x [frames, dim]`` (root position, root increment, free joints' axis-angles; the increment must be 0) with
    the limb bones swung onto the prior's directions ``dirs [frames, bones, 3]`` (world frame, unit) where
    ``dir_w [frames, bones] > 0``; ``r_root [frames, 3, 3]``: the root's world rotation; ``bone_names``: the
    objective's prior bones (`Objective.bone_names`). Returns a new array."""
    out = np.array(x, dtype=np.float64, copy=True)
    names = list(model.joint_map.as_dict())
    slot = {int(j): n for n, j in enumerate(model.free)}
    for bone in LIMB_BONES:
        if bone not in bone_names:
            continue
        b = bone_names.index(bone)
        side, a_name, b_name = bone.split("_")
        ka, kb = names.index(f"{side}_{a_name}"), names.index(f"{side}_{b_name}")
        joint = int(model.kp_joint[ka])
        use = (dir_w[:, b] > 0) & np.all(np.isfinite(dirs[:, b]), axis=-1)
        if joint not in slot or not use.any():
            continue
        _, pos, rot = world_pose(model, out, r_root)
        kp = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
        cur = kp[:, kb] - kp[:, ka]
        cur = cur / np.maximum(np.linalg.norm(cur, axis=-1, keepdims=True), 1e-12)
        turn = _swing(cur, dirs[:, b])
        parent = model.parents[joint]
        world_new = turn @ rot[:, joint]
        local_new = np.swapaxes(rot[:, parent], -1, -2) @ world_new
        delta = matrix_to_axis_angle(np.swapaxes(model.reference[joint], -1, -2) @ local_new)
        cols = slice(6 + 3 * slot[joint], 9 + 3 * slot[joint])
        out[use, cols] = np.asarray(delta)[use]
    return out
