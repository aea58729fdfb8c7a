"""`solver.build_model` and the reference pose it reads: the hinges of knees and elbows, real skeletons' fits.

Known answers: a reference pose built here with a knee bent by a known angle about a known axis, in a plane turned
away from the body's facing; a real file (the Rokoko dance, whose reference pose is its first frame, with knees
and elbows bent), whose knees must turn about the model's hinge axes in every frame, by the flexion that the angle
between thigh and shank (from the file's own forward kinematics) says; and a synthetic capture of a Bandai Namco
walk on its own skeleton (whose rest pose is no figure), fitted back to its ground truth.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
import capture
import solver
from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle


def _hinge(model: solver.BodyModel, joint: int) -> tuple[np.ndarray, float, float, np.ndarray]:
    """(hinge axis in the joint's frame, flexion limits lo and hi (radians), prior mean) of ``joint``."""
    n = list(model.free).index(joint)
    (k,) = np.flatnonzero(model.limit_free == n)
    return model.hinge_axis[model.hinge_slot[n]], model.limit_lo[k], model.limit_hi[k], model.prior_mean[n]


@pytest.fixture(scope="module")
def default() -> tuple[bvh.Skeleton, solver.BodyModel]:
    skeleton = bvh.default_skeleton()
    return skeleton, solver.build_model(skeleton, capture.COCO17)


def test_a_knee_bent_in_the_reference_pose_hinges_about_its_own_bend(default) -> None:
    """The left thigh turned out 40 degrees about the vertical and the knee bent 70 degrees about its rest hinge
    axis (so its bend plane is turned 40 degrees from the body's facing): the model's hinge axis is that axis, the
    reference's flexion of 70 degrees is taken off the limits (a straight leg is flexion 0) and the neutral knee is
    bent 5 degrees, as on the rest pose. Reading the axis off the body's facing instead gave an axis 68 degrees off
    and 46 degrees of flexion."""
    skeleton, rest = default
    knee, thigh = skeleton.index("LeftLeg"), skeleton.index("LeftUpLeg")
    axis, lo, hi, _ = _hinge(rest, knee)
    assert lo == pytest.approx(0.0, abs=1e-9)  # the rest pose's legs are straight
    bend = np.radians(70.0)
    reference = np.tile(np.eye(3), (skeleton.num_joints, 1, 1))
    reference[thigh] = axis_angle_to_matrix(np.radians(40.0) * rest.rest_up)  # Y up: the thigh's own axis
    reference[knee] = axis_angle_to_matrix(bend * axis)
    bent = solver.build_model(skeleton, capture.COCO17, reference=reference)
    axis_b, lo_b, hi_b, mean_b = _hinge(bent, knee)
    np.testing.assert_allclose(abs(axis_b @ axis), 1.0, atol=1e-6)
    assert axis_b @ axis > 0  # flexion keeps its sign
    assert lo_b == pytest.approx(-bend, abs=1e-6)
    assert hi_b - lo_b == pytest.approx(hi - lo, abs=1e-9)  # the same anatomical range
    np.testing.assert_allclose(mean_b, (np.radians(5.0) - bend) * axis, atol=1e-6)


def test_the_rokoko_dance_knees_turn_about_the_hinges_read_off_its_bent_first_frame() -> None:
    """Every fourth frame of the Rokoko dance (its reference pose: the first frame, knees bent 15-110 degrees):
    each knee's rotation from the reference is about the model's hinge axis (off-axis part within 1 degree; 8-27
    degrees with the axis read off the body's facing), and the anatomical flexion it gives (the reference's own
    flexion plus the turn about the axis) is the angle between thigh and shank in the file's own forward
    kinematics, within 2 degrees. The elbows too turn about their hinge axes (off-axis part: median within 1
    degree; 14-23 degrees before)."""
    motion = bvh.load(require(SHARED_BVH / "rokoko" / "jesse_dance.bvh"))
    motion = motion.slice(0, motion.num_frames, 4)
    model = solver.build_model(motion.skeleton, capture.COCO17, reference=bvh.reference_rotations(motion))
    local, world = motion.local_rotations(), motion.world_positions()
    joints = model.joint_map.as_dict()
    sk = motion.skeleton
    for side in ("left", "right"):
        hip, knee, ankle = (sk.index(joints[f"{side}_{k}"].joint) for k in ("hip", "knee", "ankle"))
        axis, lo, _, _ = _hinge(model, knee)
        delta = matrix_to_axis_angle(np.einsum("ki,fkl->fil", model.reference[knee], local[:, knee]))
        flex = delta @ axis
        off = np.degrees(np.linalg.norm(delta - flex[:, None] * axis, axis=-1))
        assert off.max() < 1.0, (side, off.max())
        thigh, shank = world[:, knee] - world[:, hip], world[:, ankle] - world[:, knee]
        cos = np.sum(thigh * shank, -1) / np.linalg.norm(thigh, axis=-1) / np.linalg.norm(shank, axis=-1)
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        assert angle.max() > 100.0  # the dance bends its knees far
        np.testing.assert_allclose(np.degrees(flex - lo), angle, atol=2.0)
        elbow = sk.index(joints[f"{side}_elbow"].joint)
        axis, _, _, _ = _hinge(model, elbow)
        delta = matrix_to_axis_angle(np.einsum("ki,fkl->fil", model.reference[elbow], local[:, elbow]))
        off = np.degrees(np.linalg.norm(delta - (delta @ axis)[:, None] * axis, axis=-1))
        assert np.median(off) < 1.0, (side, np.median(off))


def test_a_bandai_namco_walk_comes_back_on_its_own_skeleton() -> None:
    """The Bandai Namco walk (its rest pose lays the left leg along the spine, so its first frame is the reference
    pose: `bvh.rest_pose_spreads`), 40 frames at 30 fps seen at 45 degrees with no noise, fitted on its own
    skeleton: the observed joints come back within 30 mm on average (7 mm measured; 111 mm when its rest pose was
    taken for the reference)."""
    import synthetic

    motion = bvh.load(require(SHARED_BVH / "bandai_namco" / "dataset-2_walk-turn-right_normal_014.bvh"))
    step = max(1, round(motion.fps / 30.0))
    motion = motion.slice(30, 30 + 40 * step, step)
    cap = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=45.0), noise=synthetic.NoiseConfig(occlusion=False)
    )
    result = solver.fit(cap.clean, cap.motion, camera=cap.camera)
    mm = 1000.0 * bvh.guess_units(cap.motion).metres_per_unit
    pred = synthetic.keypoint_positions(result.motion, cap.joint_map) * mm
    assert synthetic.mpjpe(pred, cap.points_world * mm) < 30.0


