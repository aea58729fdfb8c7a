"""`monocap fit`: a synthetic capture's keypoints -> BVH on the default skeleton, its sidecar, its accuracy against
the truth (recomputed here from world positions), and one-line errors that leave no output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_BVH, require

import bvh
import synthetic

FRAMES = 45
CLEAN_GOAL_MM = 10.0  # issue 4's goal for the clean round trip (not met yet, see REGRESSION_BOUND_MM)
# Measured 33 mm on the observed joints at azimuth 0 (the frontal view; the hands' forward/backward depth ambiguity
# dominates, see docs/accuracy.md). This bound catches regressions; issue 4 stays open until the
# 10 mm goal holds.
REGRESSION_BOUND_MM = 45.0


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("walk")
    motion = synthetic.builtin_motion("walk", duration=FRAMES / 30.0, fps=30.0)
    cap = synthetic.make_capture(motion, placement=synthetic.CameraPlacement(width=640, height=480), name="walk")
    synthetic.write_capture(cap, out, video=False)
    return out


@pytest.fixture(scope="module")
def fitted(capture_dir, tmp_path_factory):
    """One `monocap fit --camera --no-fit-proportions` run (the JAX compile happens once here): (exit code, stdout,
    stderr, BVH path)."""
    from monocap.cli import main

    out = tmp_path_factory.mktemp("fit") / "result.bvh"
    import contextlib
    import io

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(
            ["fit", str(capture_dir / "keypoints.csv"), "-o", str(out), "--camera", str(capture_dir / "camera.json"),
             "--no-fit-proportions"]  # the capture's person is the built-in skeleton: given, like its camera
        )  # fmt: skip
    return code, stdout.getvalue(), stderr.getvalue(), out


def _one_line_error(code: int, err: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("monocap: error: "), err


def test_writes_a_bvh_on_exactly_the_default_skeleton(fitted):
    code, _, err, out = fitted
    assert code == 0, err
    result = bvh.load(out)
    ref = bvh.default_skeleton()
    sk = result.skeleton
    assert sk.names == ref.names
    assert list(sk.parents) == list(ref.parents)
    np.testing.assert_allclose(sk.offsets, ref.offsets, atol=1e-6)
    assert [tuple(c) for c in sk.channels] == [tuple(c) for c in ref.channels]
    assert result.num_frames == FRAMES
    assert math.isclose(result.fps, 30.0, rel_tol=1e-6)


def test_sidecar_holds_diagnostics_camera_map_inputs_and_options(fitted, capture_dir):
    code, out_text, _, out = fitted
    assert code == 0
    side = out.with_name("result.fit.json")
    data = json.loads(side.read_text())
    for key in (
        "rmse_px",
        "focal_px",
        "focal_estimated",
        "focal_typical",
        "flagged_share",
        "flags",
        "reprojection_px",
        "weight",
        "camera",
        "joint_map",
        "inputs",
        "options",
        "keypoints",
    ):
        assert key in data, key
    assert data["inputs"]["keypoints"] == str(capture_dir / "keypoints.csv")
    assert data["options"]["camera"] == str(capture_dir / "camera.json")
    assert data["options"]["smooth"] == 1.0
    assert data["options"]["slow_error"] is None  # a learned detector's, FitConfig's default
    assert data["options"]["contacts"] is True and 0.0 < data["contact_share"] <= 1.0  # the walk's planted feet
    runs = data["planted"]  # the stance phases: [first, last] frame runs per ankle, in order, inside the clip
    assert set(runs) == {"left_ankle", "right_ankle"} and all(runs.values())
    for spans in runs.values():
        flat = [f for span in spans for f in span]
        assert flat == sorted(flat) and flat[0] >= 0 and flat[-1] < FRAMES
    truth_cam = json.loads((capture_dir / "camera.json").read_text())
    assert data["camera"]["fx"] == pytest.approx(truth_cam["fx"])
    assert data["focal_estimated"] is False and data["focal_typical"] is False
    assert set(data["joint_map"]) == set(data["keypoints"])  # every COCO-17 keypoint maps on the default skeleton
    # the overall RMSE is the RMS of the per-frame, per-keypoint errors of the same file
    errors = np.array([[np.nan if v is None else v for v in row] for row in data["reprojection_px"]])
    assert errors.shape == (FRAMES, 17)
    assert data["rmse_px"] == pytest.approx(float(np.sqrt(np.nanmean(errors**2))), rel=1e-2, abs=1e-3)
    # the printed summary states the same figures and both paths
    assert f"{data['rmse_px']:.2f} px" in out_text and str(out) in out_text and str(side) in out_text
    covered = {f for spans in data["planted"].values() for a, b in spans for f in range(a, b + 1)}
    assert f"a foot planted in {100 * len(covered) / FRAMES:.0f}%" in out_text


def test_clean_round_trip_accuracy(fitted, capture_dir):
    _, _, _, out = fitted
    result = bvh.load(out)
    truth = np.load(capture_dir / "truth_joints.npz")
    names = [str(n) for n in truth["joints"]]
    assert names == list(result.skeleton.names)
    observed = sorted(
        {entry["joint"] for entry in json.loads((capture_dir / "capture.json").read_text())["joint_map"].values()}
    )
    idx = [names.index(j) for j in observed]
    err_mm = 1000.0 * np.linalg.norm(result.world_positions()[:, idx] - truth["positions"][:, idx], axis=-1)
    mpjpe = float(err_mm.mean())
    print(f"clean round trip, walk {FRAMES} frames 640x480: MPJPE {mpjpe:.1f} mm (goal {CLEAN_GOAL_MM} mm)")
    assert mpjpe <= REGRESSION_BOUND_MM


def test_no_contacts_holds_no_foot(cli, capture_dir, tmp_path):
    out = tmp_path / "free.bvh"
    code, _, err = cli("fit", capture_dir / "keypoints.csv", "-o", out, "--no-contacts")
    assert code == 0, err
    data = json.loads(out.with_name("free.fit.json").read_text())
    assert data["options"]["contacts"] is False and data["contact_share"] == 0.0 and data["planted"] == {}
    assert bvh.load(out).num_frames == FRAMES


def _no_outputs(folder: Path) -> None:
    assert sorted(p.name for p in folder.iterdir()) == []


def test_camera_fov_and_focal_are_exclusive(cli, capture_dir, tmp_path):
    code, _, err = cli(
        "fit",
        capture_dir / "keypoints.csv",
        "-o",
        tmp_path / "r.bvh",
        "--camera",
        capture_dir / "camera.json",
        "--focal",
        "700",
    )
    _one_line_error(code, err)
    assert "mutually exclusive" in err
    _no_outputs(tmp_path)


@pytest.mark.parametrize(
    ("option", "value"),
    [("--smooth", "-1"), ("--smooth", "1000"), ("--smooth", "nan"),
     ("--slow-error", "-0.01"), ("--slow-error", "0.5"), ("--slow-error", "nan")],
)  # fmt: skip
def test_weights_out_of_range_are_one_line_errors_and_no_output(cli, capture_dir, tmp_path, option, value):
    code, _, err = cli("fit", capture_dir / "keypoints.csv", "-o", tmp_path / "r.bvh", option, value)
    _one_line_error(code, err)
    assert f"{option} {value}" in err and "between 0" in err
    _no_outputs(tmp_path)


def test_bad_csv_is_one_line_error_and_no_output(cli, tmp_path):
    bad = tmp_path / "in" / "bad.csv"
    bad.parent.mkdir()
    bad.write_text("frame,keypoint,x,y,score\n0,nose,12,oops,1\n")
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli("fit", bad, "-o", out / "r.bvh", "--fps", "30", "--size", "640x480")
    _one_line_error(code, err)
    assert "bad.csv:2" in err
    _no_outputs(out)


def test_unmappable_skeleton_is_one_line_error_and_no_output(cli, capture_dir, tmp_path):
    skeleton = require(SHARED_BVH / "fairmotion_writer" / "sinusoidal.bvh")
    code, _, err = cli("fit", capture_dir / "keypoints.csv", "-o", tmp_path / "r.bvh", "--skeleton", skeleton)
    _one_line_error(code, err)
    _no_outputs(tmp_path)


def test_track_without_keypoints_is_one_line_error_and_no_output(cli, tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    rows = ["frame,keypoint,x,y,score"] + [f"{t},nose,,," for t in range(10)]
    (folder / "empty.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli(
        "fit", folder / "empty.csv", "-o", out / "r.bvh", "--fps", "30", "--size", "640x480", "--layout", "coco17"
    )
    _one_line_error(code, err)
    _no_outputs(out)


def test_ctrl_c_during_the_fit_exits_130_and_writes_nothing(cli, capture_dir, tmp_path, monkeypatch):
    import solver

    def interrupted(track, *args, progress=None, **kwargs):
        progress(5)
        raise KeyboardInterrupt

    monkeypatch.setattr(solver, "fit", interrupted)
    code, _, err = cli("fit", capture_dir / "keypoints.csv", "-o", tmp_path / "r.bvh")
    assert code == 130
    assert err.strip().splitlines()[-1] == "monocap: error: interrupted; no output was written"
    _no_outputs(tmp_path)


def test_fit_progress_counts_the_clips_frames(fitted):
    """The fit's summary line counts each frame once (as the solver reports them)."""
    import re

    code, _, err, _ = fitted
    assert code == 0, err
    m = re.search(r"^fit: (\d+) frames in ([0-9.]+) s \(([0-9.]+) frames/s\)", err, re.MULTILINE)
    assert m, err
    assert int(m.group(1)) == FRAMES
    # The line rounds both figures to 0.1: the time shown stands for any time within 0.05 s of it, so the rate
    # shown must lie between the frames over the longest and over the shortest of those times (counting a frame
    # twice would put it at twice that).
    seconds, rate = float(m.group(2)), float(m.group(3))
    fastest = FRAMES / max(seconds - 0.05, 1e-9)
    slowest = FRAMES / (seconds + 0.05)
    assert slowest - 0.05 <= rate <= fastest + 0.05, err


