"""`monocap synth --proportions`: people built unlike the built-in skeleton, measured on the truth it writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

import bvh
import synthetic

EXACT = ("thigh", "shank", "upper_arm", "forearm", "hips", "shoulders")  # lengths that scale with one factor


def _lengths(path):
    truth = bvh.load(path)
    return synthetic.segment_lengths(truth.skeleton, synthetic.default_joint_map(truth)), truth


def test_random_proportions_are_in_the_truth(cli, tmp_path):
    out = tmp_path / "p"
    code, _, err = cli("synth", "--motion", "walk", "-o", out, "--frames", "6", "--no-video", "--proportions",
                       "random", "--seed", "7")  # fmt: skip
    assert code == 0, err
    info = json.loads((out / "capture.json").read_text())
    factors = info["proportions"]
    assert sorted(factors) == sorted(synthetic.SEGMENTS)
    assert all(0.85 <= f <= 1.15 for f in factors.values())
    default = synthetic.segment_lengths(bvh.default_skeleton(), synthetic.default_joint_map(bvh.default_motion()))
    lengths, truth = _lengths(out / "truth.bvh")
    for name in EXACT:
        assert lengths[name] == pytest.approx(default[name] * factors[name], rel=1e-6), name
        assert info["segment_lengths"][name] == pytest.approx(lengths[name], rel=1e-9)
    # left and right alike: the same bone lengths on both sides
    sk = truth.skeleton
    for left in ("LeftUpLeg", "LeftLeg", "LeftArm", "LeftForeArm"):
        right = left.replace("Left", "Right")
        assert np.linalg.norm(sk.offsets[sk.index(left)]) == pytest.approx(np.linalg.norm(sk.offsets[sk.index(right)]))
    # the keypoints are the truth's: the truth joints file agrees with the written skeleton
    npz = np.load(out / "truth_joints.npz")
    np.testing.assert_allclose(npz["positions"], truth.world_positions(), atol=1e-9)
    # the same seed gives the same person; another seed another
    again = tmp_path / "again"
    cli("synth", "--motion", "walk", "-o", again, "--frames", "6", "--no-video", "--proportions", "random",
        "--seed", "7")  # fmt: skip
    assert json.loads((again / "capture.json").read_text())["proportions"] == factors
    other = tmp_path / "other"
    cli("synth", "--motion", "walk", "-o", other, "--frames", "6", "--no-video", "--proportions", "random",
        "--seed", "8")  # fmt: skip
    assert json.loads((other / "capture.json").read_text())["proportions"] != factors


def test_proportions_file(cli, tmp_path):
    spec = tmp_path / "body.json"
    spec.write_text(json.dumps({"thigh": 1.1, "forearm": 0.9}))
    out = tmp_path / "p"
    code, _, err = cli("synth", "--motion", "squat", "-o", out, "--frames", "4", "--no-video", "--proportions", spec)
    assert code == 0, err
    default = synthetic.segment_lengths(bvh.default_skeleton(), synthetic.default_joint_map(bvh.default_motion()))
    lengths, _ = _lengths(out / "truth.bvh")
    assert lengths["thigh"] == pytest.approx(1.1 * default["thigh"])
    assert lengths["forearm"] == pytest.approx(0.9 * default["forearm"])
    assert lengths["shank"] == pytest.approx(default["shank"])


@pytest.mark.parametrize(
    "content, needle",
    [({"thigh": 3.0}, "outside 0.5-2.0"), ({"tail": 1.1}, "unknown segment 'tail'"), ([1, 2], "expected {segment")],
)
def test_bad_proportions_file(cli, tmp_path, content, needle):
    spec = tmp_path / "body.json"
    spec.write_text(json.dumps(content))
    out = tmp_path / "p"
    code, _, err = cli("synth", "--motion", "walk", "-o", out, "--frames", "3", "--no-video", "--proportions", spec)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_neither_random_nor_a_file(cli, tmp_path):
    code, _, err = cli("synth", "--motion", "walk", "-o", tmp_path / "p", "--proportions", "tall")
    assert code == 2 and "expected 'random' or a FILE.json" in err
