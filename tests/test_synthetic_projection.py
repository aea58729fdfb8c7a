"""Clean keypoints are exact: keypoints.csv == pinhole(reference FK of truth.bvh) within 1e-6 px; with distortion,
cv2.projectPoints. The FK and the BVH reading here are written from the format's semantics, not with `bvh`."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import synthetic
from capture import HALPE26


def _rot(axis: str, deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _read_bvh(text: str) -> tuple[list[str], list[int], list[np.ndarray], list[list[str]], np.ndarray]:
    tokens = text.split()
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    i = 0
    pending = None
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            pending = tokens[i + 1]
            i += 2
        elif tok == "End":
            pending = None  # an End Site: skip its block
            depth = 0
            while True:
                i += 1
                if tokens[i] == "{":
                    depth += 1
                elif tokens[i] == "}":
                    depth -= 1
                    if depth == 0:
                        break
            i += 1
        elif tok == "{":
            names.append(pending)
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append([])
            stack.append(len(names) - 1)
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            offsets[stack[-1]] = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            channels[stack[-1]] = tokens[i + 2 : i + 2 + n]
            i += 2 + n
        else:
            i += 1
    frames = int(tokens[tokens.index("Frames:") + 1])
    start = tokens.index("Time:") + 2
    values = np.array([float(v) for v in tokens[start:]]).reshape(frames, -1)
    return names, parents, offsets, channels, values


def _reference_fk(bvh_text: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    names, parents, offsets, channels, values = _read_bvh(bvh_text)
    frames, joints = values.shape[0], len(names)
    pos = np.zeros((frames, joints, 3))
    rot = np.zeros((frames, joints, 3, 3))
    for f in range(frames):
        col = 0
        for j in range(joints):
            local_r = np.eye(3)
            local_t = offsets[j].copy()
            for ch in channels[j]:
                v = values[f, col]
                col += 1
                if ch.endswith("position"):
                    local_t["XYZ".index(ch[0])] = v
                else:
                    local_r = local_r @ _rot(ch[0], v)
            p = parents[j]
            if p < 0:
                rot[f, j], pos[f, j] = local_r, local_t
            else:
                rot[f, j] = rot[f, p] @ local_r
                pos[f, j] = pos[f, p] + rot[f, p] @ local_t
    return names, pos, rot


def _read_long_csv(path) -> dict[tuple[int, str], tuple[float, float]]:
    out = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row["x"]:
                out[(int(row["frame"]), row["keypoint"])] = (float(row["x"]), float(row["y"]))
    return out


@pytest.fixture(scope="module")
def clean_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    motion = synthetic.builtin_motion("golf_swing", duration=1.0, fps=15.0, seed=3)
    capture = synthetic.make_capture(
        motion,
        layout=HALPE26,
        placement=synthetic.CameraPlacement(azimuth_deg=35.0, width=320, height=240),
        name="golf",
    )
    synthetic.write_capture(capture, out, video=False)
    return out


def test_clean_keypoints_of_a_real_file_through_the_cli(cli, tmp_path):
    """A Mixamo file (cm, 55 joints, End Sites) through `monocap synth`: the same exactness."""
    path = require(SHARED_BVH / "mixamo" / "test_freebvh.bvh")
    code, _, err = cli("synth", path, "-o", tmp_path, "--frames", "6", "--no-video", "--azimuth", "-60",
                       "--layout", "blazepose33")  # fmt: skip
    assert code == 0, err
    test_clean_keypoints_equal_the_pinhole_projection_of_truth(tmp_path, min_keypoints=30)


def test_clean_keypoints_equal_the_pinhole_projection_of_truth(clean_folder, min_keypoints=20):
    names, pos, rot = _reference_fk((clean_folder / "truth.bvh").read_text())
    cam = json.loads((clean_folder / "camera.json").read_text())
    info = json.loads((clean_folder / "capture.json").read_text())
    R, t = np.array(cam["R_cam_world"]), np.array(cam["t_cam_world"])
    assert cam["distortion"] is None
    kp = _read_long_csv(clean_folder / "keypoints.csv")
    frames = pos.shape[0]
    checked = 0
    for key, entry in info["joint_map"].items():
        j = names.index(entry["joint"])
        for f in range(frames):
            world = pos[f, j] + rot[f, j] @ np.array(entry["offset"])
            X, Y, Z = R @ world + t
            u, v = cam["fx"] * X / Z + cam["cx"], cam["fy"] * Y / Z + cam["cy"]
            x, y = kp[(f, key)]
            assert abs(x - u) < 1e-6 and abs(y - v) < 1e-6, (key, f, x - u, y - v)
            checked += 1
    assert checked == frames * len(info["joint_map"]) and len(info["joint_map"]) >= min_keypoints
    assert len(kp) == checked  # nothing else is in the file


def test_distorted_projection_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    motion = synthetic.builtin_motion("jumping_jacks", duration=0.5, fps=10.0)
    dist = (-0.25, 0.08, 0.001, -0.0015, -0.01)
    capture = synthetic.make_capture(
        motion,
        placement=synthetic.CameraPlacement(width=400, height=300, distortion=dist, fov_deg=70.0),
    )
    cam = capture.camera
    pts = capture.points_world.reshape(-1, 3)
    rvec, _ = cv2.Rodrigues(cam.R_cam_world)
    expected, _ = cv2.projectPoints(pts, rvec, cam.t_cam_world, cam.K, np.array(dist))
    got = capture.clean.xy.reshape(-1, 2)
    assert np.max(np.abs(got - expected.reshape(-1, 2))) < 1e-6
    # and the distortion really acts: the ideal pinhole differs by pixels
    pinhole, _ = cv2.projectPoints(pts, rvec, cam.t_cam_world, cam.K, None)
    assert np.max(np.abs(got - pinhole.reshape(-1, 2))) > 1.0


def test_keypoints_file_reads_back_as_the_track(clean_folder):
    from capture.keypoint_files import read_keypoints

    track = read_keypoints(clean_folder / "keypoints.csv")
    assert track.layout.name == "halpe26" and (track.width, track.height) == (320, 240) and track.fps == 15.0
    npz = np.load(clean_folder / "truth_joints.npz")
    assert np.array_equal(track.xy, npz["keypoints_clean"], equal_nan=True)
    assert npz["positions"].shape == (track.num_frames, len(npz["joints"]), 3)
