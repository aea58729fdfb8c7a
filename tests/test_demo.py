"""`monocap demo`: every file it reports exists, and every figure it prints agrees with a recomputation here from
the files it wrote (result.bvh, capture/truth.bvh, capture/camera.json, keypoints.csv, result.fit.json)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import bvh

pytest.importorskip("cv2")


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    import contextlib
    import io

    from monocap.cli import main

    folder = tmp_path_factory.mktemp("d") / "monocap-demo"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["demo", "-o", str(folder)])
    assert code == 0, err.getvalue()
    return folder, out.getvalue()


def _figure(text: str, label: str) -> float:
    m = re.search(rf"^\s*{re.escape(label)}\s+(-?[0-9.]+) ", text, flags=re.MULTILINE)
    assert m, f"{label!r} not in the demo's output:\n{text}"
    return float(m.group(1))


def _procrustes_mpjpe(p: np.ndarray, t: np.ndarray) -> float:
    """Per frame similarity alignment of ``p [F, N, 3]`` to ``t`` (Umeyama), then the mean distance."""
    errors = []
    for a, b in zip(p, t, strict=True):
        a0, b0 = a - a.mean(0), b - b.mean(0)
        u, s, vt = np.linalg.svd(b0.T @ a0)
        d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
        r = u @ d @ vt
        scale = np.trace(np.diag(s) @ d) / (a0**2).sum()
        errors.append(np.linalg.norm(scale * a0 @ r.T - b0, axis=-1).mean())
    return float(np.mean(errors))


def _accel(x: np.ndarray) -> np.ndarray:
    return x[2:] - 2 * x[1:-1] + x[:-2]


def test_every_reported_file_exists(demo):
    folder, text = demo
    listed = re.findall(r"^  \S[^\n]*?  (\S+)$", text.split("wrote:")[1], flags=re.MULTILINE)
    assert len(listed) >= 5
    for path in listed:
        assert Path(path).exists(), path
    for name in ("result.bvh", "result.fit.json", "preview.mp4", "knee_angles.png", "keypoints.csv"):
        assert str(folder / name) in listed
    png = (folder / "knee_angles.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_printed_accuracy_matches_a_recomputation(demo):
    folder, text = demo
    result = bvh.load(folder / "result.bvh")
    truth = bvh.load(folder / "capture" / "truth.bvh")
    assert result.skeleton.names == truth.skeleton.names and result.num_frames == truth.num_frames
    p, t = 1000.0 * result.world_positions(), 1000.0 * truth.world_positions()  # metres -> mm
    assert _figure(text, "MPJPE") == pytest.approx(np.linalg.norm(p - t, axis=-1).mean(), abs=0.01)
    assert _figure(text, "PA-MPJPE") == pytest.approx(_procrustes_mpjpe(p, t), abs=0.02)
    assert _figure(text, "acceleration, result") == pytest.approx(np.linalg.norm(_accel(p), axis=-1).mean(), abs=1e-3)
    assert _figure(text, "acceleration, truth") == pytest.approx(np.linalg.norm(_accel(t), axis=-1).mean(), abs=1e-3)
    err = np.linalg.norm(_accel(p) - _accel(t), axis=-1).mean()
    assert _figure(text, "acceleration error") == pytest.approx(err, abs=1e-3)
    # foot slide (WHAM's): the ankles' (LeftFoot / RightFoot) steps where the truth's are under 1 cm
    feet = [result.skeleton.index(j) for j in ("LeftFoot", "RightFoot")]
    step_p, step_t = (np.linalg.norm(np.diff(x[:, feet], axis=0), axis=-1) for x in (p, t))
    still = step_t < 10.0
    assert _figure(text, "foot slide") == pytest.approx(step_p[still].mean(), abs=0.01)
    # jitter (WHAM's): the mean norm of the third difference, in m, times fps^3, in 10 m/s^3
    jerk = np.diff(p / 1000.0, n=3, axis=0)
    assert _figure(text, "jitter") == pytest.approx(np.linalg.norm(jerk, axis=-1).mean() * result.fps**3 / 10, abs=0.01)


def test_printed_reprojection_error_matches_a_recomputation(demo):
    """Project result.bvh's keypoints (joint + offset of the sidecar's joint map) with camera.json by hand and
    compare with the detected keypoints the demo saved."""
    from capture import read_keypoints

    folder, text = demo
    side = json.loads((folder / "result.fit.json").read_text())
    cam = json.loads((folder / "capture" / "camera.json").read_text())
    track = read_keypoints(folder / "keypoints.csv")
    result = bvh.load(folder / "result.bvh")
    pos, rot = result.world_transforms()
    names = list(result.skeleton.names)
    sq = []
    for k, entry in side["joint_map"].items():
        j = names.index(entry["joint"])
        world = pos[:, j] + np.einsum("fij,j->fi", rot[:, j], np.asarray(entry["offset"]))
        c = world @ np.asarray(cam["R_cam_world"]).T + np.asarray(cam["t_cam_world"])
        uv = np.stack([cam["fx"] * c[:, 0] / c[:, 2] + cam["cx"], cam["fy"] * c[:, 1] / c[:, 2] + cam["cy"]], -1)
        i = track.layout.index(k)
        ok = np.isfinite(track.xy[:, i, 0]) & (track.score[:, i] >= 0.3)
        sq.append(np.sum((uv[ok] - track.xy[ok, i]) ** 2, axis=-1))
    rmse = float(np.sqrt(np.concatenate(sq).mean()))
    assert _figure(text, "reprojection RMSE") == pytest.approx(rmse, abs=0.02)
    assert side["rmse_px"] == pytest.approx(rmse, abs=0.02)


def test_refuses_a_folder_that_is_not_empty(demo, cli):
    folder, _ = demo
    before = sorted(p.name for p in folder.iterdir())
    code, _, err = cli("demo", "-o", folder)
    assert code == 2
    assert err.strip().splitlines() == [err.strip()] and "--force" in err
    assert sorted(p.name for p in folder.iterdir()) == before


def test_force_replaces_an_earlier_demo(demo, cli, tmp_path):
    """A second ``monocap demo --force`` on the folder an earlier demo wrote runs again (every file the demo writes,
    the fit's actor profile too, is the demo's own) and leaves the same files."""
    import shutil

    folder, _ = demo
    again = tmp_path / "again"
    shutil.copytree(folder, again)
    before = sorted(p.name for p in again.iterdir())
    code, out, err = cli("demo", "-o", again, "--force")
    assert code == 0, err
    assert sorted(p.name for p in again.iterdir()) == before
    assert "actor profile" in out and str(again / "result.actor.json") in out


def test_ctrl_c_removes_the_folder_it_created(cli, tmp_path, monkeypatch):
    import monocap.commands.demo as demo_module

    def interrupted(job, bars):
        assert (job.input).exists()  # the capture was written before the pipeline ran
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_module, "run_video", interrupted)
    code, _, err = cli("demo", "-o", tmp_path / "new")
    assert code == 130 and "interrupted" in err
    assert list(tmp_path.iterdir()) == []


def test_the_table_says_what_a_good_value_is(demo):
    """Issue 26.8: nothing said what a good value is, and "foot slide 0.45 (truth 2.52)" needed a word."""
    _, text = demo
    table = text.split("wrote:")[0]
    hints = {
        "MPJPE": "lower is better (goals: 15 mm clean, 25 mm realistic)",
        "PA-MPJPE": "the pose alone",
        "reprojection RMSE": "under 2 px matches the image",
        "acceleration, result": "near the truth's figure is right",
        "acceleration error": "lower is better",
        "foot slide": "at or below the truth's own figure: no foot skating",
        "jitter": "WHAM's mean jerk; the truth's",
    }
    for label, hint in hints.items():
        line = next(line for line in table.splitlines() if line.strip().startswith(label + " "))
        assert hint in line, line
    truth = re.search(r"foot slide .*\(truth ([0-9.]+)\)", table).group(1)
    assert f"the\n    truth's own creep there, {truth} on average, while the fit holds a planted foot still" in table


def test_never_writes_into_another_commands_folder(demo, cli, tmp_path):
    """Issue 26.6: a synth capture folder (or any folder of other files) is not a demo folder, --force or not."""
    folder, _ = demo
    capture = folder / "capture"
    before = sorted(p.name for p in capture.iterdir())
    for extra in ((), ("--force",)):
        code, _, err = cli("demo", "-o", capture, *extra)
        assert code == 2 and err.count("\n") == 1 and "files that monocap demo did not write" in err, err
    assert sorted(p.name for p in capture.iterdir()) == before
    code, _, err = cli("demo", "--out", capture)  # the old spelling still works (hidden)
    assert code == 2 and "did not write" in err
