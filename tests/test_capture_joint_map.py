"""Joint maps: name rules on real BVH skeletons, face offsets on the default skeleton, TOML maps."""

from __future__ import annotations

import warnings
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
from capture import COCO17, HALPE26, CaptureError, JointMap, JointMapEntry, joint_map_by_rules

LIMBS = ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")

# Expected joints per file, read off each file's HIERARCHY by hand: (left chain, right chain) in LIMBS order.
# Where a file splits a bone (MakeHuman "upperarm01/02"), the joint at the anatomical centre is the one whose
# OFFSET chain starts the segment (upperarm01 at the shoulder; upperarm02 is a twist joint a quarter way down).
EXPECTED: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "cmu_cgspeed/01_01.bvh": (
        ("LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot"),
        ("RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg", "RightFoot"),
    ),
    "cmu_3dsmax_friendly/jumping_jacks.bvh": (
        ("LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip", "LeftKnee", "LeftAnkle"),
        ("RightShoulder", "RightElbow", "RightWrist", "RightHip", "RightKnee", "RightAnkle"),
    ),
    "mixamo/test_freebvh.bvh": (
        tuple(f"mixamorig:{n}" for n in ("LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot")),
        tuple(
            f"mixamorig:{n}" for n in ("RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg", "RightFoot")
        ),
    ),
    "bandai_namco/dataset-1_bow_old_001.bvh": (
        ("UpperArm_L", "LowerArm_L", "Hand_L", "UpperLeg_L", "LowerLeg_L", "Foot_L"),
        ("UpperArm_R", "LowerArm_R", "Hand_R", "UpperLeg_R", "LowerLeg_R", "Foot_R"),
    ),
    "makehuman/benchmark.bvh": (
        ("upperarm01.L", "lowerarm01.L", "wrist.L", "upperleg01.L", "lowerleg01.L", "foot.L"),
        ("upperarm01.R", "lowerarm01.R", "wrist.R", "upperleg01.R", "lowerleg01.R", "foot.R"),
    ),
    "makehuman/walk1.bvh": (  # "__UpLeg_L" is a helper above the real "UpLeg_L"
        ("UpArm_L", "LoArm_L", "Hand_L", "UpLeg_L", "LoLeg_L", "Foot_L"),
        ("UpArm_R", "LoArm_R", "Hand_R", "UpLeg_R", "LoLeg_R", "Foot_R"),
    ),
    "cmu_asf_names/cartwheel_clean.bvh": (
        ("lhumerus", "lradius", "lhand", "lfemur", "ltibia", "lfoot"),
        ("rhumerus", "rradius", "rhand", "rfemur", "rtibia", "rfoot"),
    ),
    "biovision_spec/example.bvh": (
        ("LeftUpArm", "LeftLowArm", "LeftHand", "LeftUpLeg", "LeftLowLeg", "LeftFoot"),
        ("RightUpArm", "RightLowArm", "RightHand", "RightUpLeg", "RightLowLeg", "RightFoot"),
    ),
    "unknown_optical_boxing/Boxing_Toes.bvh": (
        ("LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip", "LeftKnee", "LeftAnkle"),
        ("RightShoulder", "RightElbow", "RightWrist", "RightHip", "RightKnee", "RightAnkle"),
    ),
}
# Other points read off the hierarchies: the neck joint at the base of the neck, the head, toes.
EXTRA: dict[str, dict[str, str]] = {
    "cmu_cgspeed/01_01.bvh": {"neck": "Neck", "head": "Head", "left_big_toe": "LeftToeBase"},  # not Neck1
    "makehuman/benchmark.bvh": {"neck": "neck01", "head": "head", "left_big_toe": "toe1-1.L"},  # toe1 = big toe
    "bandai_namco/dataset-1_bow_old_001.bvh": {"neck": "Neck", "right_big_toe": "Toes_R"},
    "cmu_asf_names/cartwheel_clean.bvh": {"neck": "Neck", "nose": "Neck"},  # no head joint: face from the neck
}


