"""`monocap fit --fit-proportions` and actor profiles: a capture of a person built unlike the built-in skeleton is
written on the built-in hierarchy with the person's measured lengths, ``OUT.actor.json`` holds them, ``--actor``
reuses them, and bad profiles are refused in one line with nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import bvh
import solver
import synthetic
from solver.target import stature

FRAMES = 40


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("take")
    motion = synthetic.builtin_motion("walk", duration=FRAMES / 30.0, fps=30.0, seed=2)
    props = synthetic.random_proportions(np.random.default_rng([4, 25]))
    placement = synthetic.CameraPlacement(width=640, height=480, azimuth_deg=30.0)
    cap = synthetic.make_capture(motion, placement=placement, proportions=props,
                                 noise=synthetic.NoiseConfig(pixel_sigma=1.0, seed=1))  # fmt: skip
    synthetic.write_capture(cap, out, video=False)
    return out, json.loads((out / "capture.json").read_text())


@pytest.fixture(scope="module")
def fitted(take, tmp_path_factory):
    from monocap.cli import main

    folder, _ = take
    truth = bvh.load(folder / "truth.bvh")
    height = stature(truth.skeleton)[0]
    out = tmp_path_factory.mktemp("fit") / "take.bvh"
    code = main(["fit", str(folder / "keypoints.csv"), "-o", str(out), "--fov", "50", "--fit-proportions",
                 "--height", f"{height:.4f}", "--smooth", "0"])  # fmt: skip
    return code, out, height


def test_the_bvh_holds_the_subjects_lengths(take, fitted):
    _, info = take
    code, out, height = fitted
    assert code == 0
    motion = bvh.load(out)
    default = bvh.default_skeleton()
    assert motion.skeleton.names == default.names and motion.skeleton.channels == default.channels
    jm = synthetic.default_joint_map(bvh.default_motion())
    got = solver.segment_lengths(motion.skeleton, jm)
    profile = json.loads(out.with_name("take.actor.json").read_text())
    assert profile["source"] == "prior" and profile["layout"] == "coco17" and profile["skeleton"] == "default"
    assert profile["height_m"] == pytest.approx(height, abs=2e-3)
    for k, v in profile["segments"].items():
        assert v == pytest.approx(got[k], rel=5e-3)  # the face offsets of a rebuilt head differ a little
    truth = info["segment_lengths"]
    errors = [abs(got[k] / truth[k] - 1) for k in truth]
    default_errors = [abs(solver.segment_lengths(default, jm)[k] / truth[k] - 1) for k in truth]
    assert np.median(errors) < 0.10, errors
    assert np.median(errors) < np.median(default_errors)
    assert profile["camera"]["width"] == 640 and profile["camera"]["fx"] > 0


def test_actor_reuses_the_lengths(take, fitted, cli, tmp_path):
    folder, _ = take
    _, out, _ = fitted
    second = tmp_path / "second.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", second, "--actor", out.with_name("take.actor.json"),
                       "--smooth", "0")  # fmt: skip
    assert code == 0, err
    first, again = bvh.load(out), bvh.load(second)
    np.testing.assert_allclose(again.skeleton.offsets, first.skeleton.offsets, atol=1e-3)  # 1 mm
    profile = json.loads(second.with_name("second.actor.json").read_text())
    assert profile["source"] == "actor"
    # the camera of the profile is the same image size's: its focal length is used
    assert profile["camera"]["fx"] == pytest.approx(json.loads(out.with_name("take.actor.json").read_text())
                                                    ["camera"]["fx"])  # fmt: skip


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"layout": "halpe26"}, "measured from halpe26 keypoints"),
        ({"height_m": 3.1}, "expected 0.5-2.5 m"),
        ({"joints": ["Root", "Spine"], "skeleton": "target"}, "another skeleton"),
        ({"segments": {"thigh": 0.4}}, "must give every one of"),
        ({"monocap_actor": 7}, "not a monocap actor profile"),
    ],
)
def test_bad_profiles_are_refused(take, fitted, cli, tmp_path, change, needle):
    folder, _ = take
    _, out, _ = fitted
    profile = json.loads(out.with_name("take.actor.json").read_text())
    profile.update(change)
    bad = tmp_path / "bad.actor.json"
    bad.write_text(json.dumps(profile))
    result = tmp_path / "r.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", result, "--actor", bad)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.actor.json"]


def test_actor_and_height_contradict(take, fitted, cli, tmp_path):
    folder, _ = take
    _, out, _ = fitted
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", tmp_path / "r.bvh", "--actor",
                       out.with_name("take.actor.json"), "--height", "1.7")  # fmt: skip
    assert code == 2 and "drop --height" in err
    assert not (tmp_path / "r.bvh").exists()


def test_the_default_measures_the_subject(take, cli, tmp_path):
    """Without --skeleton, --fit-proportions or a lens option the fit measures the subject, through the focal length
    that the search finds on the built-in skeleton (`solver.find_focal`, which the fit keeps and reports as
    estimated); the measured proportions are the person's more than the built-in skeleton's are."""
    from capture import read_keypoints

    folder, info = take
    out = tmp_path / "default.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", out, "--smooth", "0")
    assert code == 0, err
    profile = json.loads((tmp_path / "default.actor.json").read_text())
    assert profile["source"] == "prior" and profile["skeleton"] == "default"
    focal, typical = solver.find_focal(read_keypoints(folder / "keypoints.csv"), bvh.default_motion())
    assert profile["camera"]["fx"] == pytest.approx(focal, rel=1e-6)
    assert profile["camera"]["estimated"] is not typical
    truth = info["segment_lengths"]
    jm = synthetic.default_joint_map(bvh.default_motion())
    default = solver.segment_lengths(bvh.default_skeleton(), jm)

    def scale_free(lengths: dict) -> float:  # no --height: only the proportions are the person's
        r = np.array([lengths[k] / truth[k] for k in truth])
        return float(np.median(np.abs(r / np.median(r) - 1)))

    assert scale_free(profile["segments"]) < scale_free(default)


def test_every_fit_writes_a_profile(take, cli, tmp_path):
    """With --no-fit-proportions the profile holds the target skeleton's own lengths."""
    folder, _ = take
    out = tmp_path / "plain.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", out, "--fov", "50", "--smooth", "0",
                       "--no-fit-proportions")  # fmt: skip
    assert code == 0, err
    profile = json.loads((tmp_path / "plain.actor.json").read_text())
    jm = synthetic.default_joint_map(bvh.default_motion())
    assert profile["source"] == "skeleton"
    assert profile["segments"]["thigh"] == pytest.approx(solver.segment_lengths(bvh.default_skeleton(), jm)["thigh"])


