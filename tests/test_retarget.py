"""Retargeting (`solver.retarget`): a motion on a person's own proportions transferred onto other rigs keeps the
rig's hierarchy, points its limbs where the source's point, scales the root path by leg length and keeps standing
feet on the floor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
import synthetic
from capture import COCO17
from solver import SolverError
from solver.retarget import retarget, rig_joint_map

BONES = (("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow"), ("elbow", "wrist"))
LIMBS = [f"{s}_{a}-{s}_{b}" for s in ("left", "right") for a, b in BONES]


@pytest.fixture(scope="module")
def source():
    m = synthetic.builtin_motion("walk", duration=2.0, fps=30.0, seed=1)
    jm = synthetic.default_joint_map(m)
    return synthetic.proportioned(m, synthetic.random_proportions(np.random.default_rng(3)), jm), jm


@pytest.mark.parametrize("rig_file", ["cmu_cgspeed/01_01.bvh", "mixamo/test_freebvh.bvh", "rokoko/jesse_dance.bvh"])
def test_onto_a_rig(source, rig_file):
    motion, jm = source
    rig = bvh.load(require(SHARED_BVH / rig_file))
    out = retarget(motion, jm, rig, rig_joint_map(rig, COCO17, None))
    sk = out.motion.skeleton
    assert sk.names == rig.skeleton.names and sk.channels == rig.skeleton.channels
    np.testing.assert_array_equal(sk.offsets, rig.skeleton.offsets)
    assert out.motion.num_frames == motion.num_frames
    # limbs point where the source's do
    cols = [out.pairs.index(p) for p in LIMBS]
    assert np.max(out.direction_error_deg[:, cols]) < 5.0
    # standing feet on the floor (within 2 cm, in metres of the rig), the written file says the same
    assert out.stance.any()
    assert np.median(np.abs(out.foot_height[out.stance])) < 0.02
    again = bvh.loads(bvh.dumps(out.motion))
    np.testing.assert_allclose(again.world_positions(), out.motion.world_positions(), atol=1e-3)
    # the root path follows the legs: the rig's hips travel the source's distance times the leg ratio
    rig_map = rig_joint_map(rig, COCO17, None).as_dict()
    hip = sk.index(rig_map["left_hip"].joint)
    src_hip = motion.skeleton.index(jm.as_dict()["left_hip"].joint)
    units = bvh.guess_units(rig).metres_per_unit
    travel_rig = np.ptp(out.motion.world_positions()[:, hip, [0, 2]], axis=0).max() * units
    travel_src = np.ptp(motion.world_positions()[:, src_hip, [0, 2]], axis=0).max()
    assert travel_rig == pytest.approx(travel_src * out.leg_ratio, rel=0.05)


def test_a_rig_without_legs_is_refused():
    text = bvh.dumps(bvh.default_motion())
    for side in ("Left", "Right"):
        for name in ("UpLeg", "Leg", "Foot", "ToeBase"):
            text = text.replace(f"{side}{name}\n", f"Tail{side}{name}x\n")
    rig = bvh.loads(text)
    with pytest.raises(SolverError, match="no joint found for left_hip"):
        rig_joint_map(rig, COCO17, None)
