"""`fit`: a 2D keypoint track -> a BVH motion on a given skeleton.

Stages: clean the track (weights, outliers, left/right swaps) and low-pass it, measuring its noise level on the way
(it sets the weight of the reprojection term); choose the camera (given; from a field of view or focal length; or
the focal length estimated over the sequence); solve keyframes from several starts (root depth from the torso's size
in the image, facing tried in eight directions, the neutral pose of the prior) and keep the best (the keyframes the
focal search sampled: once, from the facing it found there); solve every frame independently from the interpolated
keyframes; track frame to frame from the first keyframe and, backward, from the last one (warm start from a
constant-velocity prediction: the momentum carries each limb through the moments where its forward/backward depth
ambiguity is undecided, and the limits forbid the mirrored knee or elbow; the two passes side by side, one per CPU
device, `solver.devices`), keeping per frame the best of the three; solve the whole sequence at once with an
acceleration penalty (`solver.sequence`), then again with each unknown's weight adapted to its motion and the feet
held where they stand still in the image (`solver.contacts`); put the result in a Y-up world with the floor at
y = 0 (from the camera's extrinsics when given, else from the body's mean up direction and the lowest foot points);
write channels in each joint's own Euler order.

World output: Y up, skeleton units; with a camera that has extrinsics, that camera's world frame.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import Camera, JointMap, Track2D

from . import devices
from .config import FitConfig
from .diagnostics import FitDiagnostics
from .errors import SolverError
from .model import BodyModel, build_model, world_pose
from .preprocess import clean_for_fit
from .smoothing import interpolate_rotations, smooth_rotations
from .world import level_and_floor

Progress = Callable[[int], None]
KEY_STEP = 6  # keyframes for the multi-start facing search: about every KEY_STEP-th usable frame (`_keyframes`)
REFERENCE_NOISE_PX = 2.0  # keypoint noise (px per axis) FitConfig.accel_scale is set for
# the range of the acceleration penalty's noise gain (`FitConfig.accel_noise_weighting`): down to a 256th on clean
# tracks (an acceleration scale 16 times as large), up to 9 times at 4.2 px and more
ACCEL_GAIN_RANGE = (1.0 / 256.0, 9.0)
KEY_BATCH = 16  # = focal.SAMPLES; KEY_BATCH * solve.STARTS = solve.REFINE_BATCH: the multi-start is one batched solve
# Provisional world when the camera's pose is unknown: x right, y up, z toward the viewer.
_PROVISIONAL_R = np.diag([1.0, -1.0, -1.0])
# One fit at a time per process: two threads running the compiled solves at once were seen to hang on CPU (both
# waiting inside XLA, on this 2-core machine; most likely jaxlib's batched Cholesky, which deadlocked two devices the
# same way, see `solver.devices`), and a fit keeps both cores busy anyway; concurrent callers wait for each other.
_FIT_LOCK = threading.RLock()


@dataclass(frozen=True)
class FitResult:
    """The fitted motion (on exactly the given skeleton), the camera used or estimated, and diagnostics."""

    motion: bvh.Motion
    camera: Camera
    diagnostics: FitDiagnostics
    joint_map: JointMap


def _stature(skeleton: bvh.Skeleton, reference: np.ndarray | None = None) -> tuple[float, float]:
    """(height in skeleton units, metres per unit) of the reference pose (local rotations ``[joints, 3, 3]``;
    None: the rest pose)."""
    if reference is None:
        pose = bvh.Motion(skeleton, 1.0, np.zeros((1, skeleton.num_channels)))
    else:
        roots = skeleton.offsets[list(skeleton.roots)][None]
        pose = bvh.Motion.from_rotations(skeleton, roots, reference[None], 1.0)
    guess = bvh.guess_units(pose)
    return guess.height, guess.metres_per_unit


def _prepare_skeleton(skeleton: bvh.Skeleton, config: FitConfig, reference: np.ndarray | None = None) -> bvh.Skeleton:
    if config.height is None:
        return skeleton
    height_units, metres = _stature(skeleton, reference)
    if not np.isfinite(metres):
        raise SolverError("cannot scale to --height: the skeleton's unit is unknown (not m, cm, mm, dm or inches)")
    return skeleton.scaled((config.height / metres) / height_units)


def _target(
    skeleton: bvh.Skeleton | bvh.Motion, layout: Any, joint_map: JointMap | None, config: FitConfig
) -> tuple[bvh.Skeleton, BodyModel]:
    """The skeleton the fit writes (scaled to ``config.height``) and its `BodyModel` for the keypoint ``layout``
    (a skeleton file's motion gives the reference pose, `bvh.reference_rotations`)."""
    reference = None
    if isinstance(skeleton, bvh.Motion):
        reference = bvh.reference_rotations(skeleton)
        skeleton = skeleton.skeleton
    target_skeleton = _prepare_skeleton(skeleton, config, reference)
    return target_skeleton, build_model(target_skeleton, layout, joint_map, config.max_flexion_deg, reference)


def _solves(model: BodyModel, config: FitConfig, layout_name: str) -> tuple[Any, Any]:
    """The `Objective` and the compiled solves (`solver.solve.Solves`, shared within the process) of a model."""
    from .objective import Objective
    from .solve import solves_for_model

    obj = Objective(model, config)
    return obj, solves_for_model(obj, layout_name)


def _torso_indices(track: Track2D) -> list[int]:
    return [track.layout.index(k) for k in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]


def _starts(model: BodyModel, xy: np.ndarray, camera: Camera, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Starting vectors ``[STARTS, dim]`` and root rotations ``[STARTS, 3, 3]`` for one frame of layout points."""
    from .solve import STARTS

    ls, rs, lh, rh = xy  # the four torso keypoints, pixels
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
    bend = model.prior_mean  # the neutral pose: arms lowered, knees and elbows slightly bent
    for s in range(STARTS):
        yaw = 2 * np.pi * s / STARTS
        fwd = np.cos(yaw) * to_cam + np.sin(yaw) * side
        target = np.stack([np.cross(up, fwd), up, fwd], axis=1)
        r_root = target @ rest.T
        anchors[s] = r_root
        x0s[s, :3] = hip_world - r_root @ hip_rest
        x0s[s, 6:] = bend.reshape(-1)
    return x0s, anchors


def _keyframes(usable: np.ndarray) -> np.ndarray:
    """Keyframes among the ``usable`` frame indices (sorted), spread evenly with the first and the last: about one
    every `KEY_STEP` frames, their count rounded to the nearest multiple of `KEY_BATCH` (the multi-start solves them
    in batches of that many: a 100-frame clip's 18 keyframes cost two batches, 16 cost one; 10-case sweep: the
    keyframe stage 3.1 -> 1.7 s, summed MPJPE 404 -> 410 mm)."""
    wanted = -(-usable.size // KEY_STEP) + 1
    n = min(KEY_BATCH * max(1, int(wanted / KEY_BATCH + 0.5)), usable.size)
    return np.unique(usable[np.linspace(0, usable.size - 1, n).round().astype(int)])


def best_of_starts(
    solves: Any, model: BodyModel, camera: Camera, obs: Any, torso_xy: np.ndarray, dim: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each frame solved from the eight facings of `_starts` (`Solves.independent` with the damped start of
    `FitConfig.start_damping`, `KEY_BATCH` frames of eight starts per batch), the lowest-cost solution kept:
    ``(x [frames, dim], R_world_root [frames, 3, 3])`` with the root increment folded into the rotation. Inputs per
    frame: ``xy [frames, n, 2]``, ``w [frames, n]``, ``torso_xy [frames, 4, 2]``."""
    import jax.numpy as jnp

    from .objective import camera_arrays, tile_camera
    from .solve import STARTS

    cams = tile_camera(camera_arrays(camera), KEY_BATCH * STARTS)
    damping = jnp.asarray(solves.obj.config.start_damping, jnp.float32)
    pull = jnp.zeros(dim, jnp.float32)
    starts = [_starts(model, t, camera, dim) for t in torso_xy]
    n = len(starts)
    x_best, r_best = np.zeros((n, dim)), np.zeros((n, 3, 3))
    for s0 in range(0, n, KEY_BATCH):
        idx = np.arange(s0, min(s0 + KEY_BATCH, n))
        sel = np.concatenate([idx, np.full(KEY_BATCH - idx.size, idx[-1])])
        xs, costs = solves.independent(
            jnp.asarray(np.concatenate([starts[i][0] for i in sel]), jnp.float32),
            jnp.asarray(np.concatenate([starts[i][1] for i in sel]), jnp.float32),
            _f32(obs[np.repeat(sel, STARTS)]),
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


def _resolve_facings(solves: Any, focal: Any, camera: Camera, obs: Any, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The focal search's sample frames solved again at the estimated focal length, each from its best facing at
    the middle field of view moved along its viewing ray to keep its image size (`solver.focal`; the camera at the
    origin): one damped solve per frame (`FitConfig.start_damping`, a hypothesis to keep) instead of eight.
    Returns ``(x [samples, dim], R_world_root [samples, 3, 3])`` with the root increment folded in."""
    import jax.numpy as jnp

    from .objective import camera_arrays, tile_camera

    frames = focal.frames
    x0 = focal.x.copy()
    x0[:, :3] *= camera.fx / focal.middle_fx
    damping = jnp.asarray(solves.obj.config.start_damping, jnp.float32)
    pull = jnp.zeros(dim, jnp.float32)
    cams = tile_camera(camera_arrays(camera), frames.size)
    x, r, _ = _solve_frames(
        lambda a, b, c: solves.independent(a, b, c, pull, cams, damping), x0, focal.r, obs[frames], frames.size
    )
    return x, r


KEY_FLIP_ROUNDS = 2  # rounds of `_flip_keyframes` (a second bone on the wrong side needs the second; 3 did worse)
# `_flip_keyframes` takes a mirrored solution only where it costs less than this share of the kept one. Corpus
# benchmark medians, clean / realistic mm: without the pass 52.7 / 57.2; gain 0.5 53.2 / 56.1; 0.2 49.7 / 57.3,
# with the same big wins (one environment: jax 0.10.2, optimistix 0.1.0). Taking any cheaper mirror (gain 1.0, an
# earlier environment) raised them 51.2 / 53.8 -> 54.9 / 57.1: a solve that merely polishes a keyframe wins, and the
# 2D cost alone cannot tell a depth side.
KEY_FLIP_GAIN = 0.2


def _flip_keyframes(
    solves: Any,
    model: BodyModel,
    camera: Camera,
    cam: Any,
    x: np.ndarray,
    r: np.ndarray,
    obs: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """The keyframes' limb bones mirrored in depth: for each keyframe (``x [keys, dim]``, ``r [keys, 3, 3]``,
    ``obs`` theirs), each limb bone of `solver.flips.LIMBS` turned onto its mirror
    (`solver.flips.limb_flip_starts`), solved, and the lowest-cost solution taken where it costs less than
    `KEY_FLIP_GAIN` of the current one. A second round starts from the keyframes that changed (two bones on the
    wrong side take two rounds). The multi-start's facings get the root's yaw right but leave some limbs on the
    wrong depth side, a minimum the later passes climb out of only slowly. Every bone is tried, however close to the
    image plane (with `solver.flips.MIN_DEPTH`'s filter the Mixamo corpus file's keyframes kept costs of
    thousands). The current solutions are compared as they are: the multi-start leaves them solved."""
    from .flips import limb_flip_starts

    x, r = x.copy(), r.copy()
    cost = _frame_costs(solves, x, r, obs, cam)
    todo = np.arange(x.shape[0])
    for _ in range(KEY_FLIP_ROUNDS):
        starts = limb_flip_starts(model, x[todo], r[todo], camera.position)
        if not starts:
            break
        at = np.tile(todo, len(starts))
        x0 = np.concatenate([st.x for st in starts])
        xs, rs, cs = _independent_frames(solves, x0, r[at], obs[at], cam)
        cs = np.where(np.isfinite(cs), cs, np.inf).reshape(len(starts), todo.size)
        best = np.argmin(cs, axis=0)
        better = cs[best, np.arange(todo.size)] < KEY_FLIP_GAIN * cost[todo]
        pick = best[better] * todo.size + np.nonzero(better)[0]
        todo = todo[better]
        x[todo], r[todo], cost[todo] = xs[pick], rs[pick], cs.reshape(-1)[pick]
        if todo.size == 0:
            break
    return x, r


def _frame_costs(solves: Any, x: np.ndarray, r: np.ndarray, obs: Any, cam: Any) -> np.ndarray:
    """Each frame's data cost (`Objective.data_cost`) of ``x [frames, dim]`` on anchors ``r [frames, 3, 3]`` with
    observations ``obs``, in batches of `solver.solve.REFINE_BATCH` (one compiled program): ``[frames]``."""
    from .solve import REFINE_BATCH

    return _in_batches(lambda a, b, c: solves.costs(a, b, c, cam), [x, r, obs], REFINE_BATCH)[0]


def _f32(tree: Any) -> Any:
    """Every array of ``tree`` (an array or a pytree of arrays) as a float32 JAX array."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), tree)


def _in_batches(fn: Any, per_frame: list[np.ndarray], batch: int) -> list[np.ndarray]:
    """Call a vmapped ``fn(*arrays)`` over fixed-size batches of frames (the last padded, so one compilation);
    ``per_frame``: arrays or pytrees indexable by frames (`solver.objective.Observed`). Returns its outputs for every
    frame, as float64 numpy arrays."""
    n = per_frame[0].shape[0] if hasattr(per_frame[0], "shape") else per_frame[0].xy.shape[0]
    outs: list[np.ndarray] = []
    for s in range(0, n, batch):
        idx = np.arange(s, min(s + batch, n))
        sel = np.concatenate([idx, np.full(batch - idx.size, idx[-1])])
        res = fn(*[_f32(a[sel]) for a in per_frame])
        res = res if isinstance(res, tuple) else (res,)
        if not outs:
            outs = [np.zeros((n, *np.shape(r)[1:])) for r in res]
        for o, r in zip(outs, res, strict=True):
            o[idx] = np.asarray(r)[: idx.size]
    return outs


def _solve_frames(
    fn: Any, x0: np.ndarray, anchors: np.ndarray, obs: Any, batch: int
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Per-frame solves ``fn(x0, anchors, obs) -> (x, ...)`` (vmapped, batches of ``batch`` frames) from ``x0``
    with root increments on ``anchors``; returns ``(x, R_world_root, [fn's other outputs])`` with the increment
    folded into the rotation."""
    x, *rest = _in_batches(fn, [x0, anchors, obs], batch)
    r = np.einsum("fij,fjk->fik", axis_angle_to_matrix(x[:, 3:6]), anchors)
    x[:, 3:6] = 0.0
    return x, r, rest


def _independent_frames(
    solves: Any,
    x0: np.ndarray,
    anchors: np.ndarray,
    obs: Any,
    cam: Any,
    pull: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`Solves.independent` for every frame (the same camera; no pull, or ``pull [dim]`` toward ``x0``):
    ``(x, R_world_root, cost [frames])``."""
    import jax.numpy as jnp

    from .objective import tile_camera
    from .solve import REFINE_BATCH

    pull = jnp.asarray(np.zeros(x0.shape[1]) if pull is None else pull, jnp.float32)
    cams = tile_camera(cam, REFINE_BATCH)
    free = jnp.asarray(1.0, jnp.float32)  # undamped first step
    x, r, (cost,) = _solve_frames(
        lambda a, b, c: solves.independent(a, b, c, pull, cams, free), x0, anchors, obs, REFINE_BATCH
    )
    return x, r, cost


def _noise_level(residual: np.ndarray, weight: np.ndarray, cutoff_ratio: float) -> float:
    """Robust per-axis standard deviation (px) of white keypoint noise from what a low-pass of relative cutoff
    ``cutoff_ratio`` (cutoff / fps) removed: ``residual [frames, keypoints, 2]``, used where ``weight > 0``."""
    d = residual[(weight > 0) & np.all(np.isfinite(residual), axis=-1)].reshape(-1)
    if d.size < 20:
        return REFERENCE_NOISE_PX
    kept = max(1.0 - 2.0 * cutoff_ratio, 0.1)  # share of white noise power above the cutoff
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(kept))


REPAIR_PASSES = 3  # `solver.spikes` passes at most, each on the last one's result


def _sequence_solve(
    solves: Any,
    model: BodyModel,
    config: FitConfig,
    x_all: np.ndarray,
    r_all: np.ndarray,
    obs: Any,
    cam: Any,
    fps: float,
    accel_gain: float,
    noise_px: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray], float, float]:
    """`solver.sequence.solve_sequence` from the tracked trajectory, with the feet held where their keypoints stand
    still (`solver.contacts`), its spikes repaired at the end (`solver.spikes`); returns
    ``(trans, delta, R_world_root, planted, held share, repaired share)``: per held keypoint name, the frames it was
    held in ``[frames]`` bool (`FitDiagnostics.planted`), the share of frame pairs and feet held
    (`FitDiagnostics.contact_share`) and of frames repaired (`FitDiagnostics.repaired_share`).

    ``accel_gain`` multiplies the acceleration term's weight (`FitConfig.accel_noise_weighting`); ``noise_px``:
    the track's measured noise (px per axis; it widens the stillness test's radius)."""
    from bvh.rotations import matrix_to_axis_angle

    from .contacts import detect_contacts
    from .sequence import ADAPT_ITERATIONS, ADAPT_WINDOW_S, ContactTerm, adapted_weights, solve_sequence
    from .solve import REFINE_BATCH

    n = x_all.shape[0]
    anchors = smooth_rotations(r_all, fps, config.smooth_cutoff_hz) if n >= 10 else r_all.copy()
    x0 = x_all.copy()
    x0[:, 3:6] = matrix_to_axis_angle(np.einsum("fij,fkj->fik", r_all, anchors))  # r_all = Exp(omega) @ anchor

    xy, w = obs.xy, obs.w

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        per_frame = [x, anchors[frames], obs[frames]]
        data, h, g = _in_batches(lambda a, b, c: solves.linearize(a, b, c, cam), per_frame, REFINE_BATCH)
        return data, h, g

    weights = np.full(x0.shape[1], fps**2 * np.sqrt(accel_gain * config.smoothing) / config.accel_scale)
    weights[:3] /= model.bone_scale
    # the root's rotation is Exp(omega) @ anchor: its angular velocity is about the anchors' own (log of A_{t+1}
    # A_t^T, world frame) plus omega's, so its acceleration is omega's plus the anchors'; without that known part
    # a smooth omega would hand the output the anchors' residual noise (the low-pass leaves what is below its cutoff)
    offset = np.zeros((n - 2, x0.shape[1]))
    spin = matrix_to_axis_angle(np.einsum("fij,fkj->fik", anchors[1:], anchors[:-1]))
    offset[:, 3:6] = spin[1:] - spin[:-1]

    def points(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The held keypoints' world positions ``[k, m, 3]`` and Jacobians ``[k, m, 3, dim]`` (`ContactTerm`)."""
        p, jac = _in_batches(solves.contact_points, [x, anchors[frames]], REFINE_BATCH)
        return p, jac

    def contacts_at(x: np.ndarray) -> ContactTerm | None:
        """The feet held still (`solver.contacts`), their 3D speed gated on the trajectory ``x``."""
        if config.contact_speed <= 0 or not solves.contact_keypoints.size:
            return None
        speed = np.linalg.norm(np.diff(points(x, np.arange(n))[0], axis=0), axis=-1) * fps / model.bone_scale
        found = detect_contacts(xy, w, list(model.joint_map.as_dict()), fps, noise_px, speed)
        if found is None or not found.held.any():
            return None
        # found.points are solves.contact_keypoints: both are `contact_points` of the model's keypoint names
        weight = fps / (config.contact_speed * model.bone_scale)
        return ContactTerm(points, found.held, weight, float(config.contact_robust))

    # the Cauchy scale stays in weighted units: smoothing weighs the small accelerations (noise) more, while the
    # pull on a large one (a sudden move) is the same, c^2 / z, whatever the weight
    x, _ = solve_sequence(linearize, x0, weights, robust=config.accel_robust, offset=offset)
    # the second solve: each unknown weighed by how much it moved (`solver.sequence.adapted_weights`), and the feet
    # held where they stand still in the image and (gated on the first solve's smooth trajectory) in 3D
    contact = contacts_at(x)
    if config.accel_adapt > 0 or contact is not None:
        if config.accel_adapt > 0:
            window = max(3, round(ADAPT_WINDOW_S * fps))
            weights = adapted_weights(x, weights, config.accel_adapt, offset, window)
        x, _ = solve_sequence(
            linearize,
            x,
            weights,
            iterations=ADAPT_ITERATIONS,
            robust=config.accel_robust,
            offset=offset,
            contact=contact,
        )
    repaired = np.zeros(n, dtype=bool)
    # last: what the solves' objective keeps, the repair judges by (contacts included); again while it puts back
    # something (a spike next to one put back may stand out only then: the round trip 26.3 / 38.6 / 50.6 mm, jitter
    # 1.53 / 1.41 / 1.98 with one pass, 26.2 / 38.5 / 50.5 and 1.50 / 1.33 / 1.96 with two)
    for _ in range(REPAIR_PASSES if config.spike_repair else 0):
        x, runs = _repair_spikes(
            solves, model, x, anchors, obs, cam, fps, weights, config.accel_robust, offset, contact
        )
        for run in runs:
            repaired[run.start : run.stop] = True
        if not runs:
            break
    planted: dict[str, np.ndarray] = {}
    if contact is not None:
        names = list(model.joint_map.as_dict())
        for i, k in enumerate(solves.contact_keypoints):
            pairs = contact.held[:, i]
            planted[names[k]] = np.r_[pairs, False] | np.r_[False, pairs]
    r_root = np.einsum("fij,fjk->fik", axis_angle_to_matrix(x[:, 3:6]), anchors)
    held_share = 0.0 if contact is None else float(contact.held.mean())
    return x[:, :3], x[:, 6:], r_root, planted, held_share, float(repaired.mean())


def _repair_spikes(
    solves: Any,
    model: BodyModel,
    x: np.ndarray,
    anchors: np.ndarray,
    obs: Any,
    cam: Any,
    fps: float,
    weights: np.ndarray,
    robust: float,
    offset: np.ndarray,
    contact: Any = None,
) -> tuple[np.ndarray, list[Any]]:
    """`solver.spikes.repair_spikes` on the whole-sequence trajectory ``x`` (root increments on ``anchors``; its
    running median `solver.spikes.spike_width` at ``fps``), runs kept where they lower the sequence objective of
    acceleration weights ``weights``, Cauchy scale ``robust``, known part ``offset`` and held feet ``contact`` (a
    `solver.sequence.ContactTerm` or None; as `solver.sequence.solve_sequence`'s); returns ``(x, the runs
    kept)``."""
    from bvh.rotations import matrix_to_axis_angle

    from .sequence import local_acceleration_cost
    from .spikes import repair_spikes, spike_groups, spike_width

    def positions(xs: np.ndarray, first: int = 0) -> np.ndarray:
        """The keypoints' world positions ``[k, keypoints, 3]`` of frames ``first .. first + k - 1`` at ``xs``."""
        r = np.einsum("fij,fjk->fik", axis_angle_to_matrix(xs[:, 3:6]), anchors[first : first + xs.shape[0]])
        _, pos, rot = world_pose(model, np.concatenate([xs[:, :3], np.zeros_like(xs[:, 3:6]), xs[:, 6:]], 1), r)
        return bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)

    # a frame solved again between fixed neighbours: the acceleration rows it enters (weights 1, 4 and 1) hold it
    # as a pull of sqrt(6) S toward its restart would, while they are quadratic (translation: per bone length)
    per_unknown = weights if weights.ndim == 1 else np.median(weights, axis=0)
    pull = np.sqrt(6.0) * per_unknown * np.r_[np.full(3, model.bone_scale), np.ones(per_unknown.size - 3)]

    def solve(x0: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xs, r, cost = _independent_frames(solves, x0, anchors[frames], obs[frames], cam, pull)
        xs[:, 3:6] = matrix_to_axis_angle(np.einsum("fij,fkj->fik", r, anchors[frames]))  # back onto the anchors
        return xs, cost

    def data_cost(xs: np.ndarray, frames: np.ndarray) -> np.ndarray:
        return _frame_costs(solves, xs, anchors[frames], obs[frames], cam)

    def temporal_cost(xs: np.ndarray, start: int, stop: int) -> float:
        cost = local_acceleration_cost(xs, start, stop, weights, robust, offset)
        if contact is not None:  # the held pairs (start - 1, start) .. (stop - 1, stop); runs never touch the ends
            feet = positions(xs[start - 1 : stop + 1], start - 1)[:, solves.contact_keypoints]
            cost += contact.cost(feet, start - 1)
        return cost

    return repair_spikes(x, spike_groups(model), positions, solve, data_cost, temporal_cost, width=spike_width(fps))


# a held ankle farther than REACH_MIN + REACH_PER_PX * (the track's noise, px) bone lengths from where its run stands
# gets a reach start: 0.5 (10 cm) on a clean track, 1.0 at 2 px, 1.5 at 4 px (noisy stances fool the target; the
# round trip, clean / realistic / hard: 1.5 for all 27.3 / 39.2 / 51.1 mm, 0.5 for all 27.2 / 39.5 / 52.7, this
# 26.9 / 39.0 / 51.1)
REACH_MIN = 0.5
REACH_PER_PX = 0.25
REACH_RADIUS = 0.25  # bone lengths: the neighbourhood in which `solver.contacts.densest` counts positions


def _reach_starts(
    model: BodyModel, x: np.ndarray, r_root: np.ndarray, xy: np.ndarray, w: np.ndarray, fps: float, noise_px: float
) -> list[Any]:
    """`solver.flips.reach_starts` toward where each ankle stands over its run of image-still frames
    (`solver.contacts.stance_targets`), in the frames it is farther from it than `REACH_MIN` plus `REACH_PER_PX`
    per px of the track's noise ``noise_px``; none without such frames."""
    from .contacts import detect_contacts, stance_targets
    from .flips import LEGS, reach_starts

    names = list(model.joint_map.as_dict())
    feet = [leg[2] for leg in LEGS]
    if any(k not in names for k in feet):
        return []
    idx = np.asarray([names.index(k) for k in feet])  # the ankles, whatever points the contacts hold
    found = detect_contacts(xy, w, names, fps, noise_px, points=list(idx))
    if found is None:
        return []
    _, pos, rot = world_pose(model, x, r_root)
    p = bvh.transform_points(pos, rot, model.kp_joint[idx], model.kp_offset[idx])
    targets, in_run = stance_targets(found.held, p, REACH_RADIUS * model.bone_scale)
    far = (REACH_MIN + REACH_PER_PX * noise_px) * model.bone_scale
    wanted = in_run & (np.linalg.norm(p - targets, axis=-1) > far)
    if not wanted.any():
        return []
    return reach_starts(model, x, r_root, targets, wanted)


def _observed(
    obj: Any, xy: np.ndarray, w: np.ndarray, dirs: np.ndarray | None = None, dir_w: np.ndarray | None = None
) -> Any:
    """`solver.objective.Observed` of every frame: keypoints ``xy [frames, n, 2]``, weights ``w [frames, n]`` and
    the prior's directions ``dirs [frames, bones, 3]`` with weights ``dir_w [frames, bones]`` (none: no pull)."""
    from .objective import Observed

    n, b = xy.shape[0], obj.num_bones
    if dirs is None or dir_w is None:
        dirs, dir_w = np.zeros((n, b, 3)), np.zeros((n, b))
    return Observed(xy, w, dirs, dir_w)


def _prior_directions(
    obj: Any, track: Track2D, xy: np.ndarray, weight: np.ndarray, camera: Camera, config: FitConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The learned prior's direction of each of ``obj``'s prior bones in every frame, in the world frame ``[frames,
    bones, 3]``, and its weight ``[frames, bones]``: `FitConfig.learned_prior_weight` over the squared angular
    standard deviation the prior predicts for it (radians, at least `MIN_PRIOR_SIGMA_RAD`). ``xy [frames,
    keypoints, 2]`` and ``weight [frames, keypoints]`` are the cleaned track's (all its layout's keypoints); all
    weights are 0 without the prior (`FitConfig.learned_prior_weight` 0, or a layout without COCO-17's limbs)."""
    from .prior.bones import bone_matrices
    from .prior.features import coco17_from

    n, b = xy.shape[0], obj.num_bones
    zeros = (np.zeros((n, b, 3)), np.zeros((n, b)))
    coco = coco17_from(track.layout)
    if config.learned_prior_weight <= 0 or b == 0 or np.any(coco[5:] < 0):
        return zeros
    from .prior import lift

    seen = (coco >= 0)[None, :] & (weight[:, np.maximum(coco, 0)] > 0) & np.isfinite(xy[:, np.maximum(coco, 0), 0])
    lifted = lift(np.nan_to_num(xy[:, np.maximum(coco, 0)]), seen, camera.fx, camera.fy, camera.cx, camera.cy)
    _, rows, _ = bone_matrices(list(obj.model.joint_map.as_dict()))
    d_cam = np.einsum("bk,fkc->fbc", rows, lifted.points)
    length = np.linalg.norm(d_cam, axis=-1)
    sigma = np.sqrt(np.einsum("bk,fk->fb", rows**2, lifted.sigma**2)) / np.maximum(length, 1e-6)
    d_world = d_cam @ np.asarray(camera.R_cam_world)  # R^T d for each direction (rows)
    unit = d_world / np.maximum(length, 1e-9)[..., None]
    w = config.learned_prior_weight / np.maximum(sigma, MIN_PRIOR_SIGMA_RAD) ** 2
    return unit, np.where(length > 1e-6, w, 0.0)


MIN_PRIOR_SIGMA_RAD = 0.03


def fit(
    track: Track2D,
    skeleton: bvh.Skeleton | bvh.Motion,
    camera: Camera | None = None,
    joint_map: JointMap | None = None,
    config: FitConfig = FitConfig(),
    *,
    fov_deg: float | None = None,
    focal_px: float | None = None,
    progress: Progress | None = None,
) -> FitResult:
    """Fit ``skeleton``'s motion to ``track``.

    Args:
        track: 2D keypoints (any layout the joint map covers).
        skeleton: the target hierarchy; the output uses exactly it (names, offsets, channel orders). A `bvh.Motion`
            (a skeleton file as loaded) gives its skeleton and, through `bvh.reference_rotations`, the pose that
            directions (up, facing, how knees bend) are read from when the rest pose is degenerate.
        camera: a calibrated camera (intrinsics and extrinsics; the output is in its world frame). Without one, the
            camera is a centred pinhole with ``fov_deg`` (horizontal, degrees) or ``focal_px``, or, when neither is
            given, a focal length estimated over the whole sequence (`solver.focal`: a typical camera's where the
            track does not fix it, `FitDiagnostics.focal_typical`); the world is then estimated: Y up, floor y=0.
        joint_map: which joint each keypoint observes (default: name rules).
        config: weights and options (`FitConfig`).
        progress: called with the number of frames done, for progress bars (tracking, then refinement: the total
            is twice the frame count).

    Thread-safe: fits from several threads run one after the other (see ``_FIT_LOCK``). BLAS runs one thread
    meanwhile (`solver.devices.one_blas_thread`).
    """
    with _FIT_LOCK, devices.one_blas_thread():
        return _fit(track, skeleton, camera, joint_map, config, fov_deg, focal_px, progress)


def _fit(
    track: Track2D,
    skeleton: bvh.Skeleton | bvh.Motion,
    camera: Camera | None,
    joint_map: JointMap | None,
    config: FitConfig,
    fov_deg: float | None,
    focal_px: float | None,
    progress: Progress | None,
) -> FitResult:
    """`fit`, outside the lock."""
    from .cache import enable_compilation_cache

    enable_compilation_cache()
    import jax.numpy as jnp

    from .objective import camera_arrays
    from .solve import REFINE_BATCH

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if track.num_frames == 0:
        raise SolverError("the keypoint track has no frames")
    target_skeleton, model = _target(skeleton, track.layout, joint_map, config)
    n_frames = track.num_frames
    cleaned = clean_for_fit(track, config)
    kp = model.kp_index
    fit_xy = cleaned.xy
    if config.prefilter_hz > 0 and track.fps > 2.5 * config.prefilter_hz and n_frames >= 16:
        from capture.filtering import butterworth

        score = np.where(cleaned.weight > 0, cleaned.weight, np.nan)
        smooth = butterworth(replace(track, xy=cleaned.xy, score=score), cutoff_hz=config.prefilter_hz)
        fit_xy = np.where(np.isfinite(cleaned.xy), smooth.xy, np.nan)
        noise_px = _noise_level(cleaned.xy - smooth.xy, cleaned.weight, config.prefilter_hz / track.fps)
    else:
        noise_px = REFERENCE_NOISE_PX
    xy = np.nan_to_num(fit_xy[:, kp])
    w = cleaned.weight[:, kp]
    # the reprojection term in units of the measured noise (MAP weighting): relative to the priors, limits and
    # temporal terms (set for REFERENCE_NOISE_PX), a clean track counts more and a noisy one less
    gain = (REFERENCE_NOISE_PX / max(noise_px, 1e-9)) ** config.noise_weighting
    gain = float(np.clip(gain, 1.0 / 9.0, 16.0))
    w_fit = w * gain
    # the whole-sequence solve's acceleration prior, weighed by the noise (more steeply than MAP would)
    accel_gain = float(np.clip((noise_px / REFERENCE_NOISE_PX) ** config.accel_noise_weighting, *ACCEL_GAIN_RANGE))
    usable = np.sum(w > 0, axis=1) >= config.min_keypoints
    torso = _torso_indices(track)
    torso_ok = usable & np.all(cleaned.weight[:, torso] > 0, axis=1)
    if not np.any(torso_ok):
        raise SolverError(
            "no frame has enough keypoints to fit (needs both shoulders and hips and at least "
            f"{config.min_keypoints} keypoints with score >= {config.min_score}); check the keypoint file's scores"
        )
    extrinsics_known = camera is not None
    focal_estimated = focal_typical = False
    if camera is None:
        base = (
            Camera(track.width, track.height, focal_px, focal_px, track.width / 2, track.height / 2)
            if focal_px
            else Camera.from_fov(track.width, track.height, fov_deg if fov_deg else 55.0)
        )
        camera = replace(base, R_cam_world=_PROVISIONAL_R, t_cam_world=np.zeros(3))
    obj, solves = _solves(model, config, track.layout.name)
    dim = obj.dim
    timings["setup"] = time.perf_counter() - t0

    keys = _keyframes(np.nonzero(torso_ok)[0])
    focal = None
    if not extrinsics_known and not focal_px and not fov_deg:
        t1 = time.perf_counter()
        from .focal import estimate_focal

        focal = estimate_focal(solves, model, camera, _observed(obj, xy, w_fit), cleaned.xy[:, torso], keys, dim)
        camera, focal_estimated, focal_typical = focal.camera, not focal.typical, focal.typical
        timings["focal"] = time.perf_counter() - t1
    cam = camera_arrays(camera)

    # --- the learned prior: every frame's 3D from its window of keypoints, as directions to pull toward ------------
    t1 = time.perf_counter()
    w_track = np.where(usable[:, None], w_fit, 0.0)
    dirs, dir_w = _prior_directions(obj, track, fit_xy, cleaned.weight, camera, config)
    obs_fit = _observed(obj, xy, w_fit, dirs, dir_w)
    obs = _observed(obj, xy, w_track, dirs, np.where(usable[:, None], dir_w, 0.0))
    timings["prior"] = time.perf_counter() - t1

    # --- keyframes: about every KEY_STEP-th usable frame solved from eight facings; the best start of each -----
    # (the focal search's samples, which are keyframes, from their best facing there: one solve each at the estimate)
    t1 = time.perf_counter()
    x_keys, r_keys = np.zeros((keys.size, dim)), np.zeros((keys.size, 3, 3))
    todo = np.ones(keys.size, dtype=bool)
    if focal is not None:
        at = np.searchsorted(keys, focal.frames)
        x_keys[at], r_keys[at] = _resolve_facings(solves, focal, camera, obs_fit, dim)
        todo[at] = False
    if np.any(todo):
        rest = keys[todo]
        x_keys[todo], r_keys[todo] = best_of_starts(solves, model, camera, obs_fit[rest], fit_xy[rest][:, torso], dim)
    if config.keyframe_flips:
        x_keys, r_keys = _flip_keyframes(solves, model, camera, cam, x_keys, r_keys, obs_fit[keys])
    timings["init"] = time.perf_counter() - t1

    # --- independent per-frame solves from the interpolated keyframe root and the neutral pose --------------
    t1 = time.perf_counter()
    frames_all = np.arange(n_frames)
    r_interp = interpolate_rotations(keys, r_keys, frames_all)
    t_interp = np.stack([np.interp(frames_all, keys, x_keys[:, i]) for i in range(3)], axis=1)
    x_init = np.zeros((n_frames, dim))
    x_init[:, :3] = t_interp
    x_init[:, 6:] = model.prior_mean.reshape(-1)
    x_ind, r_ind, cost_ind = _independent_frames(solves, x_init, r_interp, obs, cam)
    timings["independent"] = time.perf_counter() - t1

    # --- tracking from the first keyframe (forward, then back to frame 0) and from the last one (backward, then on
    # to the end); per frame the best of the tracked passes and the independent solve is kept --------------------
    t1 = time.perf_counter()
    # the tracking pull keeps its weight relative to the data (momentum carries limbs through ambiguous moments)
    vel = np.full(dim, np.sqrt(config.velocity_weight * gain), dtype=np.float32)
    passes = [(0, 1), (-1, -1)] if config.bidirectional and keys.size > 1 else [(0, 1)]
    reported = [0, 0]  # frames tracked, frames reported
    lanes = devices.count()  # legs tracked side by side, one per device

    def run(group: list[tuple[np.ndarray, int, np.ndarray, np.ndarray]]) -> None:
        """Track up to ``lanes`` legs at once: (frame order, keyframe index, x out, R out) each."""
        group = group + [(np.zeros(0, int), group[0][1], group[0][2], group[0][3])] * (lanes - len(group))
        starts = [(x_keys[k], x_keys[k], r_keys[k]) for _, k, _, _ in group]
        carry = tuple(jnp.asarray(np.stack(c), jnp.float32) for c in zip(*starts, strict=True))
        chunk = config.chunk
        for s in range(0, max(order.size for order, _, _, _ in group), chunk):
            sel, active = np.zeros((lanes, chunk), int), np.zeros((lanes, chunk), bool)
            for p, (order, _, _, _) in enumerate(group):
                idx = order[s : s + chunk]
                if idx.size:
                    sel[p], active[p, : idx.size] = np.concatenate([idx, np.full(chunk - idx.size, idx[-1])]), True
            carry, (xc, rc, _, _) = solves.track(
                carry,
                _f32(obs[sel]),
                jnp.asarray(active),
                cam,
                jnp.asarray(vel),
            )
            xc, rc = np.asarray(xc), np.asarray(rc)
            for p, (order, _, x_out, r_out) in enumerate(group):
                idx = order[s : s + chunk]
                x_out[idx], r_out[idx] = xc[p, : idx.size], rc[p, : idx.size]
                reported[0] += idx.size
            if progress:
                due = reported[0] // len(passes) - reported[1]
                reported[1] += due
                progress(int(due))

    def cost(x: np.ndarray, r: np.ndarray) -> np.ndarray:
        return _frame_costs(solves, x, r, obs, cam)

    x_all, r_all = x_ind.copy(), r_ind.copy()
    best = cost_ind
    if config.tracking:
        outputs, legs = [], []
        for key_i, direction in passes:
            k = int(keys[key_i])
            x_p, r_p = np.zeros((n_frames, dim)), np.zeros((n_frames, 3, 3))
            outputs.append((x_p, r_p))
            first, second = np.arange(k, n_frames), np.arange(k - 1, -1, -1)
            if direction < 0:
                first, second = np.arange(k, -1, -1), np.arange(k + 1, n_frames)
            legs += [(first, key_i, x_p, r_p), (second, key_i, x_p, r_p)]  # the second: the other way from the key
        legs = sorted((leg for leg in legs if leg[0].size), key=lambda leg: -leg[0].size)  # long ones side by side
        for g in range(0, len(legs), lanes):
            run(legs[g : g + lanes])
        for x_p, r_p in outputs:
            x_p[:, 3:6] = 0.0
            c_p = cost(x_p, r_p)
            take = c_p < best
            x_all[take], r_all[take], best[take] = x_p[take], r_p[take], c_p[take]
    if progress and n_frames > reported[1]:
        progress(n_frames - reported[1])
    timings["tracking"] = time.perf_counter() - t1

    # --- limb depth-flip proposals: each limb bone mirrored in depth, kept where the frame's cost drops ---
    flipped = np.zeros(n_frames, dtype=bool)
    if config.flip_proposals:
        t1 = time.perf_counter()
        from .flips import apply_flips
        from .solve import REFINE_BATCH

        def solve_from(x0: np.ndarray, anchors: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, ...]:
            return _independent_frames(solves, x0, anchors, obs[frames], cam)

        def reach(x: np.ndarray, r: np.ndarray) -> list[Any]:
            return _reach_starts(model, x, r, xy, obs.w, track.fps, noise_px)

        x_all, r_all, flipped = apply_flips(
            model,
            x_all,
            r_all,
            best,
            camera.position,
            solve_from,
            batch=REFINE_BATCH,
            extra=reach if config.contact_speed > 0 else None,  # no contacts: no foot is taken to stand
        )
        timings["flips"] = time.perf_counter() - t1

    # --- temporal solve: the whole sequence with an acceleration penalty (or the refinement toward a low-pass) ------
    t1 = time.perf_counter()
    fps = track.fps
    planted: dict[str, np.ndarray] = {}
    held_share = repaired_share = 0.0
    if config.smoothing <= 0:  # no temporal solve: the per-frame solves as tracked
        trans, delta, r_root = x_all[:, :3].copy(), x_all[:, 6:].copy(), r_all.copy()
        if progress:
            progress(n_frames)
    elif n_frames >= 3:
        trans, delta, r_root, planted, held_share, repaired_share = _sequence_solve(
            solves, model, config, x_all, r_all, obs, cam, fps, accel_gain, noise_px
        )
        if progress:
            progress(n_frames)
    else:
        trans, delta, r_root = x_all[:, :3].copy(), x_all[:, 6:].copy(), r_all.copy()
        if progress:
            progress(n_frames)
    timings["refine"] = time.perf_counter() - t1

    # --- reprojection diagnostics in the solve frame -------------------------------------------------------------
    t1 = time.perf_counter()
    local, pos, rot = world_pose(model, np.concatenate([trans, np.zeros((n_frames, 3)), delta], axis=1), r_root)
    kp_world = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    uv = camera.project(kp_world)
    err = np.linalg.norm(uv - cleaned.xy[:, kp], axis=-1)
    reproj = np.full((n_frames, track.num_keypoints), np.nan)
    weight = np.zeros((n_frames, track.num_keypoints))
    reproj[:, kp] = np.where(w > 0, err, np.nan)
    weight[:, kp] = w
    rmse = float(np.sqrt(np.nansum(np.where(w > 0, err, 0.0) ** 2) / max(np.sum(w > 0), 1)))
    with np.errstate(invalid="ignore"):
        frame_rms = np.sqrt(np.nanmean(np.where(w > 0, err, np.nan) ** 2, axis=1))
    median_rms = float(np.nanmedian(frame_rms)) if np.any(np.isfinite(frame_rms)) else 0.0
    poor = np.isfinite(frame_rms) & (frame_rms > max(3.0 * median_rms, 8.0))

    # --- world frame: Y up, floor at y = 0 -----------------------------------------------------------------------
    if not extrinsics_known:
        pos, rot, local, camera = level_and_floor(model, pos, rot, local, camera)
        trans = pos[:, model.root]
    motion = bvh.Motion.from_rotations(target_skeleton, trans, local, 1.0 / fps)
    flags = []
    for t in range(n_frames):
        f: list[str] = []
        if cleaned.swapped[t]:
            f.append("swap_fixed")
        if cleaned.limb_swapped[t]:
            f.append("limb_swap_fixed")
        if not usable[t]:
            f.append("bridged")
        if poor[t]:
            f.append("poor_fit")
        flags.append(tuple(f))
    timings["output"] = time.perf_counter() - t1
    diag = FitDiagnostics(
        keypoints=track.layout.keypoints,
        reprojection_px=reproj,
        weight=weight,
        flags=tuple(flags),
        focal_px=float(camera.fx),
        focal_estimated=focal_estimated,
        focal_typical=focal_typical,
        rmse_px=rmse,
        timings=timings,
        noise_px=noise_px,
        data_gain=gain,
        accel_gain=accel_gain,
        flipped_share=float(np.mean(flipped)),
        contact_share=held_share,
        repaired_share=repaired_share,
        planted=planted,
    )
    return FitResult(motion=motion, camera=camera, diagnostics=diag, joint_map=model.joint_map)
