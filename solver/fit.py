"""`fit`: a 2D keypoint track -> a BVH motion on a given skeleton, stage by stage.

1. The target (`solver.target`): the skeleton, scaled to `FitConfig.height` when given, and its `BodyModel`.
2. The observations (`solver.observations`): the track cleaned, low-passed and weighed by its measured noise.
3. The camera: given (calibrated: its world is the output's); a centred pinhole from a focal length; or the focal
   length estimated over the sequence (`solver.focal`).
4. The learned prior (`solver.prior_term`): every frame's 3D from its window of keypoints, as directions the
   solves pull the body's limbs, pelvis, shoulders, torso and head toward.
5. The keyframes (`solver.keyframes`): about every sixth usable frame solved from eight facings, the best kept.
6. Per-frame solutions (`solver.tracking`): every frame solved alone from the interpolated keyframes, then tracked
   frame to frame from the first and the last keyframe; per frame the cheapest kept.
7. The temporal stage (`solver.temporal`): the whole sequence solved at once with an acceleration penalty and the
   feet held where they stand; the prior's weights there grow where the per-frame solutions miss the track by
   more than its noise (`solver.prior_term.residual_gain`); in every stage they grow with a detector's slow error
   (`FitConfig.slow_error`).
8. The output: a Y-up world with the floor at y = 0 (from the camera's extrinsics when given, else from the plane
   through the planted feet or the body's mean up kept level with the camera, `solver.world`), channels in each
   joint's own Euler order, and the diagnostics (`solver.diagnostics`).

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
from capture import Camera, JointMap, Track2D

from .config import FitConfig
from .diagnostics import FitDiagnostics
from .errors import SolverError
from .model import BodyModel, world_pose
from .proportions import SubjectLengths
from .world import level_and_floor

Progress = Callable[[int], None]
# Provisional world when the camera's pose is unknown: x right, y up, z toward the viewer.
PROVISIONAL_R = np.diag([1.0, -1.0, -1.0])
DEFAULT_FOV_DEG = 55.0  # a fit with no camera and no focal search (`FitConfig` asks for none) assumes this
# One fit at a time per process: two threads running the compiled solves at once were seen to hang on CPU (both
# waiting inside XLA, on this 2-core machine; most likely jaxlib's batched Cholesky, which deadlocked two devices the
# same way, see `solver.devices`), and a fit keeps both cores busy anyway; concurrent callers wait for each other.
_FIT_LOCK = threading.RLock()


@dataclass(frozen=True)
class FitResult:
    """The fitted motion (on exactly the given skeleton), the camera used or estimated, and diagnostics;
    ``subject``: the subject's segment lengths where a caller measured them (`solver.measure_subject`; None: the
    skeleton's own)."""

    motion: bvh.Motion
    camera: Camera
    diagnostics: FitDiagnostics
    joint_map: JointMap
    subject: SubjectLengths | None = None


