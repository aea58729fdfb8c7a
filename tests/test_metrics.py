"""Evaluation metrics: analytic cases, an independent Procrustes by optimisation, and motion comparisons."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import bvh
import synthetic
from bvh.rotations import axis_angle_to_matrix
from capture import Camera
from synthetic import (
    SyntheticError,
    acceleration_error,
    builtin_motion,
    compare_motions,
    contact_slide,
    mean_acceleration,
    mpjpe,
    mpjpe_per_frame,
    mpjpe_per_joint,
    pa_mpjpe,
    procrustes_align,
    reprojection_rmse,
)

ASF_NAMES = {
    "LeftUpLeg": "lfemur",
    "LeftLeg": "ltibia",
    "LeftFoot": "lfoot",
    "LeftToeBase": "ltoes",
    "RightUpLeg": "rfemur",
    "RightLeg": "rtibia",
    "RightFoot": "rfoot",
    "RightToeBase": "rtoes",
    "LeftShoulder": "lclavicle",
    "LeftArm": "lhumerus",
    "LeftForeArm": "lradius",
    "LeftHand": "lhand",
    "RightShoulder": "rclavicle",
    "RightArm": "rhumerus",
    "RightForeArm": "rradius",
    "RightHand": "rhand",
    "Hips": "root",
    "Spine": "lowerback",
    "Spine1": "upperback",
    "Neck": "LowerNeck",
    "Head": "head",
}


def animated(frames: int = 20, seed: int = 0) -> bvh.Motion:
    """The default skeleton moving smoothly: every joint swings, the root walks along +Z."""
    sk = bvh.default_skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / frames
    amp, phase = rng.uniform(-0.4, 0.4, (1, sk.num_joints, 3)), rng.uniform(0, 6.3, (1, sk.num_joints, 3))
    rot = axis_angle_to_matrix(amp * np.sin(2 * np.pi * t + phase))
    root = np.stack([0.05 * np.sin(np.arange(frames) / 3), np.full(frames, 0.93), 0.03 * np.arange(frames)], axis=1)
    return bvh.Motion.from_rotations(sk, root, rot, 1 / 30)


def translated(motion: bvh.Motion, d: np.ndarray) -> bvh.Motion:
    values = np.array(motion.values)
    cols = motion.skeleton.position_columns[0]
    values[:, cols] += d
    return bvh.Motion(motion.skeleton, motion.frame_time, values)


def rotated_about_y(motion: bvh.Motion, angle: float) -> bvh.Motion:
    c, s = np.cos(angle), np.sin(angle)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    rot = np.array(motion.local_rotations())
    rot[:, 0] = ry @ rot[:, 0]
    root = motion.local_translations()[:, 0] @ ry.T
    return bvh.Motion.from_rotations(motion.skeleton, root, rot, motion.frame_time)


def renamed(motion: bvh.Motion, names: dict[str, str], scale: float = 1.0) -> bvh.Motion:
    sk = motion.skeleton
    new = bvh.Skeleton(tuple(names.get(n, n) for n in sk.names), sk.parents, sk.offsets, sk.channels, sk.end_sites)
    new = new.scaled(scale)
    values = np.array(motion.values)
    pos_cols = sk.position_columns[sk.position_columns >= 0]
    values[:, pos_cols] *= scale
    return bvh.Motion(new, motion.frame_time, values)


def random_points(frames: int = 6, points: int = 9, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(frames, points, 3))


# --- point metrics ----------------------------------------------------------------------------------------------
def test_mpjpe_of_a_constant_shift_is_its_length():
    truth = random_points()
    d = np.array([0.3, -0.4, 1.2])
    assert mpjpe(truth + d, truth) == pytest.approx(1.3)
    np.testing.assert_allclose(mpjpe_per_joint(truth + d, truth), 1.3)
    np.testing.assert_allclose(mpjpe_per_frame(truth + d, truth), 1.3)
    assert mpjpe(truth, truth) == 0.0


def test_mpjpe_ignores_missing_points():
    truth = random_points()
    pred = truth + np.random.default_rng(3).normal(size=truth.shape)
    pred[0, 2] = np.nan
    truth2 = truth.copy()
    truth2[4, 5, 1] = np.nan
    dist = np.sqrt(((pred - truth2) ** 2).sum(-1))
    keep = np.ones(dist.shape, bool)
    keep[0, 2] = keep[4, 5] = False
    assert mpjpe(pred, truth2) == pytest.approx(dist[keep].mean())
    per_joint = mpjpe_per_joint(pred, truth2)
    assert per_joint[2] == pytest.approx(dist[1:, 2].mean())
    pred_all_missing = pred.copy()
    pred_all_missing[:, 3] = np.nan
    assert np.isnan(mpjpe_per_joint(pred_all_missing, truth)[3])


def test_pa_mpjpe_removes_a_similarity_transform():
    truth = random_points()
    r = axis_angle_to_matrix(np.array([0.4, -1.1, 0.7]))
    pred = 2.5 * truth @ r.T + np.array([1.0, -2.0, 3.0])
    assert mpjpe(pred, truth) > 1.0
    assert pa_mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(procrustes_align(pred, truth), truth, atol=1e-9)


def test_pa_mpjpe_excludes_reflections():
    truth = random_points(frames=1, points=12)
    mirrored = truth * np.array([-1.0, 1.0, 1.0])
    assert pa_mpjpe(mirrored, truth) > 0.1


def test_procrustes_matches_a_numerical_optimum():
    truth = random_points(frames=1, points=10, seed=5)
    pred = truth @ axis_angle_to_matrix(np.array([0.2, 0.5, -0.3])).T * 0.7
    pred += np.random.default_rng(6).normal(scale=0.2, size=pred.shape)

    def cost(x):
        aligned = np.exp(x[6]) * pred[0] @ axis_angle_to_matrix(x[:3]).T + x[3:6]
        return ((aligned - truth[0]) ** 2).sum()

    best = minimize(cost, np.zeros(7), method="BFGS", options={"gtol": 1e-10})
    aligned = procrustes_align(pred, truth)
    assert ((aligned[0] - truth[0]) ** 2).sum() == pytest.approx(best.fun, rel=1e-6)


def test_pa_mpjpe_skips_frames_with_too_few_points():
    truth = random_points(frames=2, points=4)
    pred = truth.copy()
    pred[0, :2] = np.nan  # two points left in frame 0: cannot align
    assert np.all(np.isnan(procrustes_align(pred, truth)[0]))
    assert pa_mpjpe(pred, truth) == pytest.approx(0.0, abs=1e-9)


def test_acceleration_of_a_parabola():
    frames = 10
    truth = random_points(frames=frames)
    c = np.array([0.0, 3.0, 4.0])
    t = np.arange(frames)[:, None, None]
    pred = truth + 0.5 * c * t**2  # second difference: exactly c every frame
    assert acceleration_error(pred, truth) == pytest.approx(5.0)
    assert acceleration_error(pred, truth, fps=30) == pytest.approx(5.0 * 900)
    assert mean_acceleration(0.5 * c * t**2 * np.ones((1, 4, 1))) == pytest.approx(5.0)
    linear = np.arange(frames)[:, None, None] * np.ones((1, 3, 3))
    assert mean_acceleration(linear) == pytest.approx(0.0)


def test_contact_slide_is_the_predictions_speed_where_the_truth_stands():
    truth = np.zeros((20, 2, 3))
    truth[10:, 0, 0] = 5.0 * np.arange(1, 11)  # point 0 walks off at frame 10; point 1 stands throughout
    drift = np.zeros((20, 2, 3))
    drift[..., 2] = 2.0 * np.arange(20)[:, None]  # the prediction drifts 2 units a frame
    assert contact_slide(truth + drift, truth, still=1.0) == pytest.approx(2.0)
    assert contact_slide(truth, truth, still=1.0) == 0.0
    walking = truth + drift
    walking[10:, 0, 0] += 100.0  # what the prediction does where the truth moves does not count
    assert contact_slide(walking, truth, still=1.0) == pytest.approx(2.0)
    assert np.isnan(contact_slide(truth[:, :1] + 1.0, truth[:, :1] + 9.0 * np.arange(20)[:, None, None], still=1.0))


def test_compare_reports_each_motions_jitter_as_wham_defines_it():
    """A body held still (arm raises' first frame, repeated) has no jitter; the same body carried along x(t) = a t^3
    (metres, as the built-in skeleton's file unit) has the path's constant jerk 6a at every point: 0.6 a in
    10 m/s^3."""
    arm = builtin_motion("arm_raises", duration=1.0, fps=30.0)
    still = bvh.Motion(arm.skeleton, arm.frame_time, np.repeat(np.asarray(arm.values)[:1], arm.num_frames, axis=0))
    a = 2.0
    t = np.arange(arm.num_frames)[:, None] * arm.frame_time
    moving = translated(still, np.array([a, 0.0, 0.0]) * t**3)
    c = compare_motions(moving, still)
    assert c.units == "mm"
    assert c.jitter == pytest.approx(0.6 * a, rel=1e-6) and c.truth_jitter == pytest.approx(0.0, abs=1e-9)


def test_compare_reports_how_far_the_feet_slide_where_the_truths_stand():
    """Arm raises (`builtin_motion`: the feet never move) against the same motion drifting 3 mm a frame sideways:
    the feet slide exactly 3 mm a frame where the truth's stand, compared by joint names or, for renamed joints,
    through keypoints; not at all against itself; NaN when the ankles are not compared."""
    truth = builtin_motion("arm_raises", duration=1.0, fps=30.0)
    frames = np.arange(truth.num_frames)[:, None]
    drifting = translated(truth, np.array([0.003, 0.0, 0.0]) * frames)
    for other, method in ((drifting, "names"), (renamed(drifting, ASF_NAMES), "keypoints:halpe26")):
        c = compare_motions(other, truth)
        assert c.method == method
        assert c.foot_slide == pytest.approx(3.0) and c.truth_foot_slide == pytest.approx(0.0, abs=1e-9)
    assert compare_motions(truth, truth).foot_slide == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(compare_motions(truth, truth, joints=["Head"]).foot_slide)


def test_reprojection_rmse_of_a_known_pixel_offset():
    cam = Camera.from_fov(640, 480, 60).look_at((0, 1, 4), (0, 1, 0))
    pts = random_points(frames=3, points=5) * 0.3 + np.array([0, 1, 0])
    xy = cam.project(pts) + np.array([3.0, 4.0])
    assert reprojection_rmse(pts, cam, xy) == pytest.approx(5.0)
    xy2 = xy.copy()
    xy2[0, 0] += 100.0
    valid = np.ones((3, 5), bool)
    valid[0, 0] = False
    assert reprojection_rmse(pts, cam, xy2, valid) == pytest.approx(5.0)
    xy2[1, 1] = np.nan
    assert reprojection_rmse(pts, cam, xy2, valid) == pytest.approx(5.0)


def test_shape_mismatch_is_a_synthetic_error():
    with pytest.raises(SyntheticError, match="shapes"):
        mpjpe(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)))


# --- motions ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def motion() -> bvh.Motion:
    return animated()


def test_compare_a_motion_with_itself_is_zero(motion):
    c = compare_motions(motion, motion)
    assert (c.mpjpe, c.pa_mpjpe, c.accel_error) == (0.0, 0.0, 0.0)
    assert c.units == "mm" and c.method == "names" and c.frames == motion.num_frames
    assert c.joints == motion.skeleton.names and not c.notes
    assert c.result_accel == c.truth_accel > 0


def test_compare_a_translated_copy(motion):
    d = np.array([0.1, -0.02, 0.05])
    c = compare_motions(translated(motion, d), motion)
    assert c.mpjpe == pytest.approx(1000 * np.linalg.norm(d))
    assert all(v == pytest.approx(1000 * np.linalg.norm(d)) for v in c.per_joint.values())
    assert c.pa_mpjpe == pytest.approx(0.0, abs=1e-6)
    assert c.accel_error == pytest.approx(0.0, abs=1e-6)


def test_compare_a_copy_rotated_about_the_vertical(motion):
    angle = np.radians(30)
    other = rotated_about_y(motion, angle)
    x = motion.world_positions()
    c, s = np.cos(angle), np.sin(angle)
    x_rot = np.stack([c * x[..., 0] + s * x[..., 2], x[..., 1], -s * x[..., 0] + c * x[..., 2]], axis=-1)
    expected = 1000 * np.sqrt(((x_rot - x) ** 2).sum(-1)).mean()
    cmp = compare_motions(other, motion)
    assert cmp.mpjpe == pytest.approx(expected, rel=1e-9)
    assert cmp.pa_mpjpe == pytest.approx(0.0, abs=1e-6)


def test_compare_a_joint_subset(motion):
    d = np.array([0.0, 0.0, 0.2])
    c = compare_motions(translated(motion, d), motion, joints=["LeftLeg", "Head"])
    assert c.joints == ("LeftLeg", "Head") and c.mpjpe == pytest.approx(200.0)
    with pytest.raises(SyntheticError, match="unknown joints Nope"):
        compare_motions(motion, motion, joints=["Nope"])


def test_compare_different_skeletons_through_name_rules(motion):
    d = np.array([0.0, 0.03, -0.04])
    asf = renamed(translated(motion, d), ASF_NAMES)
    c = compare_motions(asf, motion)
    assert c.method == "keypoints:halpe26"
    assert {"left_knee", "right_wrist", "nose", "left_heel"} <= set(c.joints)
    assert c.mpjpe == pytest.approx(50.0)
    assert c.pa_mpjpe == pytest.approx(0.0, abs=1e-6)
    assert compare_motions(renamed(motion, ASF_NAMES), motion).mpjpe == pytest.approx(0.0, abs=1e-9)


def test_compare_converts_units_and_says_so(motion):
    d = np.array([0.02, 0.0, 0.0])
    cm = renamed(translated(motion, d), ASF_NAMES, scale=100.0)
    assert bvh.guess_units(cm).unit == "cm"
    c = compare_motions(cm, motion)
    assert c.units == "mm" and c.mpjpe == pytest.approx(20.0)
    assert any("units differ" in n and "cm" in n for n in c.notes)


def test_compare_an_explicit_joint_map(motion):
    asf = renamed(translated(motion, np.array([0.0, 0.1, 0.0])), ASF_NAMES)
    c = compare_motions(asf, motion, joint_map={"ltibia": "LeftLeg", "head": "Head"})
    assert c.method == "map" and c.joints == ("ltibia", "head") and c.mpjpe == pytest.approx(100.0)
    with pytest.raises(SyntheticError, match="absent"):
        compare_motions(asf, motion, joint_map={"LeftLeg": "LeftLeg"})


def test_compare_different_frame_counts_uses_the_prefix(motion):
    c = compare_motions(motion.slice(0, 12), motion)
    assert c.frames == 12 and c.mpjpe == 0.0
    assert any("first 12" in n for n in c.notes)


def test_unmappable_skeletons_are_a_synthetic_error(motion):
    sk = motion.skeleton
    odd = bvh.Skeleton(tuple(f"j{i}" for i in range(sk.num_joints)), sk.parents, sk.offsets, sk.channels)
    with pytest.raises(SyntheticError, match="explicit joint map"):
        compare_motions(bvh.Motion(odd, motion.frame_time, motion.values), motion)


def test_a_real_asf_named_file_against_a_cmu_named_copy():
    from conftest import SHARED_BVH, require

    motion = bvh.load(require(SHARED_BVH / "cmu_asf_names" / "cartwheel_clean.bvh")).slice(0, 20)
    limbs = [k for k in ASF_NAMES if k.startswith(("Left", "Right"))]
    cmu = {ASF_NAMES[k]: k for k in limbs} | {"pelvis": "Hips"}
    unit = bvh.guess_units(motion)
    d = np.zeros(3)
    d[1] = 2.0  # file units
    copy = renamed(translated(motion, d), cmu)
    assert set(copy.skeleton.names) != set(motion.skeleton.names)
    c = compare_motions(copy, motion)
    assert c.method == "keypoints:halpe26" and {"left_knee", "right_elbow", "left_ankle"} <= set(c.joints)
    assert c.units == "mm" and c.mpjpe == pytest.approx(2.0 * unit.metres_per_unit * 1000)
    assert c.pa_mpjpe == pytest.approx(0.0, abs=1e-6)


def test_jitter_of_a_cubic_path_is_its_constant_jerk_in_tens_of_metres_per_cubic_second() -> None:
    """x(t) = a t^3 has jerk 6a everywhere: WHAM's jitter (third difference times fps^3, in 10 m/s^3) is 0.6 a."""
    fps, a = 30.0, 2.5
    t = np.arange(40) / fps
    pts = np.zeros((40, 2, 3))
    pts[:, 0, 0] = a * t**3
    pts[:, 1, 1] = a * t**3  # a second point, along y
    assert synthetic.jitter(pts, fps) == pytest.approx(0.6 * a, rel=1e-9)
    assert synthetic.jitter(np.ones((40, 2, 3)), fps) == 0.0
    assert np.isnan(synthetic.jitter(pts[:3], fps))


def test_foot_sliding_counts_the_prediction_only_where_the_truths_foot_moves_under_a_centimetre() -> None:
    truth = np.zeros((5, 1, 3))
    truth[:, 0, 0] = [0.0, 0.0, 50.0, 100.0, 105.0]  # mm: still, moving 50, moving 50, moving 5 (still)
    pred = np.zeros((5, 1, 3))
    pred[:, 0, 0] = [0.0, 3.0, 40.0, 90.0, 92.0]  # slides 3 mm on the first still pair, 2 mm on the last
    assert synthetic.foot_sliding(pred, truth) == pytest.approx(2.5)


def test_clip_aligned_mpjpe_forgives_one_similarity_but_not_a_drift() -> None:
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(20, 6, 3))
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = 1.7 * truth @ rot.T + np.array([3.0, -1.0, 2.0])
    assert synthetic.clip_aligned_mpjpe(moved, truth) == pytest.approx(0.0, abs=1e-9)
    drift = moved + np.linspace(0, 1, 20)[:, None, None] * np.array([0.0, 0.0, 5.0])  # depth drifting over time
    assert synthetic.clip_aligned_mpjpe(drift, truth) > 0.5
    assert synthetic.pa_mpjpe(drift, truth) == pytest.approx(0.0, abs=1e-9)  # per frame it is forgiven
