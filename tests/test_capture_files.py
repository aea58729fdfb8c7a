"""Keypoint files: long/wide CSV and OpenPose JSON, read and written, sidecars, errors, speed (OpenPose folders by
hand: test_capture_openpose.py)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import write_openpose_frame

from capture import (
    BODY25,
    COCO17,
    COCO18,
    HALPE26,
    CaptureError,
    Track2D,
    read_keypoints,
    sidecar_path,
    write_keypoints,
)


def random_track(layout=COCO17, frames: int = 12, seed: int = 0, fps: float = 29.97) -> Track2D:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-5.0, 645.0, (frames, layout.num_keypoints, 2))  # slightly outside the image is allowed
    score = rng.uniform(0.01, 1.0, (frames, layout.num_keypoints))
    gone = rng.random((frames, layout.num_keypoints)) < 0.2
    xy[gone] = np.nan
    xy[-1] = np.nan  # a last frame with nothing in it must survive the round trip
    xy[3, 4] = np.nan
    return Track2D(layout, xy, score, fps, 640, 480)


def assert_same(a: Track2D, b: Track2D) -> None:
    assert a.layout.name == b.layout.name
    assert (a.fps, a.width, a.height) == (b.fps, b.width, b.height)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.score, b.score)


# --- round trips ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("form", ["long", "wide", "openpose"])
@pytest.mark.parametrize("layout", [COCO17, HALPE26, BODY25, COCO18])
def test_round_trip_every_form(tmp_path: Path, form: str, layout) -> None:
    track = random_track(layout)
    if form == "openpose" and layout is HALPE26:  # BODY_25 has every Halpe-26 point but "head"
        xy = track.xy.copy()
        xy[:, HALPE26.index("head")] = np.nan
        track = track.with_values(xy)
    path = tmp_path / ("pose" if form == "openpose" else "keypoints.csv")
    write_keypoints(track, path, form)
    assert sidecar_path(path).is_file()
    assert_same(read_keypoints(path), track)


def test_blazepose_round_trip_csv(tmp_path: Path) -> None:
    from capture import BLAZEPOSE33

    track = random_track(BLAZEPOSE33, frames=5)
    for form in ("long", "wide"):
        write_keypoints(track, tmp_path / f"{form}.csv", form)
        assert_same(read_keypoints(tmp_path / f"{form}.csv"), track)


def test_form_is_detected_from_content_not_extension(tmp_path: Path) -> None:
    track = random_track()
    write_keypoints(track, tmp_path / "a.csv", "wide")
    (tmp_path / "a.csv").rename(tmp_path / "wide.txt")
    (tmp_path / "a.json").rename(tmp_path / "wide.json")
    write_keypoints(track, tmp_path / "b.dat", "long")
    assert_same(read_keypoints(tmp_path / "wide.txt"), track)
    assert_same(read_keypoints(tmp_path / "b.dat"), track)


def test_sidecar_name_and_content(tmp_path: Path) -> None:
    track = random_track(HALPE26)
    write_keypoints(track, tmp_path / "keypoints.csv")
    data = json.loads((tmp_path / "keypoints.json").read_text())
    assert data == {"fps": 29.97, "width": 640, "height": 480, "layout": "halpe26"}
    write_keypoints(track, tmp_path / "other.csv", sidecar=False)
    assert not (tmp_path / "other.json").exists()
    write_keypoints(track, tmp_path / "tmp123.csv", sidecar=tmp_path / "final.json")
    assert json.loads((tmp_path / "final.json").read_text()) == data
    assert sidecar_path(tmp_path / "pose") == tmp_path / "pose.json"


# --- hand-written files, known answers --------------------------------------------------------------------------
def test_long_csv_by_hand(tmp_path: Path) -> None:
    text = (
        "\ufeffframe,keypoint,x,y,score\r\n"  # a byte-order mark and CRLF line ends
        + "0,nose,10.5,20.25,0.9\r\n"
        + "0,left_eye,11,21,\r\n"  # empty score with a position: score 1
        + "0,right_eye,,,0.3\r\n"  # empty x/y: missing
        + "\r\n"
        + "2,right_ankle,1e2,-3.5,0.5\r\n"  # frame 1 has no rows at all
    )
    path = tmp_path / "k.csv"
    path.write_text(text, encoding="utf-8", newline="")
    track = read_keypoints(path, fps=25, width=100, height=50)
    assert track.layout is COCO17 and track.num_frames == 3 and (track.fps, track.width, track.height) == (25, 100, 50)
    expected = np.full((3, 17, 2), np.nan)
    expected[0, 0] = (10.5, 20.25)
    expected[0, 1] = (11, 21)
    expected[2, 16] = (100, -3.5)
    np.testing.assert_array_equal(track.xy, expected)
    assert track.score[0, 0] == 0.9 and track.score[0, 1] == 1.0 and track.score[2, 16] == 0.5
    assert np.isnan(track.score[0, 2]) and not track.valid[1].any()


def test_long_csv_without_score_column_and_other_column_order(tmp_path: Path) -> None:
    path = tmp_path / "k.csv"
    path.write_text("keypoint,frame,y,x\nleft_hip,1,5,6\n")
    track = read_keypoints(path, fps=30, width=10, height=10)
    assert track.num_frames == 2
    np.testing.assert_array_equal(track.xy[1, COCO17.index("left_hip")], (6, 5))
    assert track.score[1, COCO17.index("left_hip")] == 1.0


def test_names_and_headers_are_case_insensitive(tmp_path: Path) -> None:
    path = tmp_path / "k.csv"
    path.write_text("Frame,Keypoint,X,Y,Score\n0,Nose,1,2,0.5\n")
    assert read_keypoints(path, fps=30, width=10, height=10).score[0, 0] == 0.5
    path.write_text("FRAME,Nose_X,Nose_Y\n0,1,2\n")
    np.testing.assert_array_equal(read_keypoints(path, fps=30, width=10, height=10).xy[0, 0], (1, 2))


def test_wide_csv_by_hand(tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    path.write_text("frame,nose_x,nose_y,left_hip_x,left_hip_y,left_hip_score\n1,1,2,3,4,0.25\n0,5,6,,,\n")
    track = read_keypoints(path, fps=10, width=64, height=48)
    assert track.layout is COCO17 and track.num_frames == 2
    np.testing.assert_array_equal(track.xy[:, 0], [[5, 6], [1, 2]])
    np.testing.assert_array_equal(track.score[:, 0], [1.0, 1.0])  # no score column: 1
    np.testing.assert_array_equal(track.xy[1, 11], [3, 4])
    assert track.score[1, 11] == 0.25 and not track.valid[0, 11]


# --- sidecar and options ----------------------------------------------------------------------------------------
def test_sidecar_gives_metadata_and_options_fill_in(tmp_path: Path) -> None:
    path = tmp_path / "keypoints.csv"
    path.write_text("frame,keypoint,x,y,score\n0,nose,1,2,1\n")
    with pytest.raises(CaptureError, match=r"--fps") as err:
        read_keypoints(path, width=10, height=10)
    assert "\n" not in str(err.value)
    with pytest.raises(CaptureError, match=r"--size WxH"):
        read_keypoints(path, fps=30)
    (tmp_path / "keypoints.json").write_text(json.dumps({"fps": 50, "width": 320}))
    with pytest.raises(CaptureError, match=r"--size WxH"):
        read_keypoints(path)
    track = read_keypoints(path, height=240)
    assert (track.fps, track.width, track.height, track.layout.name) == (50.0, 320, 240, "coco17")
    assert read_keypoints(path, fps=50, height=240).fps == 50.0  # agreeing option is fine
    with pytest.raises(CaptureError, match=r"says fps 50 but --fps asks for 25"):
        read_keypoints(path, fps=25, height=240)
    (tmp_path / "keypoints.json").write_text(json.dumps({"fps": 50, "width": 320, "height": 240, "layout": "halpe26"}))
    assert read_keypoints(path).layout is HALPE26
    with pytest.raises(CaptureError, match=r"says layout halpe26 but --layout asks for coco17"):
        read_keypoints(path, layout="coco17")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[1, 2]", "must be a JSON object"),
        ('{"fps": 30, "frames": 3}', "unknown sidecar keys frames; valid: fps, width, height, layout"),
        ('{"fps": -1}', "fps must be a positive number"),
        ('{"width": 10.5}', "width/height whole numbers"),
        ('{"layout": "nope"}', "unknown keypoint layout 'nope'; valid: coco17"),
        ('{"fps": ', "keypoints.json:1: sidecar is not valid JSON"),
    ],
)
def test_bad_sidecar(tmp_path: Path, content: str, message: str) -> None:
    (tmp_path / "keypoints.csv").write_text("frame,keypoint,x,y,score\n0,nose,1,2,1\n")
    (tmp_path / "keypoints.json").write_text(content)
    with pytest.raises(CaptureError, match=re.escape(message)):
        read_keypoints(tmp_path / "keypoints.csv", fps=30, width=10, height=10)


def test_layout_inferred_from_names(tmp_path: Path) -> None:
    path = tmp_path / "k.csv"
    path.write_text("frame,keypoint,x,y,score\n0,nose,1,2,1\n0,neck,3,4,1\n")
    assert read_keypoints(path, fps=30, width=10, height=10).layout is HALPE26
    path.write_text("frame,keypoint,x,y,score\n0,nose,1,2,1\n0,left_eye_inner,3,4,1\n")
    assert read_keypoints(path, fps=30, width=10, height=10).layout.name == "blazepose33"
    path.write_text("frame,keypoint,x,y,score\n0,nose,1,2,1\n0,neck,3,4,1\n")
    with pytest.raises(CaptureError, match=r"k.csv:3: unknown keypoint 'neck' for layout coco17; valid: nose, "):
        read_keypoints(path, fps=30, width=10, height=10, layout="coco17")


# --- bad files --------------------------------------------------------------------------------------------------
HEADER = "frame,keypoint,x,y,score\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r"empty file; expected a CSV header"),
        ("\n  \n", r"empty file"),
        ("a,b,c\n1,2,3\n", r":1: header 'a,b,c' matches no keypoint file form; valid: long 'frame,keypoint,x,y,score'"),
        (HEADER, r"no keypoint rows after the header"),
        (HEADER + "0,nose,1,2,1\n0,nose,abc,2,1\n", r":3: x 'abc' is not a number"),
        (HEADER + "0,nose,1,inf,1\n", r":2: y 'inf' is not a number"),
        (HEADER + "0,nose,1,2,1\n0,bogus,1,2,1\n", r":3: unknown keypoint 'bogus': the names match no known layout"),
        (HEADER + "-1,nose,1,2,1\n", r":2: frame '-1' is not valid; frames are whole numbers"),
        (HEADER + "1.5,nose,1,2,1\n", r":2: frame '1.5' is not valid"),
        (HEADER + "0,nose,1,2,1.5\n", r":2: score '1.5' is outside \[0, 1\]"),
        (HEADER + "0,nose,1,2,-0.1\n", r":2: score '-0.1' is outside \[0, 1\]"),
        (
            HEADER + "0,nose,1,2,1\n1,nose,1,2,1\n0,nose,3,4,1\n",
            r":4: duplicate row for frame 0 keypoint 'nose' \(first ",
        ),
        (HEADER + "0,nose,1,2\n", r":2: 4 fields, expected 5"),
        (HEADER + "0,nose,1,2,1\n99999999,nose,1,2,1\n", r":3: frame 99999999 is beyond the 10,000,000 frames"),
        (HEADER + "0,nose,1,,1\n", r":2: x and y must both be given or both be empty"),
        ("frame,keypoint,x,y,score,extra\n0,nose,1,2,1,3\n", r":1: long CSV header .* unknown columns"),
        ("frame,nose_x,nose_y\n0,1,2\n0,3,4\n", r":3: duplicate row for frame 0 \(first at line 2\)"),
        ("frame,nose_x,nose_y\n0,1,x\n", r":2: nose_y 'x' is not a number"),
        ("frame,nose_x\n0,1\n", r":1: keypoint 'nose' needs both nose_x and nose_y"),
        ("frame,nose_x,nose_y,nose_z\n0,1,2,3\n", r":1: column 'nose_z' is not <name>_x"),
        ("frame,nose_x,nose_y,bogus_x,bogus_y\n0,1,2,3,4\n", r":1: unknown keypoint 'bogus'"),
        ("frame,nose_x,nose_y,nose_score\n0,1,2,7\n", r":2: score '7' is outside \[0, 1\]"),
        ('frame,keypoint,x,y,score\n"0",nose,1,2,1\n-2,nose,1,2,1\n', r":3: frame '-2' is not valid"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(CaptureError, match=message) as err:
        read_keypoints(path, fps=30, width=10, height=10)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith(str(path))


def test_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="no such keypoint file"):
        read_keypoints(tmp_path / "nope.csv")
    (tmp_path / "b.csv").write_bytes(b"\xff\xfe\x00\x81binary")
    with pytest.raises(CaptureError, match="not a text file"):
        read_keypoints(tmp_path / "b.csv")
    with pytest.raises(CaptureError, match="unknown keypoint file form 'xml'; valid: long, wide, openpose"):
        write_keypoints(random_track(), tmp_path / "k.xml", "xml")


def test_trailing_commas_and_quoted_cells_take_the_csv_path(tmp_path: Path) -> None:
    path = tmp_path / "k.csv"
    path.write_text('frame,keypoint,x,y,score\n0,"nose",1.5,2,1,\n1,left_eye,3,4,0.5\n')
    track = read_keypoints(path, fps=30, width=10, height=10)
    np.testing.assert_array_equal(track.xy[0, 0], (1.5, 2))
    np.testing.assert_array_equal(track.xy[1, 1], (3, 4))


# --- size -------------------------------------------------------------------------------------------------------
def test_10000_frames_read_back_exactly(tmp_path: Path) -> None:
    """A long file takes the fast path through the reader; its speed is in benchmarks/speed/capture_speed.py."""
    track = random_track(COCO17, frames=10_000, seed=3)
    path = tmp_path / "big.csv"
    write_keypoints(track, path)
    assert_same(read_keypoints(path), track)


def test_accepted_forms_read_write_read(tmp_path: Path) -> None:
    """Files we accept but do not write ourselves (absent rows, no score columns, OpenPose from elsewhere) read
    back identically after being written in every form."""
    (tmp_path / "a.csv").write_text("frame,keypoint,x,y\n3,left_knee,7.25,8\n0,nose,1,2\n")
    (tmp_path / "b.csv").write_text("frame,nose_x,nose_y,right_heel_x,right_heel_y\n0,1,2,,\n2,3,4,5,6\n")
    folder = tmp_path / "op"
    folder.mkdir()
    write_openpose_frame(folder / "clip_0_keypoints.json", [v for i in range(18) for v in (i, i + 0.5, 0.25)])
    write_openpose_frame(folder / "clip_1_keypoints.json", None)
    for source in (tmp_path / "a.csv", tmp_path / "b.csv", folder):
        first = read_keypoints(source, fps=24, width=320, height=240)
        for form in ("long", "wide", "openpose"):
            out = tmp_path / f"{source.stem}_{form}" / ("pose" if form == "openpose" else "k.csv")
            out.parent.mkdir()
            write_keypoints(first, out, form)
            again = read_keypoints(out)
            if form == "openpose" and first.layout is HALPE26:  # b.csv names a heel: Halpe-26, "head" is lost
                assert not first.valid[:, HALPE26.index("head")].any()
            assert_same(again, first)
