"""`solver.prior_start.limbs_from_prior`: the neutral pose's limbs swung onto given bone directions land exactly on
them (the truth's own directions of a walk, every frame), leave every other bone and the root alone, and bones
without a prior weight keep their start."""

from __future__ import annotations

import numpy as np
import pytest

import bvh
import synthetic
from capture import COCO17
from solver import build_model
from solver.model import world_pose
from solver.prior.bones import bone_matrices
from solver.prior_start import LIMB_BONES, limbs_from_prior


@pytest.fixture(scope="module")
def walk():
    m = synthetic.builtin_motion("walk", duration=1.0, fps=30.0, seed=0)
    model = build_model(m.skeleton, COCO17)
    pos, rot = m.world_transforms()
    kp = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    rows, _, names = bone_matrices(list(model.joint_map.as_dict()))
    d = np.einsum("bk,fkc->fbc", rows, kp)
    dirs = d / np.linalg.norm(d, axis=-1, keepdims=True)
    x = np.zeros((m.num_frames, 6 + 3 * model.num_free))
    x[:, :3] = pos[:, model.root]
    x[:, 6:] = model.prior_mean.reshape(-1)
    return model, x, rot[:, model.root], rows, names, dirs


def _directions(model, x, r_root, rows):
    _, pos, rot = world_pose(model, x, r_root)
    d = np.einsum("bk,fkc->fbc", rows, bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset))
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def test_the_limbs_land_on_the_directions_and_nothing_else_moves(walk):
    model, x, r_root, rows, names, dirs = walk
    before = _directions(model, x, r_root, rows)
    out = limbs_from_prior(model, names, x, r_root, dirs, np.ones(dirs.shape[:2]))
    after = _directions(model, out, r_root, rows)
    limbs = [names.index(b) for b in LIMB_BONES]
    others = [i for i in range(len(names)) if i not in limbs]
    angle = np.degrees(np.arccos(np.clip(np.sum(after * dirs, axis=-1), -1.0, 1.0)))
    assert angle[:, limbs].max() < 1e-3, angle[:, limbs].max()
    # the neutral pose was far from the walk's limbs: the test is not passed by the start itself
    start = np.degrees(np.arccos(np.clip(np.sum(before * dirs, axis=-1), -1.0, 1.0)))
    assert start[:, limbs].max() > 20.0
    np.testing.assert_allclose(after[:, others], before[:, others], atol=1e-9)
    np.testing.assert_array_equal(out[:, :6], x[:, :6])


def test_bones_without_a_prior_keep_their_start(walk):
    model, x, r_root, rows, names, dirs = walk
    w = np.ones(dirs.shape[:2])
    w[:, names.index("left_hip_knee")] = 0.0
    w[::2, names.index("right_elbow_wrist")] = 0.0
    out = limbs_from_prior(model, names, x, r_root, dirs, w)
    after = _directions(model, out, r_root, rows)
    before = _directions(model, x, r_root, rows)
    np.testing.assert_allclose(after[:, names.index("left_hip_knee")], before[:, names.index("left_hip_knee")],
                               atol=1e-9)  # fmt: skip
    fw = names.index("right_elbow_wrist")
    angle = np.degrees(np.arccos(np.clip(np.sum(after[:, fw] * dirs[:, fw], axis=-1), -1.0, 1.0)))
    assert angle[1::2].max() < 1e-3 and angle[::2].min() > 1e-2
