"""`Motion.from_rotations` on real files (continuous curves, identical FK) and FK under jax.jit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import SHARED_BVH, require
from scipy.spatial.transform import Rotation

import bvh

REAL = ("cmu_cgspeed/01_01.bvh", "rokoko/jesse_dance.bvh", "cmu_3dsmax_friendly/jumping_jacks.bvh")
SIX_CHANNEL_JOINTS = "mixamo/Climbing_Ladder_mixamo.com.bvh"


def _load(name: str, frames: int = 400) -> bvh.Motion:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)
        return bvh.load(require(SHARED_BVH / name)).slice(0, frames)


def _geodesic_degrees(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    rel = np.swapaxes(a, -1, -2) @ b
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    return np.rad2deg(np.arccos(cos))


def _rebuild(motion: bvh.Motion, quaternions: bool = False) -> bvh.Motion:
    sk = motion.skeleton
    rotations = motion.local_rotations()
    if quaternions:
        rotations = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
        rotations = rotations.reshape(motion.num_frames, sk.num_joints, 4)
    translations = motion.local_translations()
    return bvh.Motion.from_rotations(
        sk, translations[:, sk.roots[0]], rotations, motion.frame_time, translations=translations
    )


@pytest.mark.parametrize("name", [*REAL, SIX_CHANNEL_JOINTS])
def test_from_rotations_reproduces_fk_with_continuous_curves(name):
    motion = _load(name)
    sk = motion.skeleton
    rebuilt = _rebuild(motion)
    assert rebuilt.skeleton is sk
    assert rebuilt.frame_time == motion.frame_time
    want = motion.world_positions()
    scale = float(np.abs(want).max())
    np.testing.assert_allclose(rebuilt.world_positions(), want, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(rebuilt.world_rotations(), motion.world_rotations(), atol=1e-9)
    _assert_continuous(motion, rebuilt)
    # the curves stay near the file's own (first frame chosen near zero, files start near their rest range)
    assert np.abs(rebuilt.values).max() < 720


def test_from_rotations_accepts_quaternions():
    motion = _load(REAL[2], 60)
    a, b = _rebuild(motion), _rebuild(motion, quaternions=True)
    np.testing.assert_allclose(b.values, a.values, atol=1e-9)


def _assert_continuous(motion: bvh.Motion, rebuilt: bvh.Motion) -> None:
    """Where a joint's rotation changes by less than 10 degrees between frames, none of its channels jumps 90."""
    sk = motion.skeleton
    local = motion.local_rotations()
    slow = _geodesic_degrees(local[:-1], local[1:]) < 10.0  # [frames - 1, joints]
    assert slow.mean() > 0.9
    for j in range(sk.num_joints):
        cols = list(sk.rotation_columns[j])
        if cols:
            steps = np.abs(np.diff(rebuilt.values[:, cols], axis=0)).max(axis=-1)
            assert np.all(steps[slow[:, j]] < 90.0), (sk.names[j], steps[slow[:, j]].max())


def test_from_rotations_removes_the_360_degree_wraps_of_a_file():
    """01_01 stores angles up to 202 degrees (0..360 style); a copy with wraps added, rebuilt, is continuous."""
    motion = _load(REAL[0], 300)
    sk = motion.skeleton
    values = np.array(motion.values)
    cols = [c for j in range(sk.num_joints) for c in sk.rotation_columns[j]]
    wrapped = values.copy()
    wrapped[:, cols] = (values[:, cols] + 180.0) % 360.0 - 180.0  # jumps where curves cross 180
    wrapped[1::7, cols] += 360.0  # and every seventh frame a full turn
    jumpy = bvh.Motion(sk, motion.frame_time, wrapped)
    assert np.abs(np.diff(wrapped[:, cols], axis=0)).max() > 300
    rebuilt = _rebuild(jumpy)
    np.testing.assert_allclose(rebuilt.world_positions(), motion.world_positions(), atol=1e-9 * np.abs(values).max())
    _assert_continuous(jumpy, rebuilt)


def test_from_rotations_rejects_wrong_shapes():
    motion = _load(REAL[2], 5)
    sk = motion.skeleton
    with pytest.raises(bvh.BVHError, match="expected"):
        bvh.Motion.from_rotations(sk, np.zeros((5, 3)), np.zeros((5, 2, 3, 3)), 0.1)
    with pytest.raises(bvh.BVHError, match="root_positions"):
        bvh.Motion.from_rotations(sk, np.zeros((4, 3)), motion.local_rotations(), 0.1)


def test_forward_kinematics_under_jax_jit_matches_numpy():
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    motion = _load("biovision_spec/example.bvh")  # small, so that compiling stays quick
    sk = motion.skeleton
    want_pos, want_rot = motion.world_transforms()
    with jax.enable_x64(True):

        @jax.jit
        def fk(values):
            rotations = bvh.local_rotations_from_values(sk, values)
            translations = bvh.local_translations_from_values(sk, values)
            return bvh.forward_kinematics(sk.parents, rotations, translations)

        pos, rot = fk(jnp.asarray(motion.values))
        assert isinstance(pos, jax.Array)
        np.testing.assert_allclose(np.asarray(pos), want_pos, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(np.asarray(rot), want_rot, atol=1e-12)
    # the bare FK on jnp inputs (jax's default float32) agrees to float32 precision
    local_r, local_t = motion.local_rotations(), motion.local_translations()
    pos32 = bvh.forward_kinematics(sk.parents, jnp.asarray(local_r), jnp.asarray(local_t))[0]
    assert isinstance(pos32, jax.Array)
    np.testing.assert_allclose(np.asarray(pos32), want_pos, atol=1e-5 * np.abs(want_pos).max())


def test_forward_kinematics_numpy_batch_shapes():
    motion = _load(REAL[2], 6)
    sk = motion.skeleton
    r, t = motion.local_rotations(), motion.local_translations()
    pos, rot = bvh.forward_kinematics(sk.parents, r.reshape(2, 3, *r.shape[1:]), t.reshape(2, 3, *t.shape[1:]))
    assert pos.shape == (2, 3, sk.num_joints, 3) and rot.shape == (2, 3, sk.num_joints, 3, 3)
    np.testing.assert_allclose(pos.reshape(6, -1, 3), motion.world_positions(), atol=1e-12)
    # one rest pose broadcast against a batch of rotations
    pos1, _ = bvh.forward_kinematics(sk.parents, r, sk.offsets)
    assert pos1.shape == (6, sk.num_joints, 3)
