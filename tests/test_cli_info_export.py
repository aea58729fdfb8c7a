"""`monocap info` and `monocap export`, checked against the independent reference parser and FK."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest
from conftest import SHARED_BVH, require
from test_bvh_reference_fk import reference_fk, reference_parse

import bvh

JACKS = "cmu_3dsmax_friendly/jumping_jacks.bvh"
COMMA_NAMES = (
    "HIERARCHY\nROOT Hips, main\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
    'Yrotation\nJOINT a"b\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n}\n'
    "MOTION\nFrames: 2\nFrame Time: 0.5\n1 2 3 10 20 30 40 50 60\n-1 -2 -3 -10 -20 -30 -40 -50 -60\n"
)


def _read_csv(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("name", [JACKS, "unknown_optical_boxing/Boxing_Toes.bvh", "biovision_spec/example.bvh"])
def test_info_json_matches_reference(cli, name):
    path = require(SHARED_BVH / name)
    ref = reference_parse(path.read_text(encoding="utf-8"), max_frames=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)
        code, out, err = cli("info", path, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [j["name"] for j in d["joints"]] == [j["name"] for j in ref["joints"]]
    names = [j["name"] for j in ref["joints"]]
    assert [j["parent"] for j in d["joints"]] == [
        names[j["parent"]] if j["parent"] >= 0 else None for j in ref["joints"]
    ]
    assert [j["channels"] for j in d["joints"]] == [j["channels"] for j in ref["joints"]]
    assert [j["offset"] for j in d["joints"]] == [j["offset"] for j in ref["joints"]]
    orders = {"".join(c[0] for c in j["channels"] if c.endswith("rotation")) for j in ref["joints"]} - {""}
    assert d["rotation_orders"] == sorted(orders)
    assert d["num_joints"] == len(ref["joints"]) and len(d["end_sites"]) == len(ref["sites"])
    assert d["frames"] == ref["frames"]
    assert d["frame_time"] == ref["frame_time"]
    assert d["fps"] == pytest.approx(1 / ref["frame_time"])
    assert d["duration"] == pytest.approx((ref["frames"] - 1) * ref["frame_time"])
    assert d["up_axis_guess"] == "+Y"  # every one of these files stands along +Y (SOURCES.md)


def test_info_guesses_units(cli):
    with pytest.warns(bvh.BVHWarning, match="1 data lines"):  # Boxing_Toes has one line more than declared
        code, out, _ = cli("info", require(SHARED_BVH / "unknown_optical_boxing/Boxing_Toes.bvh"), "--json")
    assert code == 0 and json.loads(out)["unit_guess"] == "cm"  # 147 cm head to foot (SOURCES.md)
    code, out, _ = cli("info", bvh.default_skeleton_path(), "--json")
    d = json.loads(out)
    assert code == 0 and d["unit_guess"] == "m" and d["up_axis_guess"] == "+Y"


def test_info_text_lists_the_tree(cli):
    path = require(SHARED_BVH / JACKS)
    code, out, _ = cli("info", path)
    assert code == 0
    ref = reference_parse(path.read_text(encoding="utf-8"), max_frames=0)
    for joint in ref["joints"]:
        assert joint["name"] in out
    assert f"frames: {ref['frames']}" in out


def test_export_positions_equal_reference_fk(cli, tmp_path):
    path = require(SHARED_BVH / JACKS)
    ref = reference_parse(path.read_text(encoding="utf-8"))
    out = tmp_path / "pos.csv"
    code, _, err = cli("export", path, "--positions", out)
    assert code == 0, err
    rows = _read_csv(out)
    joints = [j["name"] for j in ref["joints"]]
    assert len(rows) == ref["frames"] * len(joints)
    assert list(rows[0]) == ["frame", "time", "joint", "x", "y", "z"]
    got = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows]).reshape(ref["frames"], -1, 3)
    want = np.stack([reference_fk(ref, row)[0] for row in ref["rows"]])
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())
    assert [r["joint"] for r in rows[: len(joints)]] == joints
    assert [int(r["frame"]) for r in rows[:: len(joints)]] == list(range(ref["frames"]))
    times = np.array([float(r["time"]) for r in rows[:: len(joints)]])
    np.testing.assert_allclose(times, np.arange(ref["frames"]) * ref["frame_time"], atol=1e-6)


def test_export_angles_equal_the_file_channel_values(cli, tmp_path):
    path = require(SHARED_BVH / JACKS)
    ref = reference_parse(path.read_text(encoding="utf-8"))
    out = tmp_path / "angles.csv"
    code, _, err = cli("export", path, "--angles", out)
    assert code == 0, err
    rows = _read_csv(out)
    labels, columns = [], []
    col = 0
    for joint in ref["joints"]:
        for channel in joint["channels"]:
            if channel.endswith("rotation"):
                labels.append(f"{joint['name']}.{channel}")
                columns.append(col)
            col += 1
    assert list(rows[0]) == ["frame", "time", *labels]
    got = np.array([[float(r[label]) for label in labels] for r in rows])
    want = np.array(ref["rows"])[:, columns]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_export_quotes_names_with_commas_and_quotes(cli, tmp_path):
    src = tmp_path / "odd.bvh"
    src.write_text(COMMA_NAMES)
    pos, ang = tmp_path / "p.csv", tmp_path / "a.csv"
    code, _, err = cli("export", src, "--positions", pos, "--angles", ang)
    assert code == 0, err
    rows = _read_csv(pos)
    assert [r["joint"] for r in rows[:2]] == ["Hips, main", 'a"b']
    np.testing.assert_allclose([float(rows[0][a]) for a in "xyz"], [1, 2, 3])
    header = _read_csv(ang)[0]
    assert list(header)[2:5] == ["Hips, main.Zrotation", "Hips, main.Xrotation", "Hips, main.Yrotation"]
    assert float(header['a"b.Yrotation']) == 60


def test_export_errors(cli, tmp_path):
    path = require(SHARED_BVH / JACKS)
    code, _, err = cli("export", path)
    assert code == 2 and "nothing to export" in err and err.count("\n") == 1
    code, _, err = cli("export", path, "--positions", path)
    assert code == 2 and "overwrite the input" in err
    bad = tmp_path / "bad.bvh"
    bad.write_text(COMMA_NAMES.replace("CHANNELS 3", "CHANNELS 4"))
    out = tmp_path / "p.csv"
    code, _, err = cli("export", bad, "--positions", out)
    assert code == 2 and err.startswith(f"monocap: error: {bad}:") and err.count("\n") == 1
    assert not out.exists()


def test_export_of_zero_frames(cli, tmp_path):
    src = tmp_path / "empty.bvh"
    src.write_text(COMMA_NAMES.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.5\n")
    out = tmp_path / "p.csv"
    code, _, err = cli("export", src, "--positions", out)
    assert code == 0, err
    assert out.read_text() == "frame,time,joint,x,y,z\n"


def test_export_two_outputs_on_one_path_is_refused_and_writes_nothing(cli, tmp_path):
    """Issue 26.2: --positions p.csv --angles p.csv printed "wrote p.csv" twice and kept only the angles."""
    src = tmp_path / "odd.bvh"
    src.write_text(COMMA_NAMES)
    for same in ("p.csv", "./p.csv", "sub/../p.csv"):
        code, out, err = cli("export", src, "--positions", tmp_path / "p.csv", "--angles", tmp_path / same)
        assert code == 2 and out == "", (same, err)
        assert err.startswith("monocap: error:") and err.count("\n") == 1
        assert "--positions and --angles would both write this file" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.bvh"]


def test_export_creates_folders_and_overwrites_only_with_force(cli, tmp_path):
    src = tmp_path / "odd.bvh"
    src.write_text(COMMA_NAMES)
    pos, ang = tmp_path / "new" / "deeper" / "p.csv", tmp_path / "new" / "a.csv"
    code, out, err = cli("export", src, "--positions", pos, "--angles", ang)
    assert code == 0, err
    assert out.splitlines() == [f"wrote {pos}", f"wrote {ang}"]
    pos.write_text("mine\n")
    code, _, err = cli("export", src, "--positions", pos)
    assert code == 2 and "exists already; pass --force" in err and err.count("\n") == 1
    assert pos.read_text() == "mine\n"
    code, _, err = cli("export", src, "--positions", pos, "--force")
    assert code == 0, err
    assert pos.read_text().startswith("frame,time,joint,x,y,z\n")
    code, _, err = cli("export", src, "--positions", src, "--force")  # an input, --force or not
    assert code == 2 and "would overwrite the input" in err
    assert src.read_text() == COMMA_NAMES


def test_info_duration_and_the_start_error_name_the_same_time(cli, tmp_path):
    """Issue 26.8: `info` said 1.650 s where a --start past the end said 1.67 s, for 100 frames at 60 fps. Both now
    give the last frame's time, (frames - 1) / fps, to 3 decimals."""
    import re

    cv2 = pytest.importorskip("cv2")
    motion = bvh.default_motion()
    frames, fps = 100, 60.0
    values = np.repeat(motion.values[:1], frames, axis=0)
    bvh.dump(bvh.Motion(motion.skeleton, 1 / fps, values), tmp_path / "take.bvh")
    video = tmp_path / "take.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
    for i in range(frames):
        writer.write(np.full((48, 64, 3), i, dtype=np.uint8))
    writer.release()
    code, out, _ = cli("info", tmp_path / "take.bvh")
    assert code == 0
    duration = re.search(r"duration ([0-9.]+) s", out).group(1)
    assert duration == "1.650"
    code, _, err = cli("video", video, "-o", tmp_path / "r.bvh", "--start", "1.66s", "--model", "markers")
    assert code == 2 and "past the end" in err
    assert f"is at {duration} s" in err, err