def test_the_summary_line_says_when_a_typical_camera_replaced_the_estimate() -> None:
    """Where the focal search found nothing inside its range (`FitDiagnostics.focal_typical`), the one-line summary
    says so and names the options that give the camera; an estimate and a given camera are named as such."""
    from types import SimpleNamespace

    from monocap.summaries import summary
    from solver import FitDiagnostics

    def line(estimated: bool, typical: bool) -> str:
        d = FitDiagnostics((), np.zeros((3, 0)), np.zeros((3, 0)), ((),) * 3, 1663.0, estimated, 8.0,
                           focal_typical=typical)  # fmt: skip
        return summary(SimpleNamespace(diagnostics=d, motion=SimpleNamespace(num_frames=3)), [Path("a.bvh")])

    typical = line(False, True)
    assert "focal 1663.0 px" in typical and "typical camera" in typical and "--fov" in typical and "--focal" in typical
    assert "(estimated)" in line(True, False) and "typical" not in line(True, False)
    assert "(given)" in line(False, False)


def test_the_fits_sidecar_never_overwrites_the_keypoint_files_sidecar(cli, capture_dir, tmp_path):
    """`fit o.fit.csv -o o.bvh`: the BVH's o.fit.json would be the keypoint file's sidecar (an input)."""
    import shutil

    shutil.copy(capture_dir / "keypoints.csv", tmp_path / "o.fit.csv")
    shutil.copy(capture_dir / "keypoints.json", tmp_path / "o.fit.json")
    before = (tmp_path / "o.fit.json").read_text()
    code, _, err = cli("fit", tmp_path / "o.fit.csv", "-o", tmp_path / "o.bvh", "--force")
    _one_line_error(code, err)
    assert "would overwrite the input (the keypoint file's sidecar)" in err
    assert (tmp_path / "o.fit.json").read_text() == before and not (tmp_path / "o.bvh").exists()


