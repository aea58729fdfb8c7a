"""Motions for the viewer tests (a moving figure, and the same figure as a Z-up centimetre file), checked here.

`moving_motion` is the default skeleton (metres, Y up) waving every joint. `zup_cm_copy` is the same movement written
the way a Z-up, centimetre exporter would: offsets x100, the root turned +90 degrees about X so the head points +Z,
the root position rotated and scaled likewise, optionally shifted along X. Turned upright and scaled to metres it
must coincide with `moving_motion` (shifted), which is what the viewer tests rely on.
"""

from __future__ import annotations

import numpy as np

import bvh

FRAMES = 90
FRAME_TIME = 1 / 30


def moving_motion(frames: int = FRAMES) -> bvh.Motion:
    """The default skeleton, limbs swinging by tens of degrees, trunk by a few, the root gliding along +Z."""
    base = bvh.default_motion()
    sk = base.skeleton
    t = np.arange(frames) * FRAME_TIME * 2 * np.pi / 2.0  # one cycle per 2 s
    values = np.repeat(base.values[:1], frames, axis=0).copy()
    for j in range(1, sk.num_joints):
        z, x, y = sk.rotation_columns[j]  # ZXY on every joint of the default skeleton
        gain = 0.15 if sk.names[j] in ("Spine", "Spine1", "Neck", "Head") else 1.0  # the trunk stays upright
        values[:, z] = gain * 35 * np.sin(t + 0.7 * j)
        values[:, x] = gain * 25 * np.sin(2 * t + j)
        values[:, y] = gain * 10 * np.sin(t - j)
    px, _, pz = sk.position_columns[0]
    values[:, px] = 0.1 * np.sin(t)
    values[:, pz] = 0.3 * t / (2 * np.pi)
    return bvh.Motion(sk, FRAME_TIME, values)


def zup_cm_copy(motion: bvh.Motion, shift_x_m: float = 0.0) -> bvh.Motion:
    """``motion`` (root rotations zero, metres, Y up) rewritten as a Z-up centimetre file, shifted by ``shift_x_m``."""
    sk = motion.skeleton
    rot_cols = list(sk.rotation_columns[0])
    if np.any(motion.values[:, rot_cols] != 0):
        raise ValueError("zup_cm_copy needs a motion whose root does not rotate")
    values = motion.values.copy()
    pos_cols = list(sk.position_columns[0])
    p = values[:, pos_cols]
    values[:, pos_cols] = np.stack([p[:, 0] + shift_x_m, -p[:, 2], p[:, 1]], axis=1) * 100  # +90 deg about X
    values[:, rot_cols[sk.channels[0][3:].index("Xrotation")]] = 90.0
    return bvh.Motion(sk.scaled(100.0), motion.frame_time, values)


def all_points_m(motion: bvh.Motion) -> np.ndarray:
    """Joints then End Sites ``[frames, points, 3]`` in file units, from `bvh`'s forward kinematics."""
    return np.concatenate([motion.world_positions(), motion.end_site_positions()], axis=1)


def test_moving_motion_moves_and_stands_up_in_metres():
    m = moving_motion()
    guess = bvh.guess_units(m)
    assert (guess.up_axis, guess.unit) == ("+Y", "m")
    pts = all_points_m(m)
    assert np.abs(pts[20] - pts[0]).max() > 0.1  # visibly different poses


def test_zup_cm_copy_is_the_same_figure_turned_and_scaled():
    m = moving_motion(10)
    z = zup_cm_copy(m, shift_x_m=0.5)
    guess = bvh.guess_units(z)
    assert (guess.up_axis, guess.unit) == ("+Z", "cm")
    a = all_points_m(m)
    b = all_points_m(z) / 100  # file (x, y, z) cm -> metres; Z up, so upright y is file z and depth is -file y
    upright = np.stack([b[..., 0] - 0.5, b[..., 2], -b[..., 1]], axis=-1)
    np.testing.assert_allclose(upright, a, atol=1e-9)
