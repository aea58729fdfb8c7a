"""`monocap eval`: a file against itself, displaced and rotated copies, other skeletons, reprojection, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import COCO17, Camera, Track2D


def animated(frames: int = 16, seed: int = 2) -> bvh.Motion:
    """The default skeleton moving smoothly (metres): every joint swings, the root walks along +Z."""
    sk = bvh.default_skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / frames
    amp, phase = rng.uniform(-0.4, 0.4, (1, sk.num_joints, 3)), rng.uniform(0, 6.3, (1, sk.num_joints, 3))
    rot = axis_angle_to_matrix(amp * np.sin(2 * np.pi * t + phase))
    root = np.stack([np.zeros(frames), np.full(frames, 0.93), 0.03 * np.arange(frames)], axis=1)
    return bvh.Motion.from_rotations(sk, root, rot, 1 / 30)


def with_root(motion: bvh.Motion, root_positions: np.ndarray, root_rotations: np.ndarray | None = None) -> bvh.Motion:
    rot = np.array(motion.local_rotations())
    if root_rotations is not None:
        rot[:, 0] = root_rotations
    return bvh.Motion.from_rotations(motion.skeleton, root_positions, rot, motion.frame_time)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("eval")
    motion = animated()
    bvh.dump(motion, folder / "truth.bvh")
    return folder, motion


def report(cli, *args):
    code, out, err = cli("eval", *args, "--json")
    assert code == 0, err
    return json.loads(out)


def test_a_file_against_itself_is_exactly_zero(cli, files):
    folder, _ = files
    r = report(cli, folder / "truth.bvh", folder / "truth.bvh")
    assert (r["mpjpe"], r["pa_mpjpe"], r["accel_error"]) == (0.0, 0.0, 0.0)
    assert set(r["per_joint"].values()) == {0.0} and r["units"] == "mm"
    code, out, _ = cli("eval", folder / "truth.bvh", folder / "truth.bvh")
    assert code == 0 and "MPJPE" in out and "PA-MPJPE" in out and "LeftForeArm" in out


def test_a_translated_copy_is_off_by_the_translation(cli, files):
    folder, motion = files
    d = np.array([0.12, 0.0, -0.05])  # metres: |d| = 130 mm
    values = np.array(motion.values)
    values[:, motion.skeleton.position_columns[0]] += d
    bvh.dump(bvh.Motion(motion.skeleton, motion.frame_time, values), folder / "moved.bvh")
    r = report(cli, folder / "moved.bvh", folder / "truth.bvh")
    assert r["mpjpe"] == pytest.approx(130.0, rel=1e-6)
    assert all(v == pytest.approx(130.0, rel=1e-6) for v in r["per_joint"].values())
    assert r["pa_mpjpe"] == pytest.approx(0.0, abs=1e-4)
    code, out, _ = cli("eval", folder / "moved.bvh", folder / "truth.bvh")
    assert code == 0 and "130.00 mm" in out


def test_a_copy_rotated_about_the_vertical(cli, files):
    folder, motion = files
    angle = np.radians(40.0)
    c, s = np.cos(angle), np.sin(angle)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    rotated = with_root(motion, motion.local_translations()[:, 0] @ ry.T, ry @ motion.local_rotations()[:, 0])
    bvh.dump(rotated, folder / "rotated.bvh")
    x = bvh.load(folder / "truth.bvh").world_positions()
    expected = 1000 * np.linalg.norm(x @ ry.T - x, axis=-1).mean()
    r = report(cli, folder / "rotated.bvh", folder / "truth.bvh")
    assert r["mpjpe"] == pytest.approx(expected, rel=1e-5)
    assert r["pa_mpjpe"] == pytest.approx(0.0, abs=1e-3)


def test_other_skeleton_names_are_compared_through_name_rules(cli, files):
    folder, motion = files
    asf = {"LeftUpLeg": "lfemur", "LeftLeg": "ltibia", "LeftFoot": "lfoot", "RightUpLeg": "rfemur"}
    asf |= {"RightLeg": "rtibia", "RightFoot": "rfoot", "LeftArm": "lhumerus", "LeftForeArm": "lradius"}
    asf |= {"LeftHand": "lhand", "RightArm": "rhumerus", "RightForeArm": "rradius", "RightHand": "rhand"}
    sk = motion.skeleton
    other = bvh.Skeleton([asf.get(n, n) for n in sk.names], sk.parents, sk.offsets, sk.channels, sk.end_sites)
    values = np.array(motion.values)
    values[:, sk.position_columns[0, 1]] += 0.025
    bvh.dump(bvh.Motion(other, motion.frame_time, values), folder / "asf.bvh")
    r = report(cli, folder / "asf.bvh", folder / "truth.bvh")
    assert r["method"] == "keypoints:halpe26" and "left_knee" in r["joints"]
    assert r["mpjpe"] == pytest.approx(25.0, rel=1e-6)
    r = report(cli, folder / "asf.bvh", folder / "truth.bvh", "--joints", "left_knee,right_wrist")
    assert r["joints"] == ["left_knee", "right_wrist"] and r["mpjpe"] == pytest.approx(25.0, rel=1e-6)


def test_reprojection_rmse_of_a_known_pixel_offset(cli, files, tmp_path):
    from capture.keypoint_files import write_keypoints

    folder, motion = files
    camera = Camera.from_fov(640, 480, 60).look_at((1.0, 1.2, -3.0), (0.0, 1.0, 0.3))
    camera.save(tmp_path / "camera.json")
    # COCO limb keypoints are the joints themselves on the default skeleton; the face is left missing.
    limbs = {"shoulder": "Arm", "elbow": "ForeArm", "wrist": "Hand", "hip": "UpLeg", "knee": "Leg", "ankle": "Foot"}
    xy = np.full((motion.num_frames, COCO17.num_keypoints, 2), np.nan)
    pos = motion.world_positions()
    for side in ("left", "right"):
        for point, joint in limbs.items():
            j = motion.skeleton.index(side.capitalize() + joint)
            xy[:, COCO17.index(f"{side}_{point}")] = camera.project(pos[:, j]) + np.array([6.0, -8.0])
    track = Track2D(COCO17, xy, np.where(np.isfinite(xy[..., 0]), 0.9, np.nan), 30.0, 640, 480)
    write_keypoints(track, tmp_path / "k.csv")
    args = (folder / "truth.bvh", folder / "truth.bvh", "--camera", tmp_path / "camera.json", "--keypoints")
    r = report(cli, *args, tmp_path / "k.csv")
    assert r["reprojection_rmse_px"] == pytest.approx(10.0, rel=1e-6)
    assert r["reprojection"]["keypoints_used"] == 12 * motion.num_frames
    code, out, _ = cli("eval", *args, tmp_path / "k.csv")
    assert code == 0 and "reprojection RMSE" in out and "10.00 px" in out


def test_user_errors_are_one_line(cli, files, tmp_path):
    folder, _ = files
    code, _, err = cli("eval", folder / "truth.bvh", folder / "truth.bvh", "--joints", "Nope")
    assert code == 2 and err.startswith("monocap: error:") and "Nope" in err and err.count("\n") == 1
    code, _, err = cli("eval", folder / "truth.bvh", folder / "truth.bvh", "--camera", tmp_path / "c.json")
    assert code == 2 and "--keypoints" in err
    code, _, err = cli("eval", folder / "truth.bvh", tmp_path / "missing.bvh")
    assert code == 2 and err.startswith("monocap: error:")


def test_a_real_file_against_itself_and_a_shifted_copy(cli, tmp_path):
    path = require(SHARED_BVH / "bvhtoolbox_sample" / "walk01.bvh")
    motion = bvh.load(path).slice(0, 30)
    assert bvh.guess_units(motion).unit == "cm"
    bvh.dump(motion, tmp_path / "walk.bvh")
    values = np.array(motion.values)
    values[:, motion.skeleton.position_columns[0, 0]] += 3.0  # 3 cm along x
    bvh.dump(bvh.Motion(motion.skeleton, motion.frame_time, values), tmp_path / "shifted.bvh")
    assert report(cli, tmp_path / "walk.bvh", tmp_path / "walk.bvh")["mpjpe"] == 0.0
    r = report(cli, tmp_path / "shifted.bvh", tmp_path / "walk.bvh")
    assert r["mpjpe"] == pytest.approx(30.0, rel=1e-6) and r["units"] == "mm"


def test_an_explicit_joint_map_file(cli, files, tmp_path):
    folder, motion = files
    sk = motion.skeleton
    other = bvh.Skeleton([f"j{i}" for i in range(sk.num_joints)], sk.parents, sk.offsets, sk.channels, sk.end_sites)
    values = np.array(motion.values)
    values[:, sk.position_columns[0, 2]] += 0.07
    bvh.dump(bvh.Motion(other, motion.frame_time, values), tmp_path / "odd.bvh")
    code, _, err = cli("eval", tmp_path / "odd.bvh", folder / "truth.bvh")
    assert code == 2 and "joint map" in err
    (tmp_path / "map.toml").write_text(f'j{sk.index("LeftLeg")} = "LeftLeg"\nj4 = "{sk.names[4]}"\n')
    r = report(cli, tmp_path / "odd.bvh", folder / "truth.bvh", "--map", tmp_path / "map.toml")
    assert r["method"] == "map" and r["mpjpe"] == pytest.approx(70.0, rel=1e-6)
    (tmp_path / "bad.toml").write_text("j1 = 3\n")
    code, _, err = cli("eval", tmp_path / "odd.bvh", folder / "truth.bvh", "--map", tmp_path / "bad.toml")
    assert code == 2 and "bad.toml" in err and err.count("\n") == 1


def test_foot_slide_where_the_truths_feet_stand(cli, tmp_path):
    """Arm raises (feet still) against a copy drifting 2 mm a frame sideways: the feet slide 2 mm a frame."""
    import synthetic

    truth = synthetic.builtin_motion("arm_raises", duration=1.0, fps=30.0)
    values = np.array(truth.values)
    values[:, truth.skeleton.position_columns[0][0]] += 0.002 * np.arange(truth.num_frames)
    bvh.dump(truth, tmp_path / "truth.bvh")
    bvh.dump(bvh.Motion(truth.skeleton, truth.frame_time, values), tmp_path / "drift.bvh")
    r = report(cli, tmp_path / "drift.bvh", tmp_path / "truth.bvh")
    assert r["foot_slide"] == pytest.approx(2.0, rel=1e-6) and r["truth_foot_slide"] == pytest.approx(0.0, abs=1e-9)
    code, out, _ = cli("eval", tmp_path / "drift.bvh", tmp_path / "truth.bvh")
    assert code == 0 and "foot slide" in out and "2.00 mm/frame" in out


def test_joints_by_anatomical_names_as_plot_takes_them(cli, files):
    """Issue 26.5: `eval --joints LeftKnee` failed where `plot --joints LeftKnee` works."""
    folder, motion = files
    d = np.array([0.0, 0.0, 0.04])
    values = np.array(motion.values)
    values[:, motion.skeleton.position_columns[0]] += d
    bvh.dump(bvh.Motion(motion.skeleton, motion.frame_time, values), folder / "shifted.bvh")
    r = report(cli, folder / "shifted.bvh", folder / "truth.bvh", "--joints", "LeftKnee,right_elbow,Head")
    assert r["joints"] == ["LeftLeg", "RightForeArm", "Head"] and r["mpjpe"] == pytest.approx(40.0, rel=1e-6)
    # other skeletons are compared on keypoints: LeftKnee is left_knee there
    sk = motion.skeleton
    asf = {"LeftLeg": "ltibia", "RightForeArm": "rradius", "LeftUpLeg": "lfemur", "RightUpLeg": "rfemur"}
    other = bvh.Skeleton([asf.get(n, n) for n in sk.names], sk.parents, sk.offsets, sk.channels, sk.end_sites)
    bvh.dump(bvh.Motion(other, motion.frame_time, values), folder / "asf_shifted.bvh")
    r = report(cli, folder / "asf_shifted.bvh", folder / "truth.bvh", "--joints", "LeftKnee,RightElbow")
    assert r["method"].startswith("keypoints:") and r["joints"] == ["left_knee", "right_elbow"]
    assert r["mpjpe"] == pytest.approx(40.0, rel=1e-6)


def _keypoints_and_camera(motion, tmp_path, width, height):
    from capture.keypoint_files import write_keypoints

    camera = Camera.from_fov(width, height, 60).look_at((1.0, 1.2, -3.0), (0.0, 1.0, 0.3))
    pos = motion.world_positions()
    xy = np.full((motion.num_frames, COCO17.num_keypoints, 2), np.nan)
    for side in ("left", "right"):
        for point, joint in {"knee": "Leg", "ankle": "Foot", "wrist": "Hand"}.items():
            xy[:, COCO17.index(f"{side}_{point}")] = camera.project(
                pos[:, motion.skeleton.index(side.capitalize() + joint)]
            )
    track = Track2D(COCO17, xy, np.where(np.isfinite(xy[..., 0]), 0.9, np.nan), 30.0, width, height)
    write_keypoints(track, tmp_path / "k.csv")
    return camera


def test_a_camera_of_another_image_size(cli, files, tmp_path):
    """Issue 26.8: a camera of another image size gave a 541 px RMSE. Another aspect ratio is a one-line error; the
    same aspect ratio is rescaled (as `monocap fit` does) and says so."""
    folder, motion = files
    camera = _keypoints_and_camera(motion, tmp_path, 640, 480)  # the keypoints are exact projections: RMSE 0
    args = (folder / "truth.bvh", folder / "truth.bvh", "--keypoints", tmp_path / "k.csv", "--camera")
    camera.with_image_size(1280, 720).save(tmp_path / "wide.json")
    code, _, err = cli("eval", *args, tmp_path / "wide.json")
    assert code == 2 and err.count("\n") == 1 and err.startswith("monocap: error: the camera is 1280x720")
    assert "640x480 (another aspect ratio)" in err
    camera.with_image_size(1280, 960).save(tmp_path / "double.json")
    code, out, err = cli("eval", *args, tmp_path / "double.json", "--json")
    assert code == 0, err
    assert json.loads(out)["reprojection_rmse_px"] == pytest.approx(0.0, abs=1e-6)
    assert "rescaled to the keypoints' size" in err