def test_limb_joints_are_limbs_whatever_their_names() -> None:
    """A 3ds Max-style CMU skeleton names its upper arm joints "LeftShoulder" / "RightShoulder" (its clavicles
    "LeftCollar" / "RightCollar"; CMU's own files and Mixamo's call the clavicle "LeftShoulder"): the joints the
    shoulder keypoints sit on get a limb's pose prior (1 across, 3 for the twist about the bone, as the default
    skeleton's upper arms), the clavicles the stiff one (3 and more on every axis). The name rule alone made those
    upper arms stiff: the round trip of its jumping jacks 156 / 187 / 185 -> 88 / 93 / 80 mm (clean / realistic /
    hard)."""
    motion = bvh.load(require(SHARED_BVH / "cmu_3dsmax_friendly" / "jumping_jacks.bvh"))
    model = solver.build_model(motion.skeleton, capture.COCO17, reference=bvh.reference_rotations(motion))
    default = solver.build_model(bvh.default_skeleton(), capture.COCO17)

    def prior(m: solver.BodyModel, name: str) -> np.ndarray:
        return np.sort(m.prior_scale[list(m.free).index(m.skeleton.index(name))])

    for side in ("Left", "Right"):
        assert model.joint_map.as_dict()[f"{side.lower()}_shoulder"].joint == f"{side}Shoulder"
        np.testing.assert_allclose(prior(model, f"{side}Shoulder"), prior(default, f"{side}Arm"), atol=0.05)
        assert prior(model, f"{side}Collar").min() >= 3.0
