"""The built-in default skeleton: file and table agree; 1.75 m, Y up, ZXY everywhere, T-pose at zero rotation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_bvh_reference_fk import reference_fk, reference_parse

import bvh
from bvh import default

H = 1.75


def _ref() -> dict:
    return reference_parse(Path(bvh.default_skeleton_path()).read_text(encoding="utf-8"))


def test_file_agrees_with_the_table():
    ref = _ref()
    names = [j["name"] for j in ref["joints"]]
    assert sorted(names) == sorted(default.DEFAULT_TABLE)
    for joint in ref["joints"]:
        parent, fractions = default.DEFAULT_TABLE[joint["name"]]
        assert (names[joint["parent"]] if joint["parent"] >= 0 else None) == parent
        np.testing.assert_allclose(joint["offset"], np.array(fractions) * H, atol=1e-12)
    sites = {names[s["parent"]]: s["offset"] for s in ref["sites"]}
    assert sorted(sites) == sorted(default.END_SITES)
    for joint, offset in sites.items():
        np.testing.assert_allclose(offset, np.array(default.END_SITES[joint]) * H, atol=1e-12)
    assert default.HEIGHT_M == H


def test_table_uses_winters_segment_fractions():
    """Winter (2009) Fig. 4.1, as fractions of stature: the table's segments add up to them."""
    t = {name: np.array(offset) for name, (_, offset) in default.DEFAULT_TABLE.items()}
    e = {name: np.array(offset) for name, offset in default.END_SITES.items()}
    assert np.isclose(t["Hips"][1], 0.530)  # greater trochanter height
    assert np.isclose(-t["LeftLeg"][1], 0.530 - 0.285)  # knee height 0.285
    assert np.isclose(-t["LeftFoot"][1], 0.285 - 0.039)  # ankle height 0.039
    assert np.isclose(np.linalg.norm(t["LeftForeArm"]), 0.186)  # upper arm
    assert np.isclose(np.linalg.norm(t["LeftHand"]), 0.146)  # forearm
    assert np.isclose(np.linalg.norm(e["LeftHand"]), 0.108)  # hand
    shoulder = t["Hips"] + t["Spine"] + t["Spine1"] + t["LeftShoulder"] + t["LeftArm"]
    assert np.isclose(shoulder[1], 0.818)  # shoulder height
    head_top = t["Hips"] + t["Spine"] + t["Spine1"] + t["Neck"] + t["Head"] + e["Head"]
    assert np.isclose(head_top[1], 1.0)


def test_default_motion_is_a_t_pose_of_175_m_y_up_zxy():
    motion = bvh.default_motion()
    sk = motion.skeleton
    assert bvh.default_skeleton().same_hierarchy(sk)
    assert 20 <= sk.num_joints <= 31
    for name in ("Hips", "Spine", "Neck", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftShoulder",
                 "LeftArm", "LeftForeArm", "LeftHand", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
                 "RightShoulder", "RightArm", "RightForeArm", "RightHand"):  # fmt: skip
        sk.index(name)
    assert all(sk.rotation_order(j) == "ZXY" for j in range(sk.num_joints))
    assert np.all(motion.values[:, 3:] == 0)
    ref = _ref()
    positions, sites = reference_fk(ref, ref["rows"][0])  # independent FK of the file's one frame
    p = {name: positions[i] for i, name in enumerate(sk.names)}
    site = {sk.names[s.parent]: sites[n] for n, s in enumerate(sk.end_sites)}
    ground = p["LeftFoot"][1] - 0.039 * H  # ankle height above the floor (Winter)
    assert np.isclose(site["Head"][1] - ground, H, atol=1e-9)
    assert np.isclose(ground, 0.0, atol=1e-9)
    assert 0 <= site["LeftToeBase"][1] < 0.03 and 0 <= p["LeftToeBase"][1] < 0.03
    assert site["Head"][1] > p["Head"][1] > p["Neck"][1] > p["Hips"][1]  # Y up
    for side, sign in (("Left", 1.0), ("Right", -1.0)):  # arms along +-X, legs straight down, feet forward +Z
        arm = site[f"{side}Hand"] - p[f"{side}Arm"]
        np.testing.assert_allclose(arm / np.linalg.norm(arm), [sign, 0, 0], atol=1e-12)
        leg = p[f"{side}Foot"] - p[f"{side}UpLeg"]
        np.testing.assert_allclose(leg / np.linalg.norm(leg), [0, -1, 0], atol=1e-12)
        assert site[f"{side}ToeBase"][2] > p[f"{side}Foot"][2] + 0.2
    np.testing.assert_allclose(motion.world_positions()[0], positions, atol=1e-12)
    guess = bvh.guess_units(motion)
    assert guess.up_axis == "+Y" and guess.unit == "m"
