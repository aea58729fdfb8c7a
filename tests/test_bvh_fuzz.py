"""Property: whatever is done to a real BVH file, reading it gives a Motion (perhaps with a BVHWarning) or a
one-line BVHError, never another exception; and what reads back also writes and reads again unchanged."""

from __future__ import annotations

import os
import tempfile
import warnings

import numpy as np
import pytest
from conftest import SHARED_BVH
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bvh

SMALL = ("biovision_spec/example.bvh", "pybvh_fixture/rotation_first_root.bvh", "style100/template.bvh")
TEXTS = [(SHARED_BVH / n).read_text(encoding="utf-8") for n in SMALL if (SHARED_BVH / n).exists()]
TOKENS = [
    "{", "}", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "Frames:", "Frame", "Time:",
    "HIERARCHY", "Xrotation", "Yposition", "Wrotation", "0", "3", "6", "7", "-1", "1e308", "1e999", "nan", "inf",
    ".5", "1_0", "0x1", "--", "", "\t", "\x00", "é", "Hips", "3.14.15",
]  # fmt: skip

pytestmark = pytest.mark.skipif(not TEXTS, reason="../shared/data/bvh is absent (it lives beside the project)")


@st.composite
def mutated(draw) -> str:
    text = draw(st.sampled_from(TEXTS)) if TEXTS else ""
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 3))):
        if not lines:
            break
        kind = draw(st.sampled_from(["delete", "duplicate", "replace_token", "delete_token", "replace_line", "cut"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "replace_line":
            lines[i] = draw(st.text(max_size=30)) + "\n"
        elif kind == "cut":
            lines = lines[: i + 1]
            lines[-1] = lines[-1][: draw(st.integers(0, len(lines[-1])))]
        else:
            words = lines[i].split(" ")
            k = draw(st.integers(0, len(words) - 1))
            if kind == "delete_token":
                del words[k]
            else:
                words[k] = draw(st.sampled_from(TOKENS))
            lines[i] = " ".join(words)
    return "".join(lines)


def _read(read) -> bvh.Motion | None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            motion = read()
        except bvh.BVHError as err:
            text = str(err)
            assert text and "\n" not in text and "\r" not in text, repr(text)
            assert err.line is None or err.line >= 1
            motion = None
    assert all(issubclass(w.category, bvh.BVHWarning) for w in caught), [str(w.message) for w in caught]
    return motion


def _roundtrips(motion: bvh.Motion) -> None:
    again = bvh.loads(bvh.dumps(motion))
    assert again.skeleton.same_hierarchy(motion.skeleton)
    assert again.frame_time == motion.frame_time
    np.testing.assert_allclose(again.values, motion.values, rtol=1e-9, atol=1e-6)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(), st.booleans())
def test_mutated_text_gives_motion_or_bvh_error(text, strict):
    motion = _read(lambda: bvh.loads(text, strict=strict))
    if motion is not None:
        _roundtrips(motion)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(TEXTS or [""]), st.integers(0, 10**6), st.binary(min_size=1, max_size=8))
def test_mutated_bytes_give_motion_or_bvh_error(text, where, junk):
    raw = bytearray(text.encode("utf-8"))
    at = where % (len(raw) + 1)
    raw[at : at + len(junk)] = junk
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "m.bvh")
        with open(path, "wb") as f:
            f.write(bytes(raw))
        motion = _read(lambda: bvh.load(path))
        if motion is None:
            return
    _roundtrips(motion)
