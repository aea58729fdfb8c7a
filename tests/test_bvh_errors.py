"""Malformed BVH files: one-line `BVHError` located at the right ``path:line:column``, and the CLI's exit 2."""

from __future__ import annotations

import re

import pytest

import bvh

GOOD = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 1 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.1
1 2 3 4 5 6 7 8 9
1 2 3 4 5 6 7 8 9
"""
LINES = GOOD.splitlines()


def _edit(line: int, new: str | None) -> str:
    """GOOD with 1-based ``line`` replaced (or deleted when ``new`` is None)."""
    out = list(LINES)
    if new is None:
        del out[line - 1]
    else:
        out[line - 1] = new
    return "\n".join(out) + "\n"


# (what, text, expected line, expected column or None, a word the message must contain)
CASES = [
    ("missing opening brace", _edit(7, "\t"), 8, 3, "'{'"),
    (
        "missing closing brace at the end",
        GOOD.replace("\t}\n}\nMOTION", "\t}\nMOTION"),
        15,
        1,
        "MOTION comes too early",
    ),
    ("unknown keyword", _edit(6, "\tJOYNT Spine"), 6, 2, "unknown keyword 'JOYNT'"),
    ("bad number in OFFSET", _edit(8, "\t\tOFFSET 0 1.2.3 0"), 8, 12, "bad number '1.2.3'"),
    ("OFFSET with two numbers", _edit(8, "\t\tOFFSET 0 1"), 8, 3, "3 numbers"),
    ("wrong channel count", _edit(9, "\t\tCHANNELS 3 Zrotation Xrotation"), 9, 12, "says 3 but lists 2"),
    ("channel count too big", _edit(9, "\t\tCHANNELS 7 Zrotation Xrotation"), 9, 12, "says 7"),
    ("unknown channel name", _edit(9, "\t\tCHANNELS 3 Zrotation Xrotation Wrotation"), 9, 34, "unknown channel"),
    ("repeated channel", _edit(9, "\t\tCHANNELS 3 Zrotation Xrotation Zrotation"), 9, 34, "listed twice"),
    ("bad number in motion", _edit(20, "1 2 3 4 5 6 7 8 x9"), 20, 17, "bad number 'x9'"),
    ("non-finite value in motion", _edit(19, "1 2 3 nan 5 6 7 8 9"), 19, 7, "not a finite number"),
    ("too few values on a line", _edit(19, "1 2 3 4 5 6 7 8"), 19, 1, "has 8 values; expected 9"),
    ("too many values on a line", _edit(20, "1 2 3 4 5 6 7 8 9 10"), 20, 1, "has 10 values"),
    ("truncated motion", _edit(20, None), 20, 1, "declares 2 frames but has 1"),
    ("bad Frames", _edit(17, "Frames: two"), 17, None, "Frames must be a whole number"),
    ("bad Frame Time", _edit(18, "Frame Time: fast"), 18, None, "bad Frame Time"),
    ("zero Frame Time", _edit(18, "Frame Time: 0"), 18, None, "positive"),
    ("missing Frame Time", _edit(18, "1 2 3 4 5 6 7 8 9"), 18, 1, "Frame Time"),
    ("no MOTION", "\n".join(LINES[:15]) + "\n", 15, None, "no MOTION"),
    ("no HIERARCHY", _edit(1, "HIERARCHIE"), 1, 1, "expected HIERARCHY"),
    ("no ROOT", _edit(2, "JOINT Hips"), 2, 1, "expected ROOT"),
    ("duplicate name", _edit(6, "\tJOINT Hips"), 6, 8, "duplicate joint name 'Hips'"),
    ("End without Site", _edit(10, "\t\tEnd"), 10, 3, "End Site"),
    ("empty file", "", 1, None, "expected HIERARCHY"),
    (
        "superscript digit as channel count",
        _edit(9, "\t\tCHANNELS \u00b3 Zrotation Xrotation Yrotation"),
        9,
        12,
        "count",
    ),
    ("superscript digit as frame count", _edit(17, "Frames: \u00b2"), 17, 1, "whole number"),
    ("underscore in a number", _edit(8, "\t\tOFFSET 0 1_0 0"), 8, 12, "bad number '1_0'"),
    ("underscore in motion", _edit(19, "1 2 3 4 5 6 7 8 9_0"), 19, 17, "bad number '9_0'"),
]


def _check(err: bvh.BVHError, path: str, line: int, column: int | None, word: str) -> None:
    text = str(err)
    assert "\n" not in text
    assert re.match(rf"{re.escape(path)}:{line}:\d+: ", text), text  # always path:line:column
    if column is not None:
        assert text.startswith(f"{path}:{line}:{column}: "), text
    assert word in text, text
    assert err.path == path and err.line == line


@pytest.mark.parametrize(("what", "text", "line", "column", "word"), CASES, ids=[c[0] for c in CASES])
def test_malformed_file_error_is_located(tmp_path, what, text, line, column, word):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(bvh.BVHError) as info:
        bvh.load(path)
    _check(info.value, str(path), line, column, word)


def test_loads_error_has_line_without_path():
    with pytest.raises(bvh.BVHError) as info:
        bvh.loads(_edit(6, "\tJOYNT Spine"))
    assert str(info.value).startswith("6:2: unknown keyword")


def test_binary_file_is_a_bvh_error(tmp_path):
    path = tmp_path / "binary.bvh"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(bvh.BVHError) as info:
        bvh.load(path)
    assert str(info.value).startswith(f"{path}:1:")
    assert "\n" not in str(info.value)


def test_latin1_names_are_read(tmp_path):
    path = tmp_path / "latin1.bvh"
    path.write_bytes(GOOD.replace("Spine", "Rücken").encode("latin-1"))
    assert bvh.load(path).skeleton.names == ("Hips", "Rücken")


def test_dump_into_a_missing_folder_is_a_bvh_error(tmp_path):
    motion = bvh.loads(GOOD)
    with pytest.raises(bvh.BVHError, match="cannot write") as info:
        bvh.dump(motion, tmp_path / "no" / "such" / "out.bvh")
    assert "\n" not in str(info.value)


def test_missing_and_directory_paths(tmp_path):
    with pytest.raises(bvh.BVHError, match="no such file"):
        bvh.load(tmp_path / "nope.bvh")
    with pytest.raises(bvh.BVHError, match="directory"):
        bvh.load(tmp_path)


@pytest.mark.parametrize(("what", "text", "line", "column", "word"), CASES[:6], ids=[c[0] for c in CASES[:6]])
def test_cli_info_on_bad_file_prints_one_line_and_exits_2(cli, tmp_path, what, text, line, column, word):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    code, out, err = cli("info", path)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1
    assert err.startswith(f"monocap: error: {path}:{line}:")
    assert word in err
