"""The reference pose and the limits: `bvh.reference_rotations` on real files (Rokoko keeps its whole pose in the
rotations), the model's limits measured from a straight limb whatever the reference, and the joint map that
synthetic captures and the solver both derive.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
import solver
from capture import COCO17


# --- reference pose ---------------------------------------------------------------------------------------------
def test_rest_poses_of_real_files_spread_about_the_pelvis_except_rokoko_and_bandai() -> None:
    require(SHARED_BVH)
    assert bvh.rest_pose_spreads(bvh.default_skeleton())
    for rel in ("cmu_cgspeed/01_01.bvh", "mixamo/test_freebvh.bvh", "truebones_via_blender/Elephant_idle1.bvh"):
        assert bvh.rest_pose_spreads(bvh.load(SHARED_BVH / rel).skeleton), rel
    # Bandai Namco's OFFSETs run along each bone's own x axis: the joints spread about the pelvis, but the left leg
    # lies along the spine (its foot beside the head); its first frame stands: head above the hips, feet below
    for rel in ("bandai_namco/dataset-1_bow_old_001.bvh", "bandai_namco/dataset-2_walk-turn-right_normal_014.bvh"):
        bandai = bvh.load(SHARED_BVH / rel)
        sk = bandai.skeleton
        rest = sk.rest_positions()
        hips, head, foot = (sk.names.index(k) for k in ("Hips", "Head", "Foot_L"))
        assert np.linalg.norm(rest[foot] - rest[head]) < 0.5 * np.linalg.norm(rest[foot] - rest[hips])
        assert not bvh.rest_pose_spreads(sk), rel
        pos, _ = bvh.forward_kinematics(sk.parents, bvh.reference_rotations(bandai), sk.offsets)
        y = pos[:, 1]  # y up in the file, centimetres
        assert y[head] > y[hips] + 30 and max(y[foot], y[sk.names.index("Foot_R")]) < y[hips] - 50, rel
    rokoko = bvh.load(SHARED_BVH / "rokoko" / "jesse_dance.bvh")
    # Rokoko's OFFSETs all point along +x from the hips: the figure is in the rotations
    assert not bvh.rest_pose_spreads(rokoko.skeleton)
    ref = bvh.reference_rotations(rokoko)
    first = rokoko.local_rotations()[0]
    root = rokoko.skeleton.roots[0]
    np.testing.assert_allclose(ref[root], np.eye(3))
    others = [j for j in range(rokoko.skeleton.num_joints) if j != root]
    np.testing.assert_allclose(ref[others], first[others])
    # in that pose the head is above the hips and the feet below them (y up in the file)
    pos, _ = bvh.forward_kinematics(rokoko.skeleton.parents, ref, rokoko.skeleton.offsets)
    names = rokoko.skeleton.names
    hips = pos[names.index("Hips"), 1]
    assert pos[names.index("Head"), 1] > hips + 30 and pos[names.index("LeftFoot"), 1] < hips - 50


def test_reference_of_a_file_with_a_good_rest_pose_is_the_rest_pose() -> None:
    motion = bvh.default_motion()
    np.testing.assert_allclose(
        bvh.reference_rotations(motion), np.broadcast_to(np.eye(3), (motion.skeleton.num_joints, 3, 3))
    )


def test_limits_are_anatomical_whatever_the_reference() -> None:
    """A reference with the left knee bent 40 degrees: its knee range becomes [-40, max - 40] degrees, so that the
    total flexion (reference + solved) keeps its anatomical range; the straight right knee keeps [0, max]."""
    skeleton = bvh.default_skeleton()
    straight = solver.build_model(skeleton, COCO17)
    ref = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)).copy()
    j = skeleton.index("LeftLeg")
    slot = int(np.nonzero(straight.free == j)[0][0])
    axis = straight.hinge_axis[straight.hinge_slot[slot]]
    angle = np.deg2rad(40.0)
    ref[j] = bvh.rotations.axis_angle_to_matrix(axis * angle)
    bent = solver.build_model(skeleton, COCO17, reference=ref)
    rows = [i for i, f in enumerate(bent.limit_free) if f == slot and np.allclose(bent.limit_axis[i], axis, atol=1e-6)]
    assert len(rows) == 1
    assert np.degrees(bent.limit_lo[rows[0]]) == pytest.approx(-40.0, abs=0.5)
    assert np.degrees(bent.limit_hi[rows[0]]) == pytest.approx(150.0 - 40.0, abs=0.5)
    other = skeleton.index("RightLeg")
    oslot = int(np.nonzero(bent.free == other)[0][0])
    orow = [i for i, f in enumerate(bent.limit_free) if f == oslot]
    assert np.degrees(bent.limit_lo[orow[0]]) == pytest.approx(0.0, abs=0.5)


def test_synthetic_captures_and_the_solver_derive_the_same_joint_map() -> None:
    """A round trip fits exactly the points the capture was made of: same rules, same reference pose."""
    require(SHARED_BVH)
    import synthetic

    for motion in (bvh.default_motion(), bvh.load(SHARED_BVH / "rokoko" / "jesse_dance.bvh").slice(0, 5)):
        ours = synthetic.default_joint_map(motion, COCO17)
        model = solver.build_model(motion.skeleton, COCO17, reference=bvh.reference_rotations(motion))
        assert ours.as_dict().keys() == model.joint_map.as_dict().keys()
        for key, entry in ours.as_dict().items():
            other = model.joint_map.as_dict()[key]
            assert entry.joint == other.joint, key
            np.testing.assert_allclose(entry.offset, other.offset, atol=1e-12, err_msg=key)


def test_a_real_rokoko_motion_lies_within_the_limits_read_off_its_reference_pose() -> None:
    """Rokoko's rest pose is degenerate: read off it, the body axes and limits are meaningless (the real motion
    breaks them by 250+ degrees); read off its reference pose, the motion's knees, elbows and hips stay near their
    range."""
    require(SHARED_BVH)
    from bvh.rotations import matrix_to_axis_angle

    motion = bvh.load(SHARED_BVH / "rokoko" / "jesse_dance.bvh").slice(0, 600, 5)

    def worst_violation_deg(model: solver.BodyModel) -> float:
        local = motion.local_rotations()[:, model.free]
        rel = np.einsum("jki,fjkl->fjil", model.reference[model.free], local)  # R_ref^T R
        delta = matrix_to_axis_angle(rel)  # [frames, free, 3]
        angle = np.einsum("fli,li->fl", delta[:, model.limit_free], model.limit_axis)
        over = np.maximum(model.limit_lo - angle, 0.0) + np.maximum(angle - model.limit_hi, 0.0)
        return float(np.degrees(np.percentile(over.max(axis=1), 95)))

    good = solver.build_model(motion.skeleton, COCO17, reference=bvh.reference_rotations(motion))
    bad = solver.build_model(motion.skeleton, COCO17)
    np.testing.assert_allclose(good.rest_up, [0.0, 1.0, 0.0], atol=0.15)  # the file is Y up
    assert worst_violation_deg(good) < 30.0  # a dance with wide hip abduction: some real excess remains
    assert worst_violation_deg(bad) > 3 * worst_violation_deg(good)
