"""`monocap calibrate VIDEO -o actor.json` (issue 25): a rendered take of a person built unlike the built-in skeleton
gives a profile whose segment lengths are the person's (closer than the built-in skeleton's), which `--actor`
takes; an A- or T-pose is found where the arms are held out and not where they hang; bad outputs are refused in
one line with nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import bvh
import solver
import synthetic
from monocap.commands.calibrate import capture_pose
from solver.target import stature

FRAMES = 40


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> tuple[Path, dict, float]:
    out = tmp_path_factory.mktemp("calibration")
    motion = synthetic.builtin_motion("walk", duration=FRAMES / 30.0, fps=30.0, seed=3)
    props = synthetic.random_proportions(np.random.default_rng([7, 25]))
    cap = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(width=480, height=360, azimuth_deg=30.0), proportions=props
    )
    synthetic.write_capture(cap, out, video=True)
    return out, json.loads((out / "capture.json").read_text()), stature(cap.motion.skeleton)[0]


def test_calibrate_measures_the_persons_lengths(take, cli, tmp_path):
    folder, info, height = take
    out = tmp_path / "me.actor.json"
    code, stdout, err = cli("calibrate", folder / "video.mp4", "-o", out, "--model", "markers", "--camera",
                            folder / "camera.json", "--height", f"{height:.4f}")  # fmt: skip
    assert code == 0, err
    assert "Reuse it with --actor" in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["me.actor.json"]  # the take's BVH and sidecar are gone
    profile = json.loads(out.read_text())
    assert profile["source"] == "prior" and profile["height_m"] == pytest.approx(height, abs=2e-3)
    truth = info["segment_lengths"]
    jm = synthetic.default_joint_map(bvh.default_motion())
    default = solver.segment_lengths(bvh.default_skeleton(), jm)
    errors = [abs(profile["segments"][k] / truth[k] - 1) for k in truth]
    default_errors = [abs(default[k] / truth[k] - 1) for k in truth]
    assert np.median(errors) < 0.10, errors
    assert np.median(errors) < np.median(default_errors)
    # the profile is what --actor reads: a fit of the same take on it writes the same lengths
    again = tmp_path / "again" / "take.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", again, "--actor", out, "--smooth", "0",
                       "--camera", folder / "camera.json")  # fmt: skip
    assert code == 0, err
    got = solver.segment_lengths(bvh.load(again).skeleton, jm)
    for k, v in profile["segments"].items():
        assert got[k] == pytest.approx(v, rel=5e-3)


@pytest.mark.parametrize("name", ["me.txt", "exists.json"])
def test_bad_outputs_are_refused_and_nothing_is_written(take, cli, tmp_path, name):
    folder, _, _ = take
    out = tmp_path / name
    if name == "exists.json":
        out.write_text("keep me")
    code, _, err = cli("calibrate", folder / "video.mp4", "-o", out, "--model", "markers")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert ".json" in err if name == "me.txt" else "--force" in err
    assert (out.read_text() == "keep me") if name == "exists.json" else not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ([name] if name == "exists.json" else [])


def _arms(frames: int, raise_deg: float) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """COCO-17 2D points of a front view: hips and shoulders fixed, both arms straight at ``raise_deg`` from
    hanging down (image y down)."""
    from capture import COCO17

    names = tuple(COCO17.keypoints)
    xy = np.zeros((frames, len(names), 2))
    place = {"left_hip": (330, 400), "right_hip": (270, 400), "left_shoulder": (340, 200),
             "right_shoulder": (260, 200)}  # fmt: skip
    for k, v in place.items():
        xy[:, names.index(k)] = v
    a = np.radians(raise_deg)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        sh = np.array(place[f"{side}_shoulder"], dtype=float)
        d = np.array([sign * np.sin(a), np.cos(a)])
        xy[:, names.index(f"{side}_elbow")] = sh + 80 * d
        xy[:, names.index(f"{side}_wrist")] = sh + 160 * d
    return xy, np.ones(xy.shape[:2]), names


def test_a_t_pose_is_found_and_hanging_arms_are_not():
    xy, score, names = _arms(30, 90.0)
    assert capture_pose(xy, score, names, 30.0) == (0, 29)
    xy, score, names = _arms(30, 45.0)  # an A-pose
    assert capture_pose(xy, score, names, 30.0) == (0, 29)
    xy, score, names = _arms(30, 10.0)  # arms hanging
    assert capture_pose(xy, score, names, 30.0) is None
    xy, score, names = _arms(30, 90.0)
    xy[5:, names.index("left_wrist")] += np.arange(25)[:, None] * 20.0  # the arm leaves the pose after 5 frames
    assert capture_pose(xy, score, names, 30.0) is None  # 5 frames: under 0.3 s