@cache
def load_reference(path: Path) -> tuple[bvh.Skeleton, np.ndarray, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)
        motion = bvh.load(path, strict=False)
    positions, rotations = motion.slice(0, 1).world_transforms()
    return motion.skeleton, positions[0], rotations[0]


def rules_map(path: Path, layout=HALPE26) -> JointMap:
    skeleton, pos, rot = load_reference(path)
    return joint_map_by_rules(skeleton.names, skeleton.parents, skeleton.offsets, pos, rot, layout)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_rules_map_limbs_to_the_right_joints(name: str) -> None:
    path = require(SHARED_BVH / name)
    entries = dict(rules_map(path).entries)
    mapping = {k: e.joint for k, e in entries.items()}
    left, right = EXPECTED[name]
    for point, joint_l, joint_r in zip(LIMBS, left, right, strict=True):
        assert mapping[f"left_{point}"] == joint_l, (name, point)
        assert mapping[f"right_{point}"] == joint_r, (name, point)
        for kp in (f"left_{point}", f"right_{point}"):
            assert entries[kp].offset == (0.0, 0.0, 0.0)  # limb keypoints sit on the joint itself
    for kp, joint in EXTRA.get(name, {}).items():
        assert mapping[kp] == joint, (name, kp)


def test_rules_map_the_left_side_to_the_left() -> None:
    """Independent of names: in a standing reference pose the mapped left points lie on the figure's left."""
    path = require(SHARED_BVH / "cmu_cgspeed/01_01.bvh")
    skeleton, pos, _ = load_reference(path)
    mapping = dict(rules_map(path).entries)
    centre = 0.5 * (pos[skeleton.index("LeftUpLeg")] + pos[skeleton.index("RightUpLeg")])
    across = pos[skeleton.index("LeftUpLeg")] - pos[skeleton.index("RightUpLeg")]
    for point in LIMBS:
        left = pos[skeleton.index(mapping[f"left_{point}"].joint)]
        right = pos[skeleton.index(mapping[f"right_{point}"].joint)]
        assert (left - centre) @ across > 0 > (right - centre) @ across, point


def test_face_offsets_on_the_default_skeleton() -> None:
    """Default skeleton: metres, Y up, facing +Z, the figure's left is +X (see bvh.default)."""
    motion = bvh.default_motion()
    skeleton = motion.skeleton
    pos, rot = (a[0] for a in motion.world_transforms())
    jm = joint_map_by_rules(skeleton.names, skeleton.parents, skeleton.offsets, pos, rot, HALPE26)
    entries = dict(jm.entries)

    def world(kp: str) -> np.ndarray:
        e = entries[kp]
        j = skeleton.index(e.joint)
        return pos[j] + rot[j] @ np.asarray(e.offset)

    head = pos[skeleton.index("Head")]
    for kp in ("nose", "left_eye", "right_eye", "left_ear", "right_ear"):
        assert entries[kp].joint == "Head"
        assert 0.05 <= np.linalg.norm(world(kp) - head) <= 0.20, kp
    nose, le, re_, lear, rear = (world(k) for k in ("nose", "left_eye", "right_eye", "left_ear", "right_ear"))
    assert nose[2] - head[2] > 0.05  # in front of the face
    assert le[0] > 0.01 > -0.01 > re_[0]  # left eye on the figure's left (+X)
    assert le[1] > nose[1] and re_[1] > nose[1]  # eyes above the nose
    assert lear[0] > le[0] and rear[0] < re_[0]  # ears wider than the eyes
    assert lear[2] < le[2] and rear[2] < re_[2]  # and behind them
    np.testing.assert_allclose(le * [-1, 1, 1], re_, atol=1e-12)  # mirror symmetric
    assert world("head")[1] > head[1] + 0.1  # Halpe's head point: the top of the head
    # feet: toes ahead of the ankle, heels behind it, near the floor
    for side in ("left", "right"):
        ankle = pos[skeleton.index(entries[f"{side}_ankle"].joint)]
        assert world(f"{side}_big_toe")[2] > ankle[2] + 0.1
        assert world(f"{side}_heel")[2] < ankle[2]
        assert world(f"{side}_heel")[1] < ankle[1]
    # Halpe's mid-hip: the middle of the two hip joints
    np.testing.assert_allclose(
        world("hip"), 0.5 * (pos[skeleton.index("LeftUpLeg")] + pos[skeleton.index("RightUpLeg")])
    )
    kp, jt, off = jm.resolve(skeleton.names)
    assert len(kp) == len(jt) == off.shape[0] == HALPE26.num_keypoints


