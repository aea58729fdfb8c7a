"""The output world's floor (`solver.world`): one plane through the planted feet of the whole clip gives the up
direction and the floor's height; a clip standing on the spot falls back to the body's mean up, level with the
camera's x axis."""

from __future__ import annotations

import numpy as np
import pytest

import bvh
import synthetic
from bvh.rotations import axis_angle_to_matrix
from capture import COCO17, Camera
from solver import build_model
from solver.world import level_and_floor


def _tilted(name: str, tilt_deg: float, lift: float):
    """The built-in motion's world poses, the world turned by ``tilt_deg`` about x and raised by ``lift`` m, and
    the frames each foot stands (the truth's: slow and near the floor)."""
    m = synthetic.builtin_motion(name, duration=3.0, fps=30.0, seed=0)
    pos, rot = m.world_transforms()
    sk = m.skeleton
    feet = [sk.index("LeftFoot"), sk.index("RightFoot")]
    v = np.linalg.norm(np.diff(pos[:, feet], axis=0), axis=-1) * m.fps
    speed = np.minimum(np.r_[v[:1], v], np.r_[v, v[-1:]])
    stand = (speed < 0.3) & (pos[:, feet, 1] < 0.15)
    planted = {"left_ankle": stand[:, 0], "right_ankle": stand[:, 1]}
    turn = np.asarray(axis_angle_to_matrix(np.array([np.radians(tilt_deg), 0.0, 0.0])))
    pos_t = pos @ turn.T + np.array([0.0, lift, 0.0])
    rot_t = np.einsum("ij,fkjl->fkil", turn, rot)
    local = m.local_rotations().copy()
    local[:, 0] = np.einsum("ij,fjl->fil", turn, local[:, 0])
    return m, pos_t, rot_t, local, planted, stand


@pytest.mark.parametrize("name", ["walk", "squat"])
def test_the_floor_comes_back(name):
    m, pos, rot, local, planted, stand = _tilted(name, 12.0 if name == "walk" else 0.0, 0.4)
    model = build_model(m.skeleton, COCO17)
    camera = Camera.from_fov(1280, 720, 50.0)
    camera = camera.__class__(**{**camera.__dict__, "R_cam_world": np.eye(3), "t_cam_world": np.zeros(3)})
    pos_l, _, _, cam = level_and_floor(model, pos, rot, local, camera, planted)
    up = np.asarray(cam.R_cam_world) @ np.array([0.0, 1.0, 0.0])  # the new up in the old (camera = I) frame
    turn = np.asarray(axis_angle_to_matrix(np.array([np.radians(12.0 if name == "walk" else 0.0), 0.0, 0.0])))
    true_up = turn @ np.array([0.0, 1.0, 0.0])
    angle = np.degrees(np.arccos(np.clip(up @ true_up, -1.0, 1.0)))
    # a walk's planted feet span the floor: its plane; a squat's stand still: the body's mean up (its lean shows)
    assert angle < (1.0 if name == "walk" else 20.0), angle
    # standing feet on the floor: the truth's lowest foot points on those frames, now within 2 cm of y = 0
    truth = bvh.Motion.from_rotations(m.skeleton, pos_l[:, 0], m.local_rotations(), m.frame_time)
    sites = truth.end_site_positions()[..., 1]
    sk = m.skeleton
    for side, foot in enumerate(("LeftFoot", "RightFoot")):
        j = sk.index(foot)
        mine = [i for i, s in enumerate(sk.end_sites) if s.parent in (j, j + 1)]
        low = np.minimum(pos_l[:, j, 1], np.min(sites[:, mine], axis=1) if mine else np.inf)
        truth_low = np.minimum(m.world_positions()[:, j, 1], m.end_site_positions()[:, mine, 1].min(axis=1))
        err = (low - truth_low)[stand[:, side]]
        # a squat's leaning torso tilts its world by about 17 degrees, which puts its feet about 10 cm off (a known
        # weakness of the fallback, measured here); a walk's within 2 cm
        assert np.median(np.abs(err)) < (0.02 if name == "walk" else 0.15), np.median(np.abs(err))


def test_without_planted_feet_the_body_gives_up():
    m, pos, rot, local, _, _ = _tilted("walk", 0.0, 0.0)
    model = build_model(m.skeleton, COCO17)
    camera = Camera.from_fov(1280, 720, 50.0)
    camera = camera.__class__(**{**camera.__dict__, "R_cam_world": np.eye(3), "t_cam_world": np.zeros(3)})
    pos_l, *_ = level_and_floor(model, pos, rot, local, camera, None)
    assert np.isfinite(pos_l).all() and pos_l[:, 0, 1].mean() > 0.5  # hips above the floor


def test_a_sideways_lean_on_the_spot_does_not_roll_a_level_cameras_world():
    """Feet that do not span a plane (a squat on the spot) leave the up to the body's mean up; a body leaning 15
    degrees sideways then rolls the world by as much, unless the up is kept level with the camera's x axis
    (`solver.world.level_camera_up`): the recovered up has no sideways part, and its tilt is the squat's own
    forward lean, as without the sideways lean."""
    from solver.world import level_camera_up

    m, pos0, rot0, local, planted, _ = _tilted("squat", 0.0, 0.0)
    lean = np.asarray(axis_angle_to_matrix(np.array([0.0, 0.0, np.radians(15.0)])))  # about the viewing axis
    pos, rot = pos0 @ lean.T, np.einsum("ij,fkjl->fkil", lean, rot0)
    local[:, 0] = np.einsum("ij,fjl->fil", lean, local[:, 0])
    model = build_model(m.skeleton, COCO17)
    camera = Camera.from_fov(1280, 720, 50.0)
    camera = camera.__class__(**{**camera.__dict__, "R_cam_world": np.eye(3), "t_cam_world": np.zeros(3)})
    _, _, _, cam = level_and_floor(model, pos, rot, local, camera, planted)
    up = np.asarray(cam.R_cam_world) @ np.array([0.0, 1.0, 0.0])
    assert abs(up[0]) < 1e-9  # level with the camera's x axis
    sk = m.skeleton

    def body_up(p: np.ndarray) -> np.ndarray:
        torso = p[:, sk.index("Neck")] - p[:, sk.index("Hips")]
        u = np.mean(torso / np.linalg.norm(torso, axis=1, keepdims=True), axis=0)
        return u / np.linalg.norm(u)

    assert np.degrees(np.arctan2(-body_up(pos)[0], body_up(pos)[1])) == pytest.approx(15.0, abs=3.0)
    forward = body_up(pos0)  # the squat's own lean, toward or away from the camera
    assert np.degrees(np.arctan2(up[2], up[1])) == pytest.approx(
        np.degrees(np.arctan2(forward[2], forward[1])), abs=1.0
    )
    # along the camera's x axis the up says nothing of the roll: kept as it is
    np.testing.assert_allclose(level_camera_up(np.array([0.95, 0.1, 0.0]), camera), [0.95, 0.1, 0.0])
    np.testing.assert_allclose(level_camera_up(np.array([0.6, 0.8, 0.0]), camera), [0.0, 1.0, 0.0])