def solves_for(model: BodyModel, config: FitConfig, layout_name: str) -> tuple[Any, Any]:
    """The `Objective` and the compiled solves (`solver.solve.Solves`, shared within the process) of a model."""
    from .objective import Objective
    from .solve import solves_for_model

    obj = Objective(model, config)
    return obj, solves_for_model(obj, layout_name)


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
            camera is a centred pinhole with ``focal_px`` or ``fov_deg`` (horizontal, degrees), or, when neither is
            given, a focal length estimated over the whole sequence (`solver.focal`: a typical camera's where the
            track does not fix it, `FitDiagnostics.focal_typical`); the world is then estimated: Y up, floor y=0.
        joint_map: which joint each keypoint observes (default: name rules).
        config: weights and options (`FitConfig`).
        progress: called with the number of frames done, for progress bars: each frame once, as the per-frame stage
            (`solver.tracking`) finishes it (the total is the frame count; the temporal stage after it reports
            nothing).

    Thread-safe: fits from several threads run one after the other. The process's JAX settings (compilation cache,
    CPU devices) and BLAS threads are the caller's: `solver.configure` sets them as the command line does.
    """
    with _FIT_LOCK:
        return _fit(track, skeleton, camera, joint_map, config, fov_deg, focal_px, progress)


def find_focal(
    track: Track2D,
    skeleton: bvh.Skeleton | bvh.Motion,
    joint_map: JointMap | None = None,
    config: FitConfig = FitConfig(),
) -> tuple[float, bool]:
    """``(focal length px, typical)``: the focal length a `fit` of ``track`` on ``skeleton`` without a camera would
    estimate (`solver.focal`; stages 1-3 of the module docstring alone); ``typical`` True when the keypoints did not
    fix it and a typical camera's was taken. For a fit on another skeleton made for the same track (the subject's
    measured proportions, `solver.measure_subject`), whose lengths are only estimates: the built-in skeleton's
    lengths give the search a body whose proportions it does not mistake for perspective."""
    with _FIT_LOCK:
        from .keyframes import keyframes
        from .observations import prepare
        from .target import target

        if track.num_frames == 0:
            raise SolverError("the keypoint track has no frames")
        _, model = target(skeleton, track.layout, joint_map, config)
        prep = prepare(track, model, config)
        obj, solves = solves_for(model, config, track.layout.name)
        keys = keyframes(np.nonzero(prep.torso)[0])
        found = _search_focal(solves, obj, model, prep, _provisional_camera(track, None, None), keys, track.layout)
        return float(found.camera.fx), bool(found.typical)


def _provisional_camera(track: Track2D, focal_px: float | None, fov_deg: float | None) -> Camera:
    """The camera of a fit without one: a centred pinhole of ``focal_px`` or ``fov_deg`` (else `DEFAULT_FOV_DEG`)
    at the provisional world's origin (`PROVISIONAL_R`)."""
    base = (
        Camera(track.width, track.height, focal_px, focal_px, track.width / 2, track.height / 2)
        if focal_px
        else Camera.from_fov(track.width, track.height, fov_deg if fov_deg else DEFAULT_FOV_DEG)
    )
    return replace(base, R_cam_world=PROVISIONAL_R, t_cam_world=np.zeros(3))


def _search_focal(solves: Any, obj: Any, model: BodyModel, prep: Any, camera: Camera, keys: np.ndarray,
                  layout: Any) -> Any:  # fmt: skip
    """The focal search (`solver.focal.estimate_focal`) over the keyframes ``keys``, on the keypoints alone."""
    from .batches import observed
    from .focal import estimate_focal
    from .observations import TORSO

    torso = [layout.index(k) for k in TORSO]
    bare = observed(prep.xy, prep.w_fit, obj.num_bones)  # the focal search sees the keypoints alone
    return estimate_focal(solves, model, camera, bare, prep.cleaned.xy[:, torso], keys, obj.dim)


