"""load -> dump -> load reproduces the hierarchy exactly and the values within 1e-6 (relative for large values).

Checked on every shared file and on hand-made files that each cover an edge case of the format. The dumped text
is also read back by the independent reference parser of test_bvh_reference_fk, so the writer is not only checked
against our own reader.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import shared_bvh_files
from test_bvh_reference_fk import reference_fk, reference_parse

import bvh

FILES = shared_bvh_files()
RTOL, ATOL = 1e-9, 1e-6


def _rows(frames: int, channels: int, seed: int, big: bool = False) -> str:
    rng = np.random.default_rng(seed)
    values = rng.uniform(-180, 180, (frames, channels))
    if big and channels:
        values[:, 0] *= 1000.0  # positions in mm, up to 1.8e5
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in values)


def _motion_block(frames: int, channels: int, seed: int = 0, frame_time: str = "0.033333", big: bool = False) -> str:
    return f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n" + _rows(frames, channels, seed, big)


EDGE_CASES: dict[str, str] = {
    "world_root_3ch_and_6ch_joints": (
        "HIERARCHY\nROOT WORLD_ROOT\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n"
        "\tJOINT Hips\n\t{\n\t\tOFFSET 0 90 0\n"
        "\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
        "\t\tJOINT Spine\n\t\t{\n\t\t\tOFFSET 0 10 0\n"
        "\t\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n"
        "\t\t\tEnd Site\n\t\t\t{\n\t\t\t\tOFFSET 0 5 0\n\t\t\t}\n\t\t}\n\t}\n}\n" + _motion_block(5, 15, 1, big=True)
    ),
    "mixed_orders_per_joint": (
        "HIERARCHY\nROOT R\n{\nOFFSET 1 2 3\nCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n"
        "JOINT a\n{\nOFFSET 0 1 0\nCHANNELS 3 Xrotation Zrotation Yrotation\n"
        "JOINT b\n{\nOFFSET 0 1 0\nCHANNELS 3 Yrotation Xrotation Zrotation\n"
        "JOINT c\n{\nOFFSET 0 1 0\nCHANNELS 3 Yrotation Zrotation Xrotation\n"
        "JOINT d\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "JOINT e\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\n}\n}\n}\n}\n}\n" + _motion_block(4, 21, 2)
    ),
    "leaf_without_end_site_and_named_end_sites": (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "JOINT LeftToe\n{\nOFFSET 1 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
        "JOINT Head\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site HeadTop\n{\nOFFSET 0 2 0\n}\n}\n"
        "JOINT Hand\n{\nOFFSET 0 0 1\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd site\n{\nOFFSET 0 0 3\n}\n}\n"
        "}\n" + _motion_block(3, 15, 3)
    ),
    "two_roots": (
        "HIERARCHY\nROOT Body\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\n"
        "ROOT Prop\n{\nOFFSET 5 0 0\nCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n"
        "JOINT Tip\n{\nOFFSET 0 0 2\nCHANNELS 3 Xrotation Yrotation Zrotation\nEnd Site\n{\nOFFSET 0 0 1\n}\n}\n}\n"
        + _motion_block(3, 15, 4)
    ),
    "crlf_tabs_blank_lines_trailing_spaces": (
        "HIERARCHY  \r\n\r\nROOT\tHips \r\n{\t\r\n\t\tOFFSET\t0.5\t1\t-2   \r\n"
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation \t\r\n\r\n"
        "\tJOINT Chest\r\n\t{\r\n\t\tOFFSET 0 3 0\r\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\r\n"
        "\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 1 0\r\n\t\t}\r\n\t}\r\n}\r\n\r\nMOTION\r\nFrames:\t2\r\n"
        "Frame Time:   0.04 \r\n\r\n 1 2 3\t4 5 6 7 8 9 \r\n\r\n\t-1 -2 -3 -4 -5 -6 -7 -8 -9\t\r\n\r\n"
    ),
    "scientific_notation": (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 1.5e+01 -2E-3 0.0e0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1e1 0\n}\n}\nMOTION\nFrames: 2\nFrame Time: 8.3333e-03\n"
        "1.2e-05 -3.4E+02 5e0 6.02e-1 -7.5e-08 1e2\n-1.5e-300 2.5E+04 0 1e-7 9.99e1 -1.0E+0\n"
    ),
    "frames_zero": (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 0\nFrame Time: 0.0333333\n"
    ),
    "frame_time_without_leading_zero": (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\n" + _motion_block(3, 6, 5, frame_time=".0083333")
    ),
    "names_with_colon_dot_and_space": (
        "HIERARCHY\nROOT mixamorig:Hips\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "JOINT thigh.L\n{\nOFFSET 1 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "JOINT Left Knee\n{\nOFFSET 0 -1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site tip.L:end\n{\nOFFSET 0 -1 0\n}\n}\n}\n}\n" + _motion_block(2, 12, 6)
    ),
    "root_with_zero_channels_and_fixed_joint": (
        "HIERARCHY\nROOT Base\n{\nOFFSET 0 0 0\nCHANNELS 0\nJOINT Arm\n{\nOFFSET 1 0 0\n"
        "CHANNELS 3 Zrotation Xrotation Yrotation\nJOINT Fixed\n{\nOFFSET 1 0 0\n"
        "JOINT Finger\n{\nOFFSET 1 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n"
        "End Site\n{\nOFFSET 1 0 0\n}\n}\n}\n}\n}\n" + _motion_block(3, 6, 7)
    ),
    "no_channels_at_all": (
        "HIERARCHY\nROOT Statue\n{\nOFFSET 0 1 0\nCHANNELS 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n"
        "MOTION\nFrames: 3\nFrame Time: 0.1\n\n\n\n"
    ),
    "rotation_before_position_root": (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
        "CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition\n"
        "JOINT Spine\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\n"
        + _motion_block(3, 9, 8)
    ),
    "brace_on_name_line_channels_on_offset_line": (
        "HIERARCHY\nROOT Hips {\nOFFSET 0 0 0 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "JOINT Spine {\nOFFSET 0 1 0 CHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site {\nOFFSET 0 1 0 }\n}\n}\n"
        + _motion_block(2, 9, 9)
    ),
}


def _hierarchy_of(ref: dict) -> tuple:
    joints = tuple((j["name"], j["parent"], tuple(j["offset"]), tuple(j["channels"])) for j in ref["joints"])
    sites = tuple((s["name"], s["parent"], tuple(s["offset"])) for s in ref["sites"])
    return joints, sites


def _check_roundtrip(text: str) -> None:
    first = bvh.loads(text)
    dumped = bvh.dumps(first)
    second = bvh.loads(dumped)
    a, b = first.skeleton, second.skeleton
    assert a.names == b.names
    assert a.parents == b.parents
    assert a.channels == b.channels
    np.testing.assert_array_equal(a.offsets, b.offsets)
    assert [(s.parent, s.name) for s in a.end_sites] == [(s.parent, s.name) for s in b.end_sites]
    for s, t in zip(a.end_sites, b.end_sites, strict=True):
        np.testing.assert_array_equal(s.offset, t.offset)
    assert second.frame_time == first.frame_time
    assert second.values.shape == first.values.shape
    np.testing.assert_allclose(second.values, first.values, rtol=RTOL, atol=ATOL)
    # The written text, read by the independent reference parser, has the source's hierarchy.
    ref_in, ref_out = reference_parse(text.replace("\r\n", "\n"), 0), reference_parse(dumped, 0)
    assert _hierarchy_of(ref_out) == _hierarchy_of(ref_in)
    assert ref_out["frame_time"] == ref_in["frame_time"]


@pytest.mark.parametrize("name", sorted(EDGE_CASES))
def test_edge_case_roundtrip(name):
    _check_roundtrip(EDGE_CASES[name])


@pytest.mark.parametrize("name", sorted(EDGE_CASES))
def test_edge_case_values_and_fk_match_reference(name):
    text = EDGE_CASES[name].replace("\r\n", "\n")
    ref = reference_parse(text)
    motion = bvh.loads(EDGE_CASES[name])
    assert motion.num_frames == ref["frames"]
    assert [j["name"] for j in ref["joints"]] == list(motion.skeleton.names)
    assert [s["name"] for s in ref["sites"]] == [s.name for s in motion.skeleton.end_sites]
    if not ref["rows"]:
        return
    np.testing.assert_array_equal(motion.values, np.array(ref["rows"]).reshape(motion.values.shape))
    positions, sites = motion.world_positions(), motion.end_site_positions()
    for t, row in enumerate(ref["rows"]):
        want, want_sites = reference_fk(ref, row)
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(positions[t], want, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sites[t], want_sites, rtol=0, atol=1e-9 * scale)


def test_edge_case_details():
    m = bvh.loads(EDGE_CASES["world_root_3ch_and_6ch_joints"])
    assert m.skeleton.names[0] == "WORLD_ROOT" and len(m.skeleton.channels[0]) == 3
    assert [len(c) for c in m.skeleton.channels] == [3, 6, 6]
    m = bvh.loads(EDGE_CASES["leaf_without_end_site_and_named_end_sites"])
    assert [(m.skeleton.names[s.parent], s.name) for s in m.skeleton.end_sites] == [("Head", "HeadTop"), ("Hand", None)]
    m = bvh.loads(EDGE_CASES["two_roots"])
    assert m.skeleton.roots == (0, 1)  # Body has only an End Site
    m = bvh.loads(EDGE_CASES["frame_time_without_leading_zero"])
    assert m.frame_time == 0.0083333
    m = bvh.loads(EDGE_CASES["names_with_colon_dot_and_space"])
    assert m.skeleton.names == ("mixamorig:Hips", "thigh.L", "Left Knee")
    assert m.skeleton.end_sites[0].name == "tip.L:end"
    m = bvh.loads(EDGE_CASES["root_with_zero_channels_and_fixed_joint"])
    assert m.skeleton.channels[0] == () and m.skeleton.channels[2] == ()
    m = bvh.loads(EDGE_CASES["frames_zero"])
    assert m.num_frames == 0 and m.values.shape == (0, 6)
    m = bvh.loads(EDGE_CASES["no_channels_at_all"])
    assert m.values.shape == (3, 0)
    m = bvh.loads(EDGE_CASES["crlf_tabs_blank_lines_trailing_spaces"])
    np.testing.assert_array_equal(m.values, [np.arange(1, 10), -np.arange(1, 10)])
    assert m.frame_time == 0.04


@pytest.mark.parametrize("path", FILES, ids=[f"{p.parent.name}/{p.name}" for p in FILES])
def test_shared_file_roundtrip(path, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)  # a file with one more data line than declared
        first = bvh.load(path)
    out = tmp_path / "out.bvh"
    bvh.dump(first, out)
    second = bvh.load(out)
    assert first.skeleton.same_hierarchy(second.skeleton)
    assert [s.name for s in first.skeleton.end_sites] == [s.name for s in second.skeleton.end_sites]
    assert second.frame_time == first.frame_time
    np.testing.assert_allclose(second.values, first.values, rtol=RTOL, atol=ATOL)
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left behind


def test_fixed_joints_are_written_with_channels_0():
    """A joint without CHANNELS comes back without channels; the written file says CHANNELS 0 (bvhio needs it)."""
    dumped = bvh.dumps(bvh.loads(EDGE_CASES["root_with_zero_channels_and_fixed_joint"]))
    lines = [ln.strip() for ln in dumped.splitlines()]
    fixed = lines.index("JOINT Fixed")
    assert lines[fixed + 2 : fixed + 4] == ["OFFSET 1 0 0", "CHANNELS 0"]
    assert lines[lines.index("ROOT Base") + 3] == "CHANNELS 0"


def test_values_written_to_the_promised_precision():
    sk = bvh.loads(EDGE_CASES["frames_zero"]).skeleton
    rng = np.random.default_rng(0)
    values = rng.normal(size=(200, 6)) * 10.0 ** rng.integers(-8, 7, size=(200, 6))
    values[0] = [0.0, -0.0, 1e-300, 123456.123456789, -999.99999999949, 1 / 3]
    motion = bvh.Motion(sk, 1 / 120, values)
    again = bvh.loads(bvh.dumps(motion))
    np.testing.assert_allclose(again.values, values, rtol=RTOL, atol=ATOL)
    assert again.frame_time == 1 / 120
    assert "-0 " not in bvh.dumps(motion).split("Frame Time")[1]


BASE = EDGE_CASES["rotation_before_position_root"]


def _with_rows(n_declared: int, n_lines: int) -> str:
    head = BASE.split("MOTION")[0]
    return head + f"MOTION\nFrames: {n_declared}\nFrame Time: 0.1\n" + _rows(n_lines, 9, 11)


def test_extra_data_lines_warn_and_are_ignored():
    with pytest.warns(bvh.BVHWarning, match="2 data lines"):
        m = bvh.loads(_with_rows(3, 5))
    assert m.num_frames == 3
    ref = reference_parse(_with_rows(3, 5))
    np.testing.assert_array_equal(m.values, ref["rows"])


def test_extra_lines_after_zero_frames_warn():
    with pytest.warns(bvh.BVHWarning):
        m = bvh.loads(_with_rows(0, 2))
    assert m.values.shape == (0, 9)


def test_missing_lines_raise_with_file_and_line(tmp_path):
    path = tmp_path / "short.bvh"
    text = _with_rows(5, 3)
    path.write_text(text)
    with pytest.raises(bvh.BVHError) as info:
        bvh.load(path)
    message = str(info.value)
    missing_at = len(text.splitlines()) + 1  # where frame 3 should have been
    assert message.startswith(f"{path}:{missing_at}:1: frame 3 is missing"), message
    assert "5 frames" in message and "strict=False" in message and "\n" not in message


def test_strict_false_reads_what_is_there(tmp_path):
    path = tmp_path / "short.bvh"
    text = _with_rows(5, 3)
    path.write_text(text + "1 2 3 4\n")  # and a cut-off last line
    m = bvh.load(path, strict=False)
    assert m.num_frames == 3
    np.testing.assert_array_equal(m.values, reference_parse(text)["rows"])


def test_rows_with_compensating_miscounts_are_an_error():
    """One row one value too many, the next one too few: the total adds up, but the file is wrong."""
    head = BASE.split("MOTION")[0] + "MOTION\nFrames: 2\nFrame Time: 0.1\n"
    text = head + "1 2 3 4 5 6 7 8 9 10\n1 2 3 4 5 6 7 8\n"
    with pytest.raises(bvh.BVHError) as info:
        bvh.loads(text)
    assert info.value.line == len(head.splitlines()) + 1
