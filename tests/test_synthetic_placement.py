"""Camera placement: by default every keypoint of every frame is inside the image; the azimuth, distance and
height mean what they say; keypoints leaving the image warn; a camera that sees nothing is an error."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import synthetic


@pytest.fixture(scope="module")
def walk():
    motion = synthetic.builtin_motion("walk", duration=3.0, fps=10.0)
    return motion, synthetic.default_joint_map(motion)


@pytest.mark.parametrize("name", synthetic.BUILTIN_MOTIONS)
@pytest.mark.parametrize("azimuth", [0.0, 45.0, 90.0, 180.0])
def test_default_camera_frames_the_whole_motion(name, azimuth):
    motion = synthetic.builtin_motion(name, duration=2.0, fps=8.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        capture = synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=azimuth, width=320, height=240),
        )
    xy = capture.clean.xy
    assert np.all(np.isfinite(xy))
    assert np.all((xy[..., 0] > 0.04 * 320) & (xy[..., 0] < 0.96 * 320))
    assert np.all((xy[..., 1] > 0.04 * 240) & (xy[..., 1] < 0.96 * 240))
    # and not absurdly far: the motion fills a fair share of the image in one direction
    span = np.nanmax(xy, axis=(0, 1)) - np.nanmin(xy, axis=(0, 1))
    assert max(span[0] / 320, span[1] / 240) > 0.6


def test_azimuth_distance_and_height(walk):
    motion, jm = walk
    frame = synthetic.subject_frame(motion, jm)
    np.testing.assert_allclose(frame.up, [0, 1, 0])
    np.testing.assert_allclose(frame.forward, [0, 0, 1], atol=0.05)  # the default skeleton faces +Z
    front = synthetic.place_camera(
        motion,
        jm,
        placement=synthetic.CameraPlacement(azimuth_deg=0.0, distance=8.0, camera_height=1.2),
    )
    left = synthetic.place_camera(
        motion,
        jm,
        placement=synthetic.CameraPlacement(azimuth_deg=90.0, distance=8.0, camera_height=1.2),
    )
    for cam, direction in ((front, frame.forward), (left, frame.left)):
        offset = cam.position - frame.centre
        horizontal = offset - frame.up * (offset @ frame.up)
        assert np.linalg.norm(horizontal) == pytest.approx(8.0)
        assert horizontal @ direction == pytest.approx(8.0)
        assert cam.position[1] - frame.floor == pytest.approx(1.2)
        # it looks at the motion's centre, up is up in the image
        centre_px = cam.project(frame.centre)
        np.testing.assert_allclose(centre_px, [cam.cx, cam.cy], atol=1e-6)
        assert cam.R_cam_world[1] @ frame.up < -0.9
    # the subject's left is the image's right seen from the front: left keypoints have larger x
    track = synthetic.project_motion(motion, front, jm)
    li, ri = jm.layout.index("left_shoulder"), jm.layout.index("right_shoulder")
    assert np.all(track.xy[:, li, 0] > track.xy[:, ri, 0])


def test_keypoints_outside_warn_and_nothing_seen_raises(walk):
    motion, jm = walk
    with pytest.warns(synthetic.SyntheticWarning, match=r"keypoints in \d+ of 30 frames are outside"):
        synthetic.place_camera(
            motion,
            jm,
            placement=synthetic.CameraPlacement(distance=1.0),
        )
    with pytest.raises(synthetic.SyntheticError, match="sees none of the keypoints"):
        synthetic.place_camera(
            motion,
            jm,
            placement=synthetic.CameraPlacement(distance=1.0, camera_height=1.0, fov_deg=1.0),
        )
    with pytest.raises(synthetic.SyntheticError, match="distance must be positive"):
        synthetic.place_camera(
            motion,
            jm,
            placement=synthetic.CameraPlacement(distance=-2.0),
        )


def test_z_up_file_in_inches(tmp_path):
    """A Z-up skeleton in other units: the same motion rotated to Z up and scaled to inches films the same."""
    import bvh

    motion = synthetic.builtin_motion("squat", duration=1.0, fps=10.0)
    sk = motion.skeleton
    scale = 1 / 0.0254
    # put a Z-up root above the Y-up figure: rotate the whole figure by +90 deg about X, scale offsets
    rot_x = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    local = motion.local_rotations().copy()
    local[:, 0] = rot_x @ local[:, 0]
    root = motion.world_positions()[:, 0] @ rot_x.T * scale
    z_up = bvh.Motion.from_rotations(sk.scaled(scale), root, local, motion.frame_time)
    guess = bvh.guess_units(z_up)
    assert guess.up_axis == "+Z" and guess.unit == "in"
    a = synthetic.make_capture(
        motion,
        placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=320, height=240),
    )
    b = synthetic.make_capture(
        z_up,
        placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=320, height=240),
    )
    np.testing.assert_allclose(a.clean.xy, b.clean.xy, atol=1e-3)