def test_an_existing_output_is_replaced_only_with_force(cli, capture_dir, fitted, tmp_path):
    code, _, err, _ = fitted  # the compiled fit is ready
    assert code == 0, err
    target = tmp_path / "sub" / "again.bvh"
    target.parent.mkdir()
    target.write_text("not mine to lose\n")
    code, _, err = cli("fit", capture_dir / "keypoints.csv", "-o", target)
    _one_line_error(code, err)
    assert "exists already; pass --force" in err and target.read_text() == "not mine to lose\n"
    code, stdout, err = cli("fit", capture_dir / "keypoints.csv", "-o", target, "--force", "--camera",
                            capture_dir / "camera.json")  # fmt: skip
    assert code == 0, err
    assert bvh.load(target).num_frames == FRAMES and str(target) in stdout


def test_one_frame_is_one_frame() -> None:
    """Issue 26.8: "1 frames fitted"."""
    from types import SimpleNamespace

    from monocap.summaries import summary
    from solver import FitDiagnostics

    d = FitDiagnostics((), np.zeros((1, 0)), np.zeros((1, 0)), ((),), 800.0, True, 2.0)
    for frames, start in ((1, "1 frame fitted: "), (2, "2 frames fitted: ")):
        line = summary(SimpleNamespace(diagnostics=d, motion=SimpleNamespace(num_frames=frames)), [Path("a.bvh")])
        assert line.startswith(start), line


def test_the_progress_summary_counts_one_frame_as_one(capsys) -> None:
    from monocap.progress import progress_bar

    for frames, text in ((1, "fit: 1 frame in "), (3, "fit: 3 frames in ")):
        with progress_bar("fit", frames) as advance:
            advance(frames)
        assert capsys.readouterr().err.startswith(text)