def _in_image(
    model: BodyModel, camera: Camera, trans: np.ndarray, delta: np.ndarray, r_root: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(local, pos, rot, uv)``: the poses of root positions ``trans [frames, 3]``, free-joint rotations ``delta
    [frames, 3 * free]`` and root rotations ``r_root [frames, 3, 3]`` (`solver.model.world_pose`) and their mapped
    keypoints in the image ``uv [frames, n, 2]``."""
    n = trans.shape[0]
    local, pos, rot = world_pose(model, np.concatenate([trans, np.zeros((n, 3)), delta], axis=1), r_root)
    uv = camera.project(bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset))
    return local, pos, rot, uv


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
    """`fit`, outside the lock: the stages of the module docstring."""
    from .batches import observed
    from .keyframes import keyframes, solve_keyframes
    from .objective_inputs import Observed, camera_arrays
    from .observations import TORSO, prepare
    from .prior_term import prior_directions, residual_gain, slow_error_px, slow_gain
    from .problem import Problem
    from .temporal import smooth_sequence
    from .tracking import solve_each_frame
    from .tracking import track as track_frames

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if track.num_frames == 0:
        raise SolverError("the keypoint track has no frames")
    from .target import target

    target_skeleton, model = target(skeleton, track.layout, joint_map, config)
    prep = prepare(track, model, config)
    torso = [track.layout.index(k) for k in TORSO]
    calibrated = camera is not None
    if camera is None:
        camera = _provisional_camera(track, focal_px, fov_deg)
    obj, solves = solves_for(model, config, track.layout.name)
    timings["setup"] = time.perf_counter() - t0

    keys = keyframes(np.nonzero(prep.torso)[0])
    focal = None
    if not calibrated and not focal_px and not fov_deg:
        t1 = time.perf_counter()
        focal = _search_focal(solves, obj, model, prep, camera, keys, track.layout)
        camera = focal.camera
        timings["focal"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    slow_px = slow_error_px(prep.fit_xy, prep.cleaned.weight, config)
    prior_gain = slow_gain(prep.noise_px, slow_px) if config.learned_prior_weight > 0 else 1.0
    dirs, dir_w = prior_directions(obj, track, prep.fit_xy, prep.cleaned.weight, camera, config, prior_gain)
    dir_w = np.where(prep.usable[:, None], dir_w, 0.0)
    problem = Problem(solves, model, config, camera, camera_arrays(camera),
                      observed(prep.xy, prep.w_track, obj.num_bones, dirs, dir_w), track.fps, prep.noise_px,
                      prep.gain)  # fmt: skip
    timings["prior"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    x_keys, r_keys = solve_keyframes(problem, keys, prep.fit_xy[:, torso], focal)
    timings["keyframes"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    start = solve_each_frame(problem, keys, x_keys, r_keys)
    x_all, r_all, converged = track_frames(problem, keys, x_keys, r_keys, start, progress)
    timings["tracking"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    n = track.num_frames
    if config.smoothing > 0 and n >= 3:
        if config.learned_prior_weight > 0:
            *_, seen = _in_image(model, camera, x_all[:, :3], x_all[:, 6:], r_all)
            gain = residual_gain(seen, prep.cleaned.xy[:, model.kp_index], prep.w_track, prep.noise_px, slow_px)
            o = problem.obs  # its prior weights hold the slow error's gain already
            problem = replace(problem, obs=Observed(o.xy, o.w, o.dirs, o.dir_w * (gain / prior_gain)))
            prior_gain = gain
        s = smooth_sequence(problem, x_all, r_all, prep.accel_gain)
        trans, delta, r_root, planted, held = s.trans, s.delta, s.r_root, s.planted, s.held_share
        converged = np.ones(n, dtype=bool)  # the sequence solve gives the output: a per-frame step cap says nothing
    else:  # no temporal solve: the per-frame solutions as tracked
        trans, delta, r_root, planted, held = x_all[:, :3], x_all[:, 6:], r_all, {}, 0.0
    timings["temporal"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    local, pos, rot, uv = _in_image(model, camera, trans, delta, r_root)
    errors = np.linalg.norm(uv - prep.cleaned.xy[:, model.kp_index], axis=-1)
    if not calibrated:
        pos, rot, local, camera = level_and_floor(model, pos, rot, local, camera, planted)
        trans = pos[:, model.root]
    motion = bvh.Motion.from_rotations(target_skeleton, trans, local, 1.0 / track.fps)
    from .diagnostics import build_diagnostics

    diag = build_diagnostics(
        track, model, prep, errors, converged, camera, timings, planted=planted, contact_share=held,
        focal_estimated=focal is not None and not focal.typical, focal_typical=focal is not None and focal.typical,
        prior_gain=prior_gain,
    )  # fmt: skip
    timings["output"] = time.perf_counter() - t1
    return FitResult(motion=motion, camera=camera, diagnostics=diag, joint_map=model.joint_map)
