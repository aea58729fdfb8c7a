"""OpenPose JSON folders written by hand (OpenPose's published part orders, independent of capture.layouts):
conversion by part name to Halpe-26 and COCO-17, the native layouts on request, and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import write_openpose_frame

from capture import BODY25, COCO17, HALPE26, CaptureError, Track2D, read_keypoints, write_keypoints

# OpenPose's published part orders (openpose doc/02_output.md), written out here independently of capture.layouts.
OPENPOSE_BODY25 = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
]
OPENPOSE_COCO18 = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
]
# OpenPose part -> our (COCO/Halpe) name; MidHip is Halpe's mid-hip "hip".
PART = {"Nose": "nose", "Neck": "neck", "MidHip": "hip"}
WORD = {"Shoulder": "shoulder", "Elbow": "elbow", "Wrist": "wrist", "Hip": "hip", "Knee": "knee", "Ankle": "ankle"}
WORD |= {"Eye": "eye", "Ear": "ear", "BigToe": "big_toe", "SmallToe": "small_toe", "Heel": "heel"}


def our_name(part: str) -> str:
    if part in PART:
        return PART[part]
    side = {"L": "left", "R": "right"}[part[0]]
    return f"{side}_{WORD[part[1:]]}"


@pytest.mark.parametrize(("parts", "target"), [(OPENPOSE_BODY25, HALPE26), (OPENPOSE_COCO18, COCO17)])
def test_openpose_folder_converts_by_name(tmp_path: Path, parts: list[str], target) -> None:
    folder = tmp_path / "op"
    folder.mkdir()
    # x = 10 * part index + frame, y = 1000 + part index; confidence 0.5, except part 3 missing (c = 0)
    for frame in (0, 2, 10):  # unpadded numbers: numeric order, not lexical ("f10" after "f2")
        flat = []
        for i, _ in enumerate(parts):
            flat += [10.0 * i + frame, 1000.0 + i, 0.0 if i == 3 else 0.5]
        write_openpose_frame(folder / f"f{frame}_keypoints.json", flat)
    write_openpose_frame(folder / "f5_keypoints.json", None)  # nobody in this frame
    (folder / "notes.txt").write_text("ignored")
    track = read_keypoints(folder, fps=30, width=1920, height=1080)
    assert track.layout is target and track.num_frames == 4
    frames = [0, 2, None, 10]
    for i, part in enumerate(parts):
        name = our_name(part)
        if name not in target.keypoints:
            assert part == "Neck" and target is COCO17
            continue
        k = target.index(name)
        for row, frame in enumerate(frames):
            if frame is None or i == 3:
                assert not track.valid[row, k]
            else:
                np.testing.assert_array_equal(track.xy[row, k], (10.0 * i + frame, 1000.0 + i))
                assert track.score[row, k] == 0.5
    covered = {our_name(p) for p in parts}
    for name in target.keypoints:
        if name not in covered:  # Halpe's "head": OpenPose has no such point
            assert not track.valid[:, target.index(name)].any()


def test_openpose_native_layout_on_request(tmp_path: Path) -> None:
    folder = tmp_path / "op"
    folder.mkdir()
    flat = [v for i in range(25) for v in (float(i), 2.0 * i, 1.0)]
    write_openpose_frame(folder / "x_000000000000_keypoints.json", flat)
    track = read_keypoints(folder, fps=30, width=100, height=100, layout="body25")
    assert track.layout is BODY25
    np.testing.assert_array_equal(track.xy[0, :, 0], np.arange(25))
    single = read_keypoints(folder / "x_000000000000_keypoints.json", fps=30, width=100, height=100)
    assert single.layout is HALPE26 and single.num_frames == 1
    assert single.xy[0, HALPE26.index("hip"), 0] == OPENPOSE_BODY25.index("MidHip")


def test_openpose_errors(tmp_path: Path) -> None:
    folder = tmp_path / "op"
    folder.mkdir()
    with pytest.raises(CaptureError, match=r"no OpenPose \*_keypoints.json"):
        read_keypoints(folder, fps=30, width=10, height=10)
    write_openpose_frame(folder / "a_0_keypoints.json", [1.0] * 60)
    with pytest.raises(CaptureError, match=r"a_0_keypoints.json: pose_keypoints_2d has 60 numbers; valid: 75"):
        read_keypoints(folder, fps=30, width=10, height=10)
    write_openpose_frame(folder / "a_0_keypoints.json", [1.0] * 75)
    write_openpose_frame(folder / "a_1_keypoints.json", [1.0] * 54)
    with pytest.raises(CaptureError, match="mixed layouts"):
        read_keypoints(folder, fps=30, width=10, height=10)
    (folder / "a_1_keypoints.json").write_text("{not json")
    with pytest.raises(CaptureError, match=r"a_1_keypoints.json:1: not valid JSON"):
        read_keypoints(folder, fps=30, width=10, height=10)
    write_openpose_frame(folder / "a_1_keypoints.json", [1.0, 1.0, 2.0] * 25)
    with pytest.raises(CaptureError, match=r"confidence is outside \[0, 1\]"):
        read_keypoints(folder, fps=30, width=10, height=10)
    with pytest.raises(CaptureError, match="already holds OpenPose"):
        write_keypoints(Track2D(COCO17, np.zeros((1, 17, 2)), np.ones((1, 17)), 30.0, 10, 10), folder, "openpose")
