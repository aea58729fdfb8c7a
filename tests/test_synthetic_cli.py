"""`monocap synth`: the files it writes, --list, BVH files as sources (own units and up axis), and bad options
(one-line message listing the valid choices, exit 2, nothing left in the output folder)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
import synthetic


def test_synth_writes_the_capture_folder(cli, tmp_path):
    out = tmp_path / "cap"
    code, _, err = cli(
        "synth", "--motion", "squat", "-o", out, "--frames", "8", "--fps", "20", "--size", "320x240",
        "--noise", "1.5", "--dropout", "0.1", "--seed", "3", "--azimuth", "20", "--layout", "halpe26",
    )  # fmt: skip
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(synthetic.CAPTURE_FILES)
    info = json.loads((out / "capture.json").read_text())
    assert info["motion"] == "squat" and info["seed"] == 3 and info["layout"] == "halpe26"
    assert info["noise"]["pixel_sigma"] == 1.5 and info["noise"]["dropout"] == 0.1
    assert info["joint_map"]["left_knee"] == {"joint": "LeftLeg", "offset": [0.0, 0.0, 0.0]}
    assert len(info["marker_colors"]) == 26
    assert json.loads((out / "keypoints.json").read_text()) == {
        "fps": 20.0,
        "width": 320,
        "height": 240,
        "layout": "halpe26",
    }
    truth = bvh.load(out / "truth.bvh")
    assert truth.num_frames == 8 and truth.fps == pytest.approx(20.0)
    npz = np.load(out / "truth_joints.npz")
    np.testing.assert_allclose(npz["positions"], truth.world_positions(), atol=1e-9)
    assert list(npz["joints"]) == list(truth.skeleton.names)
    # the same command again gives the same files (every random choice follows --seed)
    again = tmp_path / "again"
    cli("synth", "--motion", "squat", "-o", again, "--frames", "8", "--fps", "20", "--size", "320x240", "--noise",
        "1.5", "--dropout", "0.1", "--seed", "3", "--azimuth", "20", "--layout", "halpe26", "--no-video")  # fmt: skip
    assert (again / "keypoints.csv").read_text() == (out / "keypoints.csv").read_text()
    assert not (again / "video.mp4").exists()


def test_list(cli):
    code, out, _ = cli("synth", "--list")
    assert code == 0
    lines = out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(synthetic.BUILTIN_MOTIONS)


def test_bvh_file_in_its_own_units_and_up_axis(cli, tmp_path):
    path = require(SHARED_BVH / "cmu_cgspeed" / "01_01.bvh")
    source = bvh.load(path)
    guess = bvh.guess_units(source)
    out = tmp_path / "cmu"
    code, _, err = cli("synth", path, "-o", out, "--frames", "20", "--no-video", "--size", "320x240")
    assert code == 0, err
    truth = bvh.load(out / "truth.bvh")
    assert truth.skeleton.names == source.skeleton.names
    np.testing.assert_allclose(truth.values, source.values[:20], atol=1e-5)
    cam = json.loads((out / "camera.json").read_text())
    R = np.array(cam["R_cam_world"])
    up = np.zeros(3)
    up["XYZ".index(guess.up_axis[1])] = 1.0 if guess.up_axis[0] == "+" else -1.0
    assert R[1] @ up < -0.9  # the file's up axis points up in the image (camera y is down)
    track = np.loadtxt(out / "keypoints.csv", delimiter=",", skiprows=1, usecols=(2, 3))
    assert np.all((track[:, 0] > 0) & (track[:, 0] < 320) & (track[:, 1] > 0) & (track[:, 1] < 240))
    # --distance is in metres: twice the distance, about half the figure's size in pixels
    near, far = tmp_path / "near", tmp_path / "far"
    for folder, d in ((near, "6"), (far, "12")):
        assert cli("synth", path, "-o", folder, "--frames", "2", "--no-video", "--distance", d)[0] == 0
    spans = []
    for folder in (near, far):
        xy = np.loadtxt(folder / "keypoints.csv", delimiter=",", skiprows=1, usecols=(3,))
        spans.append(np.ptp(xy))
    assert spans[0] / spans[1] == pytest.approx(2.0, rel=0.15)
    pos = json.loads((near / "camera.json").read_text())
    eye = -np.array(pos["R_cam_world"]).T @ np.array(pos["t_cam_world"])
    centre = truth.world_positions()[:2].reshape(-1, 3).mean(axis=0)
    horizontal = (eye - centre) - up * ((eye - centre) @ up)
    assert np.linalg.norm(horizontal) * guess.metres_per_unit == pytest.approx(6.0, rel=0.1)


def _assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("monocap: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_unknown_motion(cli, tmp_path):
    out = tmp_path / "x"
    code, _, err = cli("synth", "--motion", "moonwalk", "-o", out)
    _assert_one_line_error(code, err, "moonwalk", "walk, jumping_jacks, golf_swing, squat, arm_raises, turn")
    assert not out.exists()


def test_unmappable_bvh(cli, tmp_path):
    path = require(SHARED_BVH / "fairmotion_writer" / "sinusoidal.bvh")
    out = tmp_path / "x"
    out.mkdir()
    code, _, err = cli("synth", path, "-o", out)
    _assert_one_line_error(code, err, "cannot map", "left_shoulder", "skeleton joints: ")
    assert list(out.iterdir()) == []


def test_camera_that_sees_nothing(cli, tmp_path):
    out = tmp_path / "x"
    code, _, err = cli("synth", "--motion", "arm_raises", "-o", out, "--fov", "1", "--distance", "5")
    _assert_one_line_error(code, err, "sees none of the keypoints", "field of view (1-179 degrees)")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--size", "640by480"), "WIDTHxHEIGHT"),
        (("--layout", "coco99"), "valid: coco17, halpe26, blazepose33"),
        (("--dropout", "2"), "between 0 and 1"),
        (("--fov", "200"), "between 1 and 179"),
    ],
)
def test_bad_options(cli, tmp_path, args, needle):
    out = tmp_path / "x"
    code, _, err = cli("synth", "--motion", "walk", "-o", out, "--frames", "3", *args)
    _assert_one_line_error(code, err, needle)
    assert not out.exists()


def test_keypoints_leaving_the_frame_warn(cli, tmp_path):
    out = tmp_path / "x"
    code, _, err = cli("synth", "--motion", "walk", "-o", out, "--frames", "10", "--distance", "1.2", "--no-video")
    assert code == 0
    assert "monocap: warning:" in err and "outside the image" in err


def test_the_output_folder_rule(cli, tmp_path):
    """Issue 26.6: synth wrote into any folder. Now: new or empty; an earlier synth folder only with --force (and
    then a stale video goes); never a folder holding anything else, --force or not."""
    args = ("synth", "--motion", "walk", "--frames", "3", "--size", "160x120")
    out = tmp_path / "new" / "cap"
    assert cli(*args, "-o", out)[0] == 0
    code, _, err = cli(*args, "-o", out, "--no-video")
    _assert_one_line_error(code, err, "earlier monocap synth output", "--force")
    assert (out / "video.mp4").exists()
    code, _, err = cli(*args, "-o", out, "--no-video", "--force")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(set(synthetic.CAPTURE_FILES) - {"video.mp4"})
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep\n")
    (mine / "capture.json").write_text("{}\n")
    for extra in ((), ("--force",)):
        code, _, err = cli(*args, "-o", mine, *extra)
        _assert_one_line_error(code, err, "did not write (notes.txt)", "new or empty folder")
    assert sorted(p.name for p in mine.iterdir()) == ["capture.json", "notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli(*args, "-o", empty, "--no-video")[0] == 0


def test_output_is_spelled_as_in_every_command(cli, tmp_path):
    """Issue 26.5: -o/--output (the old --out still works, hidden); the camera's height is --camera-height, so that
    --height always means the body's."""
    code, out, _ = cli("synth", "--help")
    assert code == 0 and "-o, --output" in out and "--out " not in out and "--camera-height" in out
    assert "--height" not in out.replace("--camera-height", "")
    for flag in ("--output", "--out"):
        folder = tmp_path / flag.strip("-")
        code, _, err = cli("synth", "--motion", "turn", flag, folder, "--frames", "2", "--no-video")
        assert code == 0 and (folder / "capture.json").exists(), err
    code, _, err = cli("synth", "--motion", "turn", "-o", tmp_path / "h", "--height", "2", "--no-video")
    _assert_one_line_error(code, err, "No such option: --height", "--camera-height", "see monocap synth --help")
    high, low = tmp_path / "high", tmp_path / "low"
    for folder, h in ((high, "2.5"), (low, "0.5")):
        code, _, err = cli("synth", "--motion", "turn", "-o", folder, "--frames", "2", "--no-video",
                           "--camera-height", h)  # fmt: skip
        assert code == 0, err
    eyes = []
    for folder in (high, low):
        cam = json.loads((folder / "camera.json").read_text())
        eyes.append(-np.array(cam["R_cam_world"]).T @ np.array(cam["t_cam_world"]))
    assert eyes[0][1] - eyes[1][1] == pytest.approx(2.0, abs=1e-6)  # metres apart above the same floor
    assert eyes[0][1] == pytest.approx(2.5, abs=0.01)


@pytest.mark.parametrize("size", ["640x480", "480x640"])
def test_fov_is_across_the_long_side(cli, tmp_path, size):
    """Issue 26.7: --fov is the field of view across the image's long side, in synth as in video and fit."""
    out = tmp_path / "cap"
    code, _, err = cli("synth", "--motion", "walk", "-o", out, "--frames", "2", "--no-video", "--size", size,
                       "--fov", "60")  # fmt: skip
    assert code == 0, err
    cam = json.loads((out / "camera.json").read_text())
    assert cam["fx"] == pytest.approx(320.0 / np.tan(np.radians(30.0)), rel=1e-9)  # 640 px across 60 degrees
    assert cam["fy"] == pytest.approx(cam["fx"], rel=1e-9)


def test_one_frame_is_one_frame(cli, tmp_path):
    code, out, err = cli("synth", "--motion", "walk", "-o", tmp_path / "c", "--frames", "1", "--no-video")
    assert code == 0, err
    assert ": 1 frame of walk" in out