def test_unmappable_skeleton_lists_keypoints_and_joints() -> None:
    path = require(SHARED_BVH / "fairmotion_writer/sinusoidal.bvh")
    with pytest.raises(CaptureError) as err:
        rules_map(path, COCO17)
    message = str(err.value)
    assert "\n" not in message
    assert "left_shoulder" in message and "right_ankle" in message
    assert "skeleton joints: base, child1, child2, child3" in message
    assert "--map" in message


# --- TOML and JSON maps -----------------------------------------------------------------------------------------
GOOD_TOML = """
layout = "coco17"
nose = "Head"
left_wrist = { joint = "LeftHand", offset = [0.05, 0.0, 0.0] }

[right_wrist]
joint = "RightHand"
offset = [-0.05, 0, 0]
"""


def test_load_toml_good_map(tmp_path: Path) -> None:
    path = tmp_path / "map.toml"
    path.write_text(GOOD_TOML)
    jm = JointMap.load_toml(path, COCO17)
    assert jm.entries == (
        ("nose", JointMapEntry("Head")),
        ("left_wrist", JointMapEntry("LeftHand", (0.05, 0.0, 0.0))),
        ("right_wrist", JointMapEntry("RightHand", (-0.05, 0.0, 0.0))),
    )  # in layout order
    names = bvh.default_skeleton().names
    kp, jt, off = jm.resolve(names)
    np.testing.assert_array_equal(kp, [0, 9, 10])
    assert [names[j] for j in jt] == ["Head", "LeftHand", "RightHand"]
    np.testing.assert_array_equal(off, [[0, 0, 0], [0.05, 0, 0], [-0.05, 0, 0]])
    assert JointMap.from_json(jm.to_json(), COCO17) == jm


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('nose = "Head"\nbogus = "Hips"\n', r"unknown keypoint 'bogus' for layout coco17; keypoints: nose, left_eye"),
        ('nose = { joint = "Head", offset = [1, 2] }\n', r"keypoint 'nose': offset must be 3 numbers"),
        ("nose = 5\n", r"keypoint 'nose' needs a joint name"),
        ("nose = \n", r"not valid TOML"),
        ('layout = "halpe26"\nnose = "Head"\n', r"the map is for layout halpe26, but the keypoints are coco17"),
        ('layout = "nope"\n', r"unknown keypoint layout 'nope'"),
    ],
)
def test_load_toml_bad_map(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(CaptureError, match=message) as err:
        JointMap.load_toml(path, COCO17)
    assert "\n" not in str(err.value) and str(err.value).startswith(str(path))


def test_map_naming_a_missing_joint_fails_on_resolve(tmp_path: Path) -> None:
    path = tmp_path / "map.toml"
    path.write_text('nose = "Snout"\n')
    jm = JointMap.load_toml(path, COCO17)
    with pytest.raises(CaptureError, match=r"joints the skeleton does not have: Snout; skeleton joints: Hips, Spine"):
        jm.resolve(bvh.default_skeleton().names)
    with pytest.raises(CaptureError, match="no such joint map file"):
        JointMap.load_toml(tmp_path / "nope.toml", COCO17)
    with pytest.raises(CaptureError, match="cannot read the joint map"):
        JointMap.load_toml(tmp_path, COCO17)
