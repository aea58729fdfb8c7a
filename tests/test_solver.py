"""The solver: a clean round trip, the output skeleton, noise and smoothing, threads, exports, errors (the objective's
derivatives: test_solver_objective.py).

One short synthetic capture (the built-in walk, 50 frames at 30 fps, azimuth 45, no noise, camera known) is made
and fitted once per module: the JAX compilation is the cost.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import SHARED_BVH, require
from helpers import walk_capture

import bvh
import solver
import synthetic

# issue 24's goal for clean round trips, camera known. With the learned prior on (the default) the built-in walk here
# measured 11.3 mm on 2026-12-22 (8.2 without it: the prior fixes the arms' depth, 24-32 -> 12-16 mm, but a left-leg
# depth flip on frames 4-11 that the solver's starts fall into stays; the validation subject improves 32.5 -> 25.8)
CLEAN_GOAL_MM = 15.0
# the captures here are projections with white noise at most, not a detector's output: no slow error (a user who
# knows where their keypoints come from says so too: `monocap fit --slow-error 0`)
PROJECTED = solver.FitConfig(slow_error=0.0)


@pytest.fixture(scope="module")
def capture() -> synthetic.SyntheticCapture:
    return walk_capture()


@pytest.fixture(scope="module")
def fitted(capture: synthetic.SyntheticCapture) -> solver.FitResult:
    return solver.fit(capture.clean, capture.motion.skeleton, camera=capture.camera, config=PROJECTED)


def test_clean_round_trip_meets_the_clean_goal(capture: synthetic.SyntheticCapture, fitted: solver.FitResult) -> None:
    pred = synthetic.keypoint_positions(fitted.motion, capture.joint_map)
    error_mm = 1000.0 * synthetic.mpjpe(pred, capture.points_world)  # the default skeleton is in metres
    assert error_mm <= CLEAN_GOAL_MM, f"clean walk round trip MPJPE {error_mm:.1f} mm > goal {CLEAN_GOAL_MM} mm"


def test_fit_keeps_exactly_the_given_skeleton(capture: synthetic.SyntheticCapture, fitted: solver.FitResult) -> None:
    given, out = capture.motion.skeleton, fitted.motion.skeleton
    assert out.names == given.names
    assert out.parents == given.parents
    assert out.channels == given.channels
    np.testing.assert_array_equal(out.offsets, given.offsets)
    assert [(s.parent, tuple(s.offset)) for s in out.end_sites] == [
        (s.parent, tuple(s.offset)) for s in given.end_sites
    ]
    assert fitted.motion.num_frames == capture.clean.num_frames
    assert fitted.motion.frame_time == pytest.approx(capture.motion.frame_time)
    # and it survives the BVH text round trip
    again = bvh.loads(bvh.dumps(fitted.motion))
    assert again.skeleton.names == given.names and again.skeleton.channels == given.channels


def test_euler_curves_are_continuous(fitted: solver.FitResult) -> None:
    sk = fitted.motion.skeleton
    cols = [c for group in sk.rotation_columns for c in group]
    jumps = np.abs(np.diff(fitted.motion.values[:, cols], axis=0))
    assert jumps.max() <= 90.0, f"an Euler channel jumps {jumps.max():.1f} degrees between frames"


def test_no_frame_is_flagged_not_converged_when_the_sequence_solve_gives_the_output(fitted: solver.FitResult) -> None:
    """The per-frame solves stop at their step cap on most frames of any clip (their tolerance is float32's), which
    says nothing once the temporal stage has solved every frame again: such frames are not flagged (every frame was,
    which made every fit read "99% of frames flagged")."""
    assert not any("not_converged" in f for f in fitted.diagnostics.flags)
    assert fitted.diagnostics.flagged_share < 0.5


def test_diagnostics_cover_every_frame(capture: synthetic.SyntheticCapture, fitted: solver.FitResult) -> None:
    d = fitted.diagnostics
    assert d.reprojection_px.shape == capture.clean.xy.shape[:2]
    assert len(d.flags) == capture.clean.num_frames
    assert d.focal_px == pytest.approx(capture.camera.fx)
    assert not d.focal_estimated


@pytest.fixture(scope="module")
def noisy_fit(capture: synthetic.SyntheticCapture) -> solver.FitResult:
    """The capture with 4 px of Gaussian noise per axis, fitted."""
    noisy, _ = synthetic.add_noise(capture.clean, synthetic.NoiseConfig(pixel_sigma=4.0, occlusion=False))
    return solver.fit(noisy, capture.motion.skeleton, camera=capture.camera, config=PROJECTED)


def test_the_noise_measured_on_the_track_weighs_the_acceleration_penalty(
    fitted: solver.FitResult, noisy_fit: solver.FitResult
) -> None:
    """4 px of Gaussian noise per axis reads as about 4 px (what the 2D prefilter removes, scaled to the whole band),
    and the whole-sequence solve's acceleration term is weighed by it as `FitConfig.accel_noise_weighting` says:
    harder for the noisy track than for the clean one."""
    d = noisy_fit.diagnostics
    clean = fitted.diagnostics
    assert d.noise_px == pytest.approx(4.0, rel=0.2)
    assert clean.noise_px < 0.5
    config = solver.FitConfig()
    for diag in (d, clean):
        expected = np.clip((diag.noise_px / 2.0) ** config.accel_noise_weighting, 1 / 256, 9)
        assert diag.accel_gain == pytest.approx(expected)
        assert diag.to_json()["accel_gain"] == pytest.approx(expected, abs=1e-3)
    assert d.accel_gain > 1.5 > 0.5 > clean.accel_gain


@pytest.fixture(scope="module")
def standing() -> tuple[synthetic.SyntheticCapture, object]:
    """A slow motion standing on both feet (arm raises, 50 frames, azimuth 45) and its track with 2 px of noise."""
    motion = synthetic.builtin_motion("arm_raises", duration=50 / 30.0, fps=30.0)
    cap = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=45.0), noise=synthetic.NoiseConfig(occlusion=False)
    )
    noisy, _ = synthetic.add_noise(cap.clean, synthetic.NoiseConfig(pixel_sigma=2.0, occlusion=False))
    return cap, noisy


@pytest.fixture(scope="module")
def standing_fit(standing) -> solver.FitResult:
    cap, noisy = standing
    return solver.fit(noisy, cap.motion.skeleton, camera=cap.camera, config=PROJECTED)


def test_smoothing_trades_the_outputs_jitter_for_following_the_keypoints(standing, standing_fit) -> None:
    """`FitConfig.smoothing` (``--smooth``) on a slow motion (arm raises, 2 px of noise): 0 (no temporal solve)
    jitters most and reprojects closest to the noisy keypoints; 1 and 4 jitter less and less, and come closer to
    the truth's accelerations, which are far below the unsmoothed fit's. Changing it compiles nothing (the compiled
    solves are keyed by `FitConfig.traced`)."""
    from solver import solve

    cap, noisy = standing
    jitter, accel_err, rmse = {}, {}, {}
    compiled = [set(solve._CACHE)]
    for s in (0.0, 1.0, 4.0):
        config = replace(PROJECTED, smoothing=s)
        res = standing_fit if s == 1.0 else solver.fit(noisy, cap.motion.skeleton, camera=cap.camera, config=config)
        compiled.append(set(solve._CACHE))
        pred = synthetic.keypoint_positions(res.motion, cap.joint_map)
        jitter[s] = synthetic.mean_acceleration(pred)
        accel_err[s] = synthetic.acceleration_error(pred, cap.points_world)
        rmse[s] = res.diagnostics.rmse_px
    assert jitter[0.0] > 10.0 * jitter[1.0] and jitter[1.0] > 1.25 * jitter[4.0]
    assert jitter[0.0] > 10.0 * synthetic.mean_acceleration(cap.points_world)
    assert accel_err[0.0] > accel_err[1.0] > accel_err[4.0]
    assert rmse[0.0] < rmse[1.0] < rmse[4.0]
    assert compiled[0] == compiled[1] == compiled[2] == compiled[3]  # one fit's solves served every smoothing
    assert solver.FitConfig(smoothing=4.0, accel_scale=3.0, contact_speed=0.0).traced() == solver.FitConfig()
    assert solver.FitConfig(prior_weight=5.0).traced() != solver.FitConfig()


def test_feet_that_stand_still_in_the_image_stand_still_in_the_fit(standing, standing_fit, monkeypatch) -> None:
    """The contact term (`solver.contacts`) on a capture whose feet never move: almost every frame pair of both
    ankles is held, and the fitted ankles move less than half as far per frame as without the term, with the
    joints as close to the truth."""
    cap, noisy = standing
    free = solver.fit(noisy, cap.motion.skeleton, camera=cap.camera, config=replace(PROJECTED, contact_speed=0.0))
    assert standing_fit.diagnostics.contact_share > 0.9 and free.diagnostics.contact_share == 0.0
    planted = standing_fit.diagnostics.planted
    assert set(planted) == {"left_ankle", "right_ankle"} and all(v.mean() > 0.9 for v in planted.values())
    feet = [cap.layout.index(k) for k in ("left_ankle", "right_ankle")]
    truth = cap.points_world[:, feet]
    assert np.abs(np.diff(truth, axis=0)).max() < 1e-9  # the truth's feet stand still
    slide, error = {}, {}
    for name, res in (("held", standing_fit), ("free", free)):
        pred = synthetic.keypoint_positions(res.motion, cap.joint_map)
        slide[name] = synthetic.contact_slide(pred[:, feet], truth, still=1e-6)
        error[name] = synthetic.mpjpe(pred, cap.points_world)
    assert slide["held"] < 0.5 * slide["free"]
    assert error["held"] < 1.05 * error["free"]


# --- errors -----------------------------------------------------------------------------------------------------
def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert text and "\n" not in text
    return text


def test_unmappable_skeleton_is_a_one_line_solver_error(capture: synthetic.SyntheticCapture) -> None:
    skeleton = bvh.load(require(SHARED_BVH / "fairmotion_writer" / "sinusoidal.bvh")).skeleton
    with pytest.raises(solver.SolverError) as err:
        solver.fit(capture.clean, skeleton, camera=capture.camera)
    text = _one_line(err)
    assert any(name in text for name in skeleton.names)  # lists the skeleton's joints


def test_track_without_keypoints_is_a_one_line_solver_error(capture: synthetic.SyntheticCapture) -> None:
    empty = capture.clean.with_values(np.full_like(capture.clean.xy, np.nan), np.full_like(capture.clean.score, np.nan))
    with pytest.raises(solver.SolverError) as err:
        solver.fit(empty, capture.motion.skeleton, camera=capture.camera)
    _one_line(err)


def test_every_solve_of_a_fit_is_exported(fitted: solver.FitResult) -> None:
    """The fit's compiled solves run from stored programs (`solver.cache`), none falls back to plain jit: a new
    process then loads them instead of tracing optimistix again."""
    from solver.solve import _CACHE

    used = {"independent", "costs", "track", "linearize", "contact_points"}
    called = set()
    for solves in _CACHE.values():
        for name in used:
            fn = getattr(solves, name)
            if fn.signatures:
                called.add(name)
            assert fn.unexported == [], f"{name} could not be exported"
    assert called == used


def test_fits_from_two_threads_both_finish_with_the_single_thread_result(
    capture: synthetic.SyntheticCapture, fitted: solver.FitResult
) -> None:
    """Two threads calling `solver.fit` at once (a GUI, a batch script) both return, each with the same motion as
    the fit made alone: without the fit's lock the compiled solves hung when run concurrently."""
    import threading

    results: list[solver.FitResult] = []

    def run() -> None:
        results.append(solver.fit(capture.clean, capture.motion.skeleton, camera=capture.camera, config=PROJECTED))

    threads = [threading.Thread(target=run, daemon=True) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert not any(t.is_alive() for t in threads), "concurrent fits did not finish"
    assert len(results) == 2
    for res in results:
        np.testing.assert_allclose(res.motion.values, fitted.motion.values, atol=1e-6)


def test_a_fit_leaves_blas_alone_and_configure_runs_it_on_one_thread(
    capture: synthetic.SyntheticCapture, fitted: solver.FitResult, monkeypatch
) -> None:
    """A library call changes no process-wide setting: inside a fit every BLAS library runs the threads it had (as
    seen from within the sequence solve's banded Cholesky); after `solver.configure` every one of them, SciPy's
    included, runs one thread there (twice as fast as two on this machine), and the motion is the one fitted
    before."""
    import importlib

    import scipy.linalg  # noqa: F401 - SciPy's BLAS loaded, as in any fit
    from threadpoolctl import threadpool_info

    from solver import runtime

    def counts() -> dict[str, int]:
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    sequence = importlib.import_module("solver.sequence")
    real = sequence.solveh_banded
    seen: list[dict[str, int]] = []

    def spy(*args, **kwargs):
        seen.append(counts())
        return real(*args, **kwargs)

    monkeypatch.setattr(sequence, "solveh_banded", spy)
    before = counts()
    solver.fit(capture.clean, capture.motion.skeleton, camera=capture.camera, config=PROJECTED)
    assert seen and all(inside == before for inside in seen)
    seen.clear()
    try:
        runtime.configure(cache=False, blas_threads=1)
        result = solver.fit(capture.clean, capture.motion.skeleton, camera=capture.camera, config=PROJECTED)
    finally:
        for limit in runtime._BLAS_LIMIT:
            limit.restore_original_limits()
        runtime._BLAS_LIMIT.clear()
    assert seen, "the sequence solve ran no banded solve"
    for inside in seen:
        assert set(inside) == set(before)  # every BLAS library, SciPy's included
        assert set(inside.values()) == {1}
    assert counts() == before
    np.testing.assert_allclose(result.motion.values, fitted.motion.values, atol=1e-6)


@pytest.mark.parametrize(("usable", "count"), [(100, 16), (1000, 176), (40, 16), (5, 5), (130, 16), (150, 32)])
def test_keyframes_fill_whole_batches_and_span_the_clip(usable: int, count: int) -> None:
    """About one keyframe every KEY_STEP frames, rounded to whole multi-start batches, first and last included."""
    from solver.keyframes import KEY_BATCH, KEY_STEP, keyframes

    frames = np.arange(usable) * 2 + 3  # usable frame indices need not be contiguous
    keys = keyframes(frames)
    assert keys.size == count
    assert keys[0] == frames[0] and keys[-1] == frames[-1] and np.all(np.diff(keys) > 0)
    assert np.isin(keys, frames).all()
    gaps = np.diff(np.searchsorted(frames, keys))
    assert gaps.max() - gaps.min() <= 1  # evenly spread
    if usable >= KEY_BATCH:
        assert keys.size % KEY_BATCH == 0
    if usable >= KEY_BATCH * KEY_STEP:  # (shorter clips get one batch: keyframes closer together)
        assert abs(usable / keys.size - KEY_STEP) <= KEY_STEP / 2


def test_focal_samples_resolved_from_their_facing_match_every_facing_tried_again(capture) -> None:
    """Where the focal length is estimated, the keyframes the search sampled are solved once at the estimate, from
    their best facing at the search's middle focal length (`fit._resolve_facings`), instead of from eight facings
    again (`fit.best_of_starts`): both give the same poses on most keyframes (median within 2 mm) and fit the image
    as well on every one, near the truth."""
    from dataclasses import replace

    from solver.batches import observed
    from solver.fit import PROVISIONAL_R, solves_for
    from solver.focal import FocalEstimate
    from solver.keyframes import best_of_starts, keyframes, resolve_facings
    from solver.target import target

    config = solver.FitConfig()
    _, model = target(capture.motion.skeleton, capture.layout, None, config)
    obj, solves = solves_for(model, config, capture.layout.name)
    track = capture.clean
    kp, torso = (
        model.kp_index,
        [track.layout.index(k) for k in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")],
    )
    xy, w = np.nan_to_num(track.xy[:, kp]), np.clip(np.nan_to_num(track.score[:, kp]), 0.0, 1.0)
    obs = observed(xy, w, obj.num_bones)
    keys = keyframes(np.arange(track.num_frames))
    camera = replace(capture.camera, R_cam_world=PROVISIONAL_R, t_cam_world=np.zeros(3))
    middle = replace(camera, fx=0.7 * camera.fx, fy=0.7 * camera.fy)  # the search's middle: not the estimate
    x_mid, r_mid = best_of_starts(solves, model, middle, obs[keys], track.xy[keys][:, torso], obj.dim)
    estimate = FocalEstimate(camera, False, keys, x_mid, r_mid, middle.fx)
    x_once, r_once = resolve_facings(solves, estimate, camera, obs, obj.dim)
    x_all, r_all = best_of_starts(solves, model, camera, obs[keys], track.xy[keys][:, torso], obj.dim)

    def points(x: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(obj.keypoints_world(np.asarray(a, np.float32), np.asarray(b, np.float32)))
                         for a, b in zip(x, r, strict=True)])  # fmt: skip

    once, every = points(x_once, r_once), points(x_all, r_all)
    height = 1.75 / bvh.guess_units(capture.motion).metres_per_unit  # skeleton units per 1.75 m
    gap_mm = 1750.0 * np.linalg.norm(once - every, axis=-1).mean(axis=1) / height
    # most keyframes land on the same pose; one whose limb has two depth sides that fit the image alike may land on
    # either (float32 rounding picks, which differs between CPUs), so every frame is held to fitting the image as
    # well as the eight facings do
    assert np.median(gap_mm) < 2.0, gap_mm.round(1)
    seen = track.xy[keys][:, kp]

    def reprojection_px(points_world: np.ndarray) -> np.ndarray:
        return np.nanmean(np.linalg.norm(camera.project(points_world) - seen, axis=-1), axis=1)

    assert np.all(reprojection_px(once) <= reprojection_px(every) + 0.1), (
        reprojection_px(once),
        reprojection_px(every),
    )
    # and near the truth, compared in the camera's frame (the fit's provisional world is the camera's, turned)
    cam = capture.camera
    truth = capture.points_world[keys] @ cam.R_cam_world.T + cam.t_cam_world
    error_mm = 1750.0 * np.linalg.norm(once @ PROVISIONAL_R.T - truth, axis=-1).mean() / height
    assert error_mm < 20.0, error_mm


def test_skeletons_that_differ_only_in_lengths_share_one_compiled_program(capture) -> None:
    """The built-in skeleton at two statures (`FitConfig.height`, as a subject's measured proportions differ too):
    one compiled program (`solver.solve.Compiled`), each run with its own lengths: the compiled data costs of the
    same poses equal each skeleton's uncompiled objective (its lengths as constants), and differ between the two."""
    import jax.numpy as jnp

    from solver.batches import observed
    from solver.fit import solves_for
    from solver.objective_inputs import FrameData, camera_arrays
    from solver.target import target

    track = capture.clean
    frames = np.arange(4)
    costs = {}
    compiled = set()
    for height in (1.6, 1.9):
        config = solver.FitConfig(height=height)
        _, model = target(capture.motion, track.layout, None, config)
        obj, solves = solves_for(model, config, track.layout.name)
        compiled.add(id(solves.compiled))
        xy = np.nan_to_num(track.xy[frames][:, model.kp_index]).astype(np.float32)
        obs = observed(xy, np.ones(xy.shape[:2], np.float32), obj.num_bones)
        x = np.zeros((frames.size, obj.dim), np.float32)
        x[:, :3] = capture.motion.world_positions()[frames, 0]  # the truth's root: in front of the camera
        anchor = np.broadcast_to(np.eye(3, dtype=np.float32), (frames.size, 3, 3)).copy()
        cam = camera_arrays(capture.camera)
        got = np.asarray(solves.costs(jnp.asarray(x), jnp.asarray(anchor), obs, cam))
        direct = []
        for i in range(frames.size):
            x_i, a_i = jnp.asarray(x[i]), jnp.asarray(anchor[i])
            direct.append(float(obj.data_cost(x_i, FrameData(obs[i], a_i, x_i, jnp.zeros(obj.dim)), cam)))
        np.testing.assert_allclose(got, direct, rtol=1e-4)
        costs[height] = got
    assert len(compiled) == 1
    assert not np.allclose(costs[1.6], costs[1.9], rtol=1e-3)
