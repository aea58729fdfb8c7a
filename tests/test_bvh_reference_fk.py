"""Every shared BVH file loads, and its world joint positions match an independent reference FK.

The reference below has its own tokenizer and parser over the raw text (it does not use `bvh`'s parser) and
computes forward kinematics plainly from the BVH semantics: channel order = rotation order, intrinsic
R = R1 R2 R3 on column vectors, degrees, position channels replace the OFFSET per axis, and
child world = parent world @ [R | t]. Other test modules import `reference_parse` and `reference_fk`.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from conftest import shared_bvh_files

import bvh

FILES = shared_bvh_files()


def reference_parse(text: str, max_frames: int | None = None) -> dict:
    """A deliberately simple BVH reader: joints (name, parent, offset, channels), end sites, frame time, rows."""
    header, motion = re.split(r"^\s*MOTION\s*$", text, maxsplit=1, flags=re.MULTILINE)
    words = re.findall(r"[{}]|[^\s{}]+", header)
    joints: list[dict] = []
    sites: list[dict] = []
    stack: list[int] = []
    pos = 1  # words[0] is HIERARCHY
    pending = None
    while pos < len(words):
        w = words[pos]
        if w in ("ROOT", "JOINT"):
            name_words = []
            pos += 1
            while words[pos] != "{":
                name_words.append(words[pos])
                pos += 1
            joints.append({"name": " ".join(name_words), "parent": stack[-1] if stack else -1, "channels": []})
            pending = joints[-1]
            stack.append(len(joints) - 1)
            pos += 1  # "{"
        elif w.lower() == "end":
            pos += 1  # "Site"
            name_words = []
            pos += 1
            while words[pos] != "{":
                name_words.append(words[pos])
                pos += 1
            sites.append({"parent": stack[-1], "name": " ".join(name_words) or None})
            pending = sites[-1]
            stack.append(None)
            pos += 1
        elif w == "OFFSET":
            pending["offset"] = [float(x) for x in words[pos + 1 : pos + 4]]
            pos += 4
        elif w == "CHANNELS":
            n = int(words[pos + 1])
            pending["channels"] = words[pos + 2 : pos + 2 + n]
            pos += 2 + n
        elif w == "}":
            stack.pop()
            pos += 1
        else:
            raise AssertionError(f"reference parser: unexpected {w!r}")
    lines = [ln for ln in motion.splitlines() if ln.strip()]
    frames = int(lines[0].split(":")[1])
    frame_time = float(lines[1].split(":")[1])
    rows = [[float(x) for x in ln.split()] for ln in lines[2 : 2 + frames]]
    if max_frames is not None:
        rows = rows[:max_frames]
    return {"joints": joints, "sites": sites, "frame_time": frame_time, "frames": frames, "rows": rows}


def _axis_matrix(axis: str, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def reference_fk(ref: dict, row: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions [joints, 3] and End Site positions [sites, 3] of one frame, by 4x4 matrices."""
    world: list[np.ndarray] = []
    col = 0
    for joint in ref["joints"]:
        rotation = np.eye(3)
        translation = list(joint["offset"])
        for channel in joint["channels"]:
            value = row[col]
            col += 1
            axis, kind = channel[0].upper(), channel[1:].lower()
            if kind == "position":
                translation["XYZ".index(axis)] = value
            else:
                rotation = rotation @ _axis_matrix(axis, value)
        local = np.eye(4)
        local[:3, :3] = rotation
        local[:3, 3] = translation
        world.append(local if joint["parent"] < 0 else world[joint["parent"]] @ local)
    positions = np.array([w[:3, 3] for w in world])
    sites = [world[s["parent"]] @ np.array([*s["offset"], 1.0]) for s in ref["sites"]]
    return positions, np.array([s[:3] for s in sites]).reshape(-1, 3)


def _load_quietly(path) -> bvh.Motion:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)  # e.g. Boxing_Toes has one more data line than declared
        return bvh.load(path)


@pytest.mark.parametrize("path", FILES, ids=[f"{p.parent.name}/{p.name}" for p in FILES])
def test_shared_file_matches_reference_fk(path):
    text = path.read_text(encoding="utf-8", errors="replace")
    ref = reference_parse(text, max_frames=4)
    motion = _load_quietly(path)
    sk = motion.skeleton
    assert list(sk.names) == [j["name"] for j in ref["joints"]]
    assert list(sk.parents) == [j["parent"] for j in ref["joints"]]
    assert motion.num_frames == ref["frames"]
    assert motion.frame_time == ref["frame_time"]
    assert [s.name for s in sk.end_sites] == [s["name"] for s in ref["sites"]]
    scale = max(1.0, float(np.abs(sk.rest_positions()).max()))
    if not ref["rows"]:  # Frames: 0 (style100/template): the rest pose, offsets as written
        bare = {**ref, "joints": [{**j, "channels": []} for j in ref["joints"]]}
        np.testing.assert_allclose(sk.rest_positions(), reference_fk(bare, [])[0], rtol=0, atol=1e-9 * scale)
        return
    first = motion.slice(0, len(ref["rows"]))
    np.testing.assert_array_equal(first.values, np.array(ref["rows"]))
    positions = first.world_positions()
    sites = first.end_site_positions()
    for t, row in enumerate(ref["rows"]):
        want, want_sites = reference_fk(ref, row)
        np.testing.assert_allclose(positions[t], want, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sites[t], want_sites, rtol=0, atol=1e-9 * scale)


def test_the_corpus_is_there():
    if not FILES:
        pytest.skip("../shared/data/bvh is absent (the shared test material lives beside the project)")
    assert len(FILES) >= 20


def test_reference_fk_on_a_hand_computed_case():
    """The reference itself, on numbers worked out by hand: root rotated 90 deg about Z, child offset +X."""
    text = (
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "JOINT B\n{\nOFFSET 2 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.5\n10 20 30 90 0 0 0 90 0\n"
    )
    ref = reference_parse(text)
    positions, sites = reference_fk(ref, ref["rows"][0])
    np.testing.assert_allclose(positions, [[10, 20, 30], [10, 22, 30]], atol=1e-12)
    # B: world rotation Rz(90) Rx(90); its End Site (0, 1, 0) -> Rx(90) gives (0, 0, 1) -> Rz keeps z
    np.testing.assert_allclose(sites, [[10, 22, 31]], atol=1e-12)
    motion = bvh.loads(text)
    np.testing.assert_allclose(motion.world_positions()[0], positions, atol=1e-12)
    np.testing.assert_allclose(motion.end_site_positions()[0], sites, atol=1e-12)