def test_retarget_onto_the_users_rig(take, fitted, cli, tmp_path):
    """--skeleton with --fit-proportions: solved on the person's proportions (the same skeleton as without the
    rig), written on the rig unchanged; --no-retarget solves on the rig's own lengths."""
    from conftest import SHARED_BVH, require

    folder, _ = take
    _, plain, height = fitted
    rig_path = require(SHARED_BVH / "cmu_cgspeed" / "01_01.bvh")
    out = tmp_path / "rig.bvh"
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", out, "--fov", "50", "--fit-proportions", "--height",
                       f"{height:.4f}", "--smooth", "0", "--skeleton", rig_path)  # fmt: skip
    assert code == 0, err
    rig, got = bvh.load(rig_path), bvh.load(out)
    assert got.skeleton.names == rig.skeleton.names and got.skeleton.channels == rig.skeleton.channels
    np.testing.assert_allclose(got.skeleton.offsets, rig.skeleton.offsets, atol=1e-5)
    profile = json.loads((tmp_path / "rig.actor.json").read_text())
    assert profile["segments"] == json.loads(plain.with_name("take.actor.json").read_text())["segments"]
    # --no-retarget: the rig's lengths, nothing measured
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", tmp_path / "direct.bvh", "--fov", "50",
                       "--fit-proportions", "--no-retarget", "--smooth", "0", "--skeleton", rig_path)  # fmt: skip
    assert code == 0, err
    assert json.loads((tmp_path / "direct.actor.json").read_text())["source"] == "skeleton"


def test_a_rig_without_legs_is_one_line(take, cli, tmp_path):
    folder, _ = take
    text = bvh.dumps(bvh.default_motion())
    for side in ("Left", "Right"):
        for name in ("UpLeg", "Leg", "Foot", "ToeBase"):
            text = text.replace(f"{side}{name}\n", f"Tail{side}{name}x\n")
    rig = tmp_path / "armsonly.bvh"
    rig.write_text(text)
    code, _, err = cli("fit", folder / "keypoints.csv", "-o", tmp_path / "r.bvh", "--fit-proportions", "--skeleton",
                       rig)  # fmt: skip
    assert code == 2 and len(err.strip().splitlines()) == 1 and "left_hip" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["armsonly.bvh"]


def test_keypoints_without_legs_keep_the_built_in_lengths_unless_asked(take, cli, tmp_path):
    """The default measures the subject only where the keypoints can (hips, shoulders, knees and ankles seen): a
    track whose legs are never detected is fitted on the built-in lengths; asked for with --fit-proportions, it is
    a one-line error, exit 2, nothing written."""
    from dataclasses import replace

    from capture import COCO17, read_keypoints, write_keypoints

    folder, _ = take
    track = read_keypoints(folder / "keypoints.csv")
    legs = [COCO17.index(f"{s}_{p}") for s in ("left", "right") for p in ("knee", "ankle")]
    xy, score = track.xy.copy(), track.score.copy()
    xy[:, legs], score[:, legs] = np.nan, 0.0
    csv = tmp_path / "upper.csv"
    write_keypoints(replace(track, xy=xy, score=score), csv)
    code, _, err = cli("fit", csv, "-o", tmp_path / "upper.bvh", "--fov", "50", "--smooth", "0")
    assert code == 0, err
    assert json.loads((tmp_path / "upper.actor.json").read_text())["source"] == "skeleton"
    asked = tmp_path / "asked"
    asked.mkdir()
    code, _, err = cli("fit", csv, "-o", asked / "upper.bvh", "--fov", "50", "--smooth", "0", "--fit-proportions")
    assert code == 2 and "knees and ankles must be seen" in err and len(err.strip().splitlines()) == 1, err
    assert list(asked.iterdir()) == []
