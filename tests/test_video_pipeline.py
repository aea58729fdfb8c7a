"""`monocap video`: synthetic render -> colour-marker detection -> fit, against the truth; the real YOLO11n-pose
model on the shared clip; one-line errors (corrupt video, non-ONNX model, nobody in view) and Ctrl-C, each leaving
no output file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_MODEL, SHARED_VIDEO, require

import bvh

cv2 = pytest.importorskip("cv2")

FRAMES = 45
REALISTIC_GOAL_MM = 30.0  # issue 4's realistic-noise goal; issue 5: the video path within 1.5x of it
OUTPUT_NAMES = ["k.csv", "k.json", "out.actor.json", "out.bvh", "out.fit.json", "preview.mp4"]


def _run(*args) -> tuple[int, str, str]:
    """The CLI in-process, for module fixtures (capsys is per test)."""
    import contextlib
    import io

    from monocap.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def _one_line_error(code: int, err: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("monocap: error: "), err


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "walk"
    code, _, err = _run("synth", "--motion", "walk", "-o", out, "--frames", FRAMES, "--size", "640x480")
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def converted(synth_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("video")
    code, out, err = _run(
        "video", synth_dir / "video.mp4", "-o", folder / "out.bvh", "--camera", synth_dir / "camera.json",
        "--keypoints-out", folder / "k.csv", "--preview", folder / "preview.mp4",
        "--no-fit-proportions",  # the render's person is the built-in skeleton: given, like its camera
    )  # fmt: skip
    return code, out, err, folder


def test_writes_every_asked_output(converted):
    code, out, err, folder = converted
    assert code == 0, err
    assert sorted(p.name for p in folder.iterdir()) == OUTPUT_NAMES
    for name in ("out.bvh", "out.fit.json", "k.csv", "preview.mp4"):
        assert str(folder / name) in out
    side = json.loads((folder / "out.fit.json").read_text())
    assert side["detection"]["frames"] == FRAMES and side["detection"]["found"] == FRAMES
    assert side["inputs"]["model"] == "markers"
    # the marker finder's keypoints are projections: no detector's slow error raised the prior's weights
    assert side["options"]["slow_error"] == 0.0
    assert bvh.load(folder / "out.bvh").num_frames == FRAMES


def test_saved_keypoints_are_the_markers_of_the_render(converted, synth_dir):
    from capture import read_keypoints

    *_, folder = converted
    track = read_keypoints(folder / "k.csv")
    clean = np.load(synth_dir / "truth_joints.npz")["keypoints_clean"]
    assert (track.num_frames, track.width, track.height) == (FRAMES, 640, 480)
    err = np.linalg.norm(track.xy - clean, axis=-1)
    assert np.nanmedian(err) < 1.5  # the marker centres are the projected keypoints, to a pixel or so


def test_preview_has_the_video_beside_a_side_view(converted):
    *_, folder = converted
    cap = cv2.VideoCapture(str(folder / "preview.mp4"))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = cap.read()
    cap.release()
    assert ok and frames == FRAMES
    assert frame.shape == (480, 640 + 480, 3)


def test_synthetic_render_is_recovered_within_1_5x_the_realistic_goal(converted, synth_dir):
    *_, folder = converted
    result = bvh.load(folder / "out.bvh")
    truth = np.load(synth_dir / "truth_joints.npz")
    assert [str(n) for n in truth["joints"]] == list(result.skeleton.names)
    mpjpe = 1000.0 * float(np.linalg.norm(result.world_positions() - truth["positions"], axis=-1).mean())
    print(f"video path (markers, walk {FRAMES} frames 640x480, camera known): MPJPE {mpjpe:.1f} mm")
    assert mpjpe <= 1.5 * REALISTIC_GOAL_MM


def test_ctrl_c_in_the_last_stage_leaves_no_output(synth_dir, tmp_path, monkeypatch, cli):
    import monocap.preview

    def interrupted(frames, out_path, **kwargs):
        Path(out_path).write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(monocap.preview, "write_preview", interrupted)
    code, _, err = cli(
        "video", synth_dir / "video.mp4", "-o", tmp_path / "out.bvh", "--camera", synth_dir / "camera.json",
        "--keypoints-out", tmp_path / "k.csv", "--preview", tmp_path / "preview.mp4",
    )  # fmt: skip
    assert code == 130
    assert err.strip().splitlines()[-1] == "monocap: error: interrupted; no output was written"
    assert list(tmp_path.iterdir()) == []


def test_real_model_on_the_shared_clip(cli, tmp_path):
    video, model = require(SHARED_VIDEO), require(SHARED_MODEL)
    code, out, err = cli("video", video, "-o", tmp_path / "clip.bvh", "--model", model, "--end", "20")
    assert code == 0, err
    assert bvh.load(tmp_path / "clip.bvh").num_frames == 20
    side = json.loads((tmp_path / "clip.fit.json").read_text())
    assert side["focal_estimated"] is True
    assert side["detection"]["found"] == 20
    rmse = side["rmse_px"]
    print(f"yolo11n-pose on the first 20 frames of {video.name}: reprojection RMSE {rmse:.2f} px")
    assert rmse is not None and math.isfinite(rmse) and rmse < 15.0
    assert f"{rmse:.2f} px" in out


def test_corrupt_video_is_one_line_error(cli, tmp_path):
    bad = tmp_path / "in" / "bad.mp4"
    bad.parent.mkdir()
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 40)
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli("video", bad, "-o", out / "r.bvh", "--keypoints-out", out / "k.csv")
    _one_line_error(code, err)
    assert list(out.iterdir()) == []


def test_non_onnx_model_is_one_line_error(cli, synth_dir, tmp_path):
    model = tmp_path / "in" / "model.onnx"
    model.parent.mkdir()
    model.write_text("this is not an ONNX model\n")
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli("video", synth_dir / "video.mp4", "-o", out / "r.bvh", "--model", model)
    _one_line_error(code, err)
    assert list(out.iterdir()) == []


def test_video_with_nobody_is_one_line_error(cli, tmp_path):
    empty = tmp_path / "in" / "empty.mp4"
    empty.parent.mkdir()
    writer = cv2.VideoWriter(str(empty), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (160, 120))
    for i in range(8):
        writer.write(np.full((120, 160, 3), 120 + i, dtype=np.uint8))
    writer.release()
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli("video", empty, "-o", out / "r.bvh", "--preview", out / "p.mp4", "--model", "markers")
    _one_line_error(code, err)
    assert "no person found" in err
    assert list(out.iterdir()) == []


def test_error_during_detection_exits_cleanly_in_a_new_process(tmp_path):
    """The fit's warm-up thread is still importing JAX when a short video with nobody in it fails: the process must
    stop it before exiting (exiting inside JAX's native code aborted it: 'terminate called ...', exit code 134)."""
    import subprocess
    import sys

    model = require(SHARED_MODEL)  # a real model: detection ends (with the error) while the warm-up is under way
    empty = tmp_path / "empty.mp4"
    writer = cv2.VideoWriter(str(empty), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (320, 240))
    for i in range(20):
        writer.write(np.full((240, 320, 3), 120 + i, dtype=np.uint8))
    writer.release()
    cmd = [sys.executable, "-m", "monocap", "video", str(empty), "-o", str(tmp_path / "r.bvh"), "--model", str(model)]
    for _ in range(3):  # the abort came 2 times in 3 without the fix
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert run.returncode == 2, run.stderr
        assert run.stderr.strip().splitlines() == [run.stderr.strip()] and "no person found" in run.stderr
    assert not (tmp_path / "r.bvh").exists()


def test_error_during_detection_stops_and_joins_the_warm_up(cli, tmp_path, monkeypatch):
    """The mechanism behind the clean exit above, deterministically: a warm-up that runs until cancelled is
    cancelled and finished before the one-line error comes out."""
    import threading

    import solver

    seen: dict[str, object] = {}

    def slow_warm_up(*args, cancel: threading.Event, **kwargs) -> int:
        seen["thread"] = threading.current_thread()
        seen["cancelled"] = cancel.wait(timeout=60)
        return 0

    monkeypatch.setattr(solver, "warm_up", slow_warm_up)
    empty = tmp_path / "empty.mp4"
    writer = cv2.VideoWriter(str(empty), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (160, 120))
    for i in range(8):
        writer.write(np.full((120, 160, 3), 120 + i, dtype=np.uint8))
    writer.release()
    code, _, err = cli("video", empty, "-o", tmp_path / "r.bvh", "--model", "markers")
    _one_line_error(code, err)
    assert seen["cancelled"] is True and not seen["thread"].is_alive()


def test_camera_options_are_exclusive(cli, synth_dir, tmp_path):
    code, _, err = cli("video", synth_dir / "video.mp4", "-o", tmp_path / "r.bvh", "--fov", "50", "--focal", "600")
    _one_line_error(code, err)
    assert list(tmp_path.iterdir()) == []


def test_keypoints_out_whose_sidecar_is_the_fits_is_named_as_an_output_clash(cli, synth_dir, tmp_path):
    """Issue 26.8: `-o o10.bvh --keypoints-out o10.fit.csv` was refused as "would overwrite the input o10.fit.json";
    o10.fit.json is both outputs' sidecar (the BVH's diagnostics and the keypoints' .json), and the message says so."""
    code, _, err = cli(
        "video", synth_dir / "video.mp4", "-o", tmp_path / "o10.bvh", "--keypoints-out", tmp_path / "o10.fit.csv"
    )
    _one_line_error(code, err)
    assert "input" not in err
    assert f"{tmp_path / 'o10.fit.json'}: the diagnostics sidecar of -o" in err
    assert f"the sidecar of --keypoints-out {tmp_path / 'o10.fit.csv'} would both write this file" in err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def spied(monkeypatch):
    """Which of opening the video and detecting ran (the CLI is in-process, so the spies see it)."""
    import capture

    calls: list[str] = []
    real_open, real_detect = capture.open_video, capture.detect_video
    monkeypatch.setattr(capture, "open_video", lambda *a, **k: calls.append("open") or real_open(*a, **k))
    monkeypatch.setattr(capture, "detect_video", lambda *a, **k: calls.append("detect") or real_detect(*a, **k))
    return calls


def test_a_bad_camera_file_stops_before_the_video_is_opened(cli, synth_dir, tmp_path, spied):
    """Issue 26.3: `--camera missing.json` (or a JSON error) failed only after the whole detection."""
    broken = tmp_path / "broken.json"
    broken.write_text('{"width": 640, "height": 480,\n "fx": }\n')
    out = tmp_path / "out"
    for camera, needle in ((tmp_path / "missing.json", "no such camera file"), (broken, "broken.json:2:")):
        code, _, err = cli("video", synth_dir / "video.mp4", "-o", out / "r.bvh", "--camera", camera)
        _one_line_error(code, err)
        assert needle in err
    assert spied == [] and not out.exists()


def test_a_camera_of_another_shape_stops_before_detection(cli, synth_dir, tmp_path, spied):
    camera = json.loads((synth_dir / "camera.json").read_text())
    (tmp_path / "wide.json").write_text(json.dumps({**camera, "width": 1280, "height": 480}))
    code, _, err = cli("video", synth_dir / "video.mp4", "-o", tmp_path / "r.bvh", "--camera", tmp_path / "wide.json")
    _one_line_error(code, err)
    assert "another aspect ratio" in err and "640x480" in err
    assert spied == ["open"]


def test_existing_outputs_need_force_and_are_refused_before_the_video_is_opened(cli, synth_dir, tmp_path, spied):
    (tmp_path / "r.fit.json").write_text("{}\n")
    code, _, err = cli("video", synth_dir / "video.mp4", "-o", tmp_path / "r.bvh")
    _one_line_error(code, err)
    assert "r.fit.json: the diagnostics sidecar of -o" in err and "pass --force" in err
    assert (tmp_path / "r.fit.json").read_text() == "{}\n" and spied == []


def test_missing_model_detector_or_map_files_stop_before_the_video_is_opened(cli, synth_dir, tmp_path, spied):
    (tmp_path / "bad.toml").write_text("left_knee = \n")
    for args, needle in (
        (("--model", tmp_path / "missing.onnx"), "--model"),
        (("--model", "rtmpose-m", "--detector", tmp_path / "det.onnx"), "--detector"),
        (("--map", tmp_path / "missing.toml"), "no such joint map file"),
        (("--map", tmp_path / "bad.toml"), "not valid TOML"),
    ):
        code, _, err = cli("video", synth_dir / "video.mp4", "-o", tmp_path / "out" / "r.bvh", *args)
        _one_line_error(code, err)
        assert needle in err, err
    assert spied == [] and not (tmp_path / "out").exists()
