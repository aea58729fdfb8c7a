"""The keyframes: about every `KEY_STEP`-th usable frame solved from eight facings, the best kept.

Each keyframe starts from `STARTS` facings (`facing_starts`: the root's depth from the torso's size in the image,
the body turned to each of eight directions about the vertical, the model's neutral pose with its limbs swung onto
the learned prior's directions, `solver.prior_start`) solved together in one batched solve (`best_of_starts`:
`KEY_BATCH` keyframes of eight starts = one `solver.solve.REFINE_BATCH`); the cheapest solution of each keyframe is
kept. Where the focal length was estimated, the keyframes its search sampled
are solved once more at the estimate from their best facing there (`resolve_facings`). The tracking starts from
the keyframes (`solver.tracking`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import Camera

from .batches import f32, solve_frames
from .model import BodyModel
from .objective_inputs import Observed, camera_arrays, tile_camera
from .prior_start import limbs_from_prior
from .problem import Problem

KEY_STEP = 6  # about every KEY_STEP-th usable frame is a keyframe (`keyframes`)
KEY_BATCH = 16  # = focal.SAMPLES; KEY_BATCH * solve.STARTS = solve.REFINE_BATCH: the multi-start is one batched solve


def keyframes(usable: np.ndarray) -> np.ndarray:
    """Keyframes among the ``usable`` frame indices (sorted), spread evenly with the first and the last: about one
    every `KEY_STEP` frames, their count rounded to the nearest multiple of `KEY_BATCH` (the multi-start solves them
    in batches of that many: a 100-frame clip's 18 keyframes cost two batches, 16 cost one)."""
    wanted = -(-usable.size // KEY_STEP) + 1
    n = min(KEY_BATCH * max(1, int(wanted / KEY_BATCH + 0.5)), usable.size)
    return np.unique(usable[np.linspace(0, usable.size - 1, n).round().astype(int)])


def facing_starts(model: BodyModel, torso_xy: np.ndarray, camera: Camera, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Starting vectors ``[STARTS, dim]`` and root rotations ``[STARTS, 3, 3]`` for one frame from its four torso
    keypoints ``torso_xy [4, 2]`` (shoulders, hips; pixels)."""
    from .solve import STARTS

    ls, rs, lh, rh = torso_xy
    shoulder_c, hip_c = 0.5 * (ls + rs), 0.5 * (lh + rh)
    torso_px = float(np.linalg.norm(shoulder_c - hip_c))
    f = 0.5 * (camera.fx + camera.fy)
    depth = f * model.torso_length / max(torso_px, 1.0)
    ray = np.array([(hip_c[0] - camera.cx) / camera.fx, (hip_c[1] - camera.cy) / camera.fy, 1.0])
    hip_world = camera.R_cam_world.T @ (ray * depth - camera.t_cam_world)
    up = np.array([0.0, 1.0, 0.0])
    to_cam = camera.position - hip_world
    to_cam = to_cam - up * (to_cam @ up)
    to_cam /= max(np.linalg.norm(to_cam), 1e-9)
    side = np.cross(up, to_cam)
    rest = np.stack([model.rest_left, model.rest_up, model.rest_forward], axis=1)
    pos, rot = bvh.forward_kinematics(model.parents, model.reference, model.offsets)
    kp_rest = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    names = list(model.joint_map.as_dict())
    hip_rest = 0.5 * (kp_rest[names.index("left_hip")] + kp_rest[names.index("right_hip")]) - pos[model.root]
    x0s, anchors = np.zeros((STARTS, dim)), np.zeros((STARTS, 3, 3))
    for s in range(STARTS):
        yaw = 2 * np.pi * s / STARTS
        fwd = np.cos(yaw) * to_cam + np.sin(yaw) * side
        r_root = np.stack([np.cross(up, fwd), up, fwd], axis=1) @ rest.T
        anchors[s] = r_root
        x0s[s, :3] = hip_world - r_root @ hip_rest
        x0s[s, 6:] = model.prior_mean.reshape(-1)  # the neutral pose: arms lowered, knees and elbows slightly bent
    return x0s, anchors


def best_of_starts(
    solves: Any, model: BodyModel, camera: Camera, obs: Observed, torso_xy: np.ndarray, dim: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each frame solved from the eight facings of `facing_starts` (`Solves.independent` with the damped start of
    `FitConfig.start_damping`), the lowest-cost solution kept: ``(x [frames, dim], R_world_root [frames, 3, 3])``
    with the root increment folded into the rotation. ``obs`` and ``torso_xy [frames, 4, 2]``: the frames'."""
    import jax.numpy as jnp

    from .solve import STARTS

    cams = tile_camera(camera_arrays(camera), KEY_BATCH * STARTS)
    damping = jnp.asarray(solves.obj.config.start_damping, jnp.float32)
    pull = jnp.zeros(dim, jnp.float32)
    starts = [facing_starts(model, t, camera, dim) for t in torso_xy]
    if starts:  # the limbs on the prior's directions (`solver.prior_start`), every keyframe's starts at once
        x0 = limbs_from_prior(model, solves.obj.bone_names, np.concatenate([x for x, _ in starts]),
                              np.concatenate([r for _, r in starts]), np.repeat(np.asarray(obs.dirs), STARTS, 0),
                              np.repeat(np.asarray(obs.dir_w), STARTS, 0))  # fmt: skip
        starts = [(x0[i * STARTS : (i + 1) * STARTS], r) for i, (_, r) in enumerate(starts)]
    n = len(starts)
    x_best, r_best = np.zeros((n, dim)), np.zeros((n, 3, 3))
    for s0 in range(0, n, KEY_BATCH):
        idx = np.arange(s0, min(s0 + KEY_BATCH, n))
        sel = np.concatenate([idx, np.full(KEY_BATCH - idx.size, idx[-1])])
        xs, costs, _ = solves.independent(
            jnp.asarray(np.concatenate([starts[i][0] for i in sel]), jnp.float32),
            jnp.asarray(np.concatenate([starts[i][1] for i in sel]), jnp.float32),
            f32(obs[np.repeat(sel, STARTS)]),
            pull,
            cams,
            damping,
        )
        xs = np.asarray(xs, dtype=np.float64).reshape(KEY_BATCH, STARTS, dim)
        costs = np.asarray(costs).reshape(KEY_BATCH, STARTS)
        for k, i in enumerate(idx):
            b = int(np.argmin(costs[k]))
            x_best[i] = xs[k, b]
            r_best[i] = np.asarray(axis_angle_to_matrix(xs[k, b, 3:6])) @ starts[i][1][b]
            x_best[i, 3:6] = 0.0
    return x_best, r_best


def resolve_facings(solves: Any, focal: Any, camera: Camera, obs: Observed, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The focal search's sample frames solved again at the estimated focal length, each from its best facing at
    the middle field of view moved along its viewing ray to keep its image size (`solver.focal`; the camera at the
    origin): one damped solve per frame (`FitConfig.start_damping`) instead of eight. ``obs``: every frame's.
    Returns ``(x [samples, dim], R_world_root [samples, 3, 3])`` with the root increment folded in."""
    import jax.numpy as jnp

    frames = focal.frames
    x0 = focal.x.copy()
    x0[:, :3] *= camera.fx / focal.middle_fx
    damping = jnp.asarray(solves.obj.config.start_damping, jnp.float32)
    pull = jnp.zeros(dim, jnp.float32)
    cams = tile_camera(camera_arrays(camera), frames.size)
    x, r, _ = solve_frames(
        lambda a, b, c: solves.independent(a, b, c, pull, cams, damping), x0, focal.r, obs[frames], frames.size
    )
    return x, r


def solve_keyframes(
    problem: Problem, keys: np.ndarray, torso_xy: np.ndarray, focal: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every keyframe ``keys`` solved (see the module docstring): ``(x [keys, dim], R_world_root [keys, 3, 3])``;
    ``torso_xy [frames, 4, 2]`` every frame's torso keypoints; ``focal``: the focal search's result when it ran
    (`solver.focal.FocalEstimate`), whose sampled keyframes are solved once from their facing."""
    dim = problem.dim
    x_keys, r_keys = np.zeros((keys.size, dim)), np.zeros((keys.size, 3, 3))
    todo = np.ones(keys.size, dtype=bool)
    if focal is not None:
        at = np.searchsorted(keys, focal.frames)
        x_keys[at], r_keys[at] = resolve_facings(problem.solves, focal, problem.camera, problem.obs, dim)
        todo[at] = False
    if np.any(todo):
        rest = keys[todo]
        x_keys[todo], r_keys[todo] = best_of_starts(
            problem.solves, problem.model, problem.camera, problem.obs[rest], torso_xy[rest], dim
        )
    return x_keys, r_keys
