"""Limb depth-flip proposals: the other side of each limb's forward/backward ambiguity, tried frame by frame.

Seen by one camera, an upper arm or a thigh pointing toward the camera and the same bone pointing away by the same
angle project almost alike (exactly alike under weak perspective): the bone's direction ``u`` and its mirror
``u' = u - 2 (u . v) v`` about the plane perpendicular to the viewing ray ``v`` through the limb's root. Local
solvers started on one side stay there. For each limb (the joint the shoulder or hip keypoint sits on) this builds
the start with that bone turned onto its mirror direction (the rest of the limb carried along), solves every frame
from it, and chooses per frame between it and the current solution by a two-state Viterbi pass over time: the
per-frame costs (reprojection, priors and limits: the limits are what tell the two apart) plus a cost for every
switch, so that a limb changes side only for a run of frames that pays for it, not frame by frame.

Conventions: as `solver.objective` (unknowns ``x [frames, dim]`` with a zero root increment, root rotations
``[frames, 3, 3]``, world frame of the camera's extrinsics).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle

from .model import BodyModel, world_pose

LIMBS = (
    ("left_shoulder", "left_elbow"),
    ("right_shoulder", "right_elbow"),
    ("left_hip", "left_knee"),
    ("right_hip", "right_knee"),
)
SWITCH = 3.0  # cost of switching a limb between its two sides from one frame to the next, in medians of the cost


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations taking unit vectors ``a [n, 3]`` onto ``b [n, 3]``, as matrices ``[n, 3, 3]``."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    unit = np.where(s > 1e-9, axis / np.maximum(s, 1e-12), 0.0)
    return axis_angle_to_matrix(unit * angle)


def limb_flip_starts(
    model: BodyModel, x: np.ndarray, r_root: np.ndarray, camera_position: np.ndarray
) -> list[np.ndarray]:
    """One start per limb ``[frames, dim]`` (same root rotations ``r_root``): that limb's first bone mirrored in
    depth about the viewing ray through its root joint."""
    local, pos, rot = world_pose(model, x, r_root)
    kp = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    names = list(model.joint_map.as_dict())
    slot = {int(j): i for i, j in enumerate(model.free)}
    out = []
    for a, b in LIMBS:
        if a not in names or b not in names:
            continue
        j = int(model.kp_joint[names.index(a)])
        if j not in slot:
            continue
        pa, pb = kp[:, names.index(a)], kp[:, names.index(b)]
        u = pb - pa
        u /= np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
        v = pa - camera_position
        v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
        mirrored = u - 2.0 * np.sum(u * v, axis=-1, keepdims=True) * v
        q = _rotation_between(u, mirrored)  # world rotation turning the bone onto its mirror
        parent_rot = rot[:, model.parents[j]]
        # R_world_joint' = Q R_world_joint  =>  R_local' = P^T Q P R_local; delta' = log(R_ref^T R_local')
        new_local = np.einsum("fji,fjk,fkl,flm->fim", parent_rot, q, parent_rot, local[:, j])
        delta = matrix_to_axis_angle(np.einsum("ji,fjk->fik", model.reference[j], new_local))
        xs = x.copy()
        xs[:, 6 + 3 * slot[j] : 9 + 3 * slot[j]] = delta
        out.append(xs)
    return out


def choose_sides(cost_keep: np.ndarray, cost_flip: np.ndarray, switch: float) -> np.ndarray:
    """Viterbi over two states per frame (0: keep, 1: flip): the sequence minimising the summed per-frame costs
    ``[frames]`` plus ``switch`` per change of state; returns the flip mask ``[frames]``."""
    n = cost_keep.size
    costs = np.stack([cost_keep, cost_flip], axis=1)
    acc = costs[0].copy()
    back = np.zeros((n, 2), dtype=np.int64)
    for t in range(1, n):
        stay, change = acc, acc[::-1] + switch
        back[t] = np.where(stay <= change, [0, 1], [1, 0])
        acc = np.minimum(stay, change) + costs[t]
    state = np.zeros(n, dtype=np.int64)
    state[-1] = int(np.argmin(acc))
    for t in range(n - 1, 0, -1):
        state[t - 1] = back[t, state[t]]
    return state.astype(bool)


def apply_flips(
    model: BodyModel,
    x: np.ndarray,
    r_root: np.ndarray,
    best: np.ndarray,
    camera_position: np.ndarray,
    solve: Any,
    cost: Any,
    rounds: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, replace ``x`` by a solved limb-flip proposal where that lowers the cost ``best [frames]``.

    ``solve(x0, anchors) -> (x, R_world_root)`` solves every frame from ``x0``; ``cost(x, r) -> [frames]``.
    More rounds let two limbs flip in one frame. Returns ``(x, r_root, flipped [frames] bool)``.
    """
    x, r_root, best = x.copy(), r_root.copy(), best.copy()
    flipped = np.zeros(x.shape[0], dtype=bool)
    for _ in range(rounds):
        changed = False
        for start in limb_flip_starts(model, x, r_root, camera_position):
            xs, rs = solve(start, r_root)
            cs = cost(xs, rs)
            switch = SWITCH * float(np.median(best))
            take = choose_sides(best, np.where(np.isfinite(cs), cs, np.inf), switch)
            if take.any():
                x[take], r_root[take], best[take] = xs[take], rs[take], cs[take]
                flipped |= take
                changed = True
        if not changed:
            break
    return x, r_root, flipped
