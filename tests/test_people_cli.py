"""Several people end to end on synthetic truth: `monocap synth --motion walk,walk` (two walkers crossing, the far
one hidden for a few frames), `monocap detect --people` and `monocap video --people` (one camera and world), the
preview, `monocap view` of the folder, and the one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import read_frames
from test_video_pipeline import _one_line_error, _run

import bvh

cv2 = pytest.importorskip("cv2")

FRAMES = 40
SIZE = (640, 360)


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("people") / "scene"
    code, text, err = _run("synth", "--motion", "walk,walk", "--frames", FRAMES, "--size", "x".join(map(str, SIZE)),
                           "-o", out)  # fmt: skip
    assert code == 0, err
    assert "2 people" in text
    return out


@pytest.fixture(scope="module")
def detected(scene, tmp_path_factory) -> tuple[int, str, str, Path]:
    out = tmp_path_factory.mktemp("detected") / "people"
    code, text, err = _run("detect", scene / "video.mp4", "--people", "all", "-o", out)
    return code, text, err, out


@pytest.fixture(scope="module")
def fitted(scene, tmp_path_factory) -> tuple[int, str, str, Path]:
    out = tmp_path_factory.mktemp("fitted") / "people"
    code, text, err = _run("video", scene / "video.mp4", "--people", "all", "-o", out, "--preview", out / "p.mp4")
    return code, text, err, out


def truths(scene: Path) -> list[dict]:
    return [dict(np.load(scene / f"truth_joints_{i}.npz")) for i in (1, 2)]


def owners(xy: np.ndarray, scene: Path) -> list[int | None]:
    """Per frame, which truth person most of a track's keypoints are (within 3 px of their visible markers)."""
    votes = np.array([np.sum(t["marker_visible"] & (np.linalg.norm(xy - t["keypoints_clean"], axis=-1) < 3), 1)
                      for t in truths(scene)])  # fmt: skip
    return [int(np.argmax(v)) if v.max() > 0 else None for v in votes.T]


def test_synth_films_two_people_in_one_scene(scene):
    from capture import read_keypoints

    names = sorted(p.name for p in scene.iterdir())
    kinds = (("truth", "bvh"), ("keypoints", "csv"), ("keypoints", "json"), ("truth_joints", "npz"))
    assert names == sorted(["video.mp4", "camera.json", "capture.json"] + [
        f"{stem}_{i}.{ext}" for i in (1, 2) for stem, ext in kinds])  # fmt: skip
    desc = json.loads((scene / "capture.json").read_text())
    assert desc["scene"] == "cross" and [p["id"] for p in desc["people"]] == [1, 2]
    for i in (1, 2):
        assert bvh.load(scene / f"truth_{i}.bvh").num_frames == FRAMES
        assert read_keypoints(scene / f"keypoints_{i}.csv").num_frames == FRAMES
    far = truths(scene)[1]["marker_visible"].sum(axis=1)
    assert far[0] >= 10 and far.min() <= 4  # the far walker is hidden behind the near one halfway
    # every marker drawn is where its person's keypoint projects, in its colour
    from capture.markers import marker_colors

    reader = cv2.VideoCapture(str(scene / "video.mp4"))
    ok, frame = reader.read()
    assert ok
    t = truths(scene)[0]
    k = int(np.nonzero(t["marker_visible"][0])[0][0])
    x, y = np.floor(t["keypoints_clean"][0, k]).astype(int)
    assert np.abs(frame[y, x, ::-1].astype(int) - marker_colors(bvh_layout()).astype(int)[k]).max() < 60


def bvh_layout():
    from capture import COCO17

    return COCO17


def test_detect_people_follows_both_without_a_switch(scene, detected):
    from capture import read_keypoints

    code, text, err, out = detected
    assert code == 0, err
    assert "2 of 2 people tracked kept (everyone)" in text
    assert sorted(p.name for p in out.iterdir()) == ["people.json", "person_1.csv", "person_1.json", "person_2.csv",
                                                     "person_2.json"]  # fmt: skip
    summary = json.loads((out / "people.json").read_text())
    seen = {p["id"]: p for p in summary["people"]}
    matched = []
    for pid in (1, 2):
        track = read_keypoints(out / f"person_{pid}.csv")
        assert track.num_frames == FRAMES
        who = owners(track.xy, scene)
        rows = [t for t, w in enumerate(who) if w is not None]
        assert len({who[t] for t in rows}) == 1  # one truth person all along: no identity switch
        matched.append(who[rows[0]])
        runs = seen[pid]["seen"]
        assert sum(b - a + 1 for a, b in runs) == seen[pid]["frames_seen"] == len(rows)
    assert sorted(matched) == [0, 1]
    far = seen[1 + matched.index(1)]
    assert len(far["seen"]) == 2 and far["frames_seen"] < FRAMES  # hidden for a while, then the same identity


def test_video_people_fits_everyone_in_one_world(scene, fitted):
    from capture import Camera

    code, text, err, out = fitted
    assert code == 0, err
    assert "one camera and world for everyone, from person" in text
    files = sorted(p.name for p in out.iterdir())
    assert files == ["p.mp4", "people.json"] + [f"person_{i}.{e}" for i in (1, 2) for e in ("bvh", "csv", "fit.json",
                                                                                          "json")]  # fmt: skip
    sides = [json.loads((out / f"person_{i}.fit.json").read_text()) for i in (1, 2)]
    assert sides[0]["camera"] == sides[1]["camera"]
    camera = Camera.from_dict(sides[0]["camera"])
    motions = [bvh.load(out / f"person_{i}.bvh") for i in (1, 2)]
    default = bvh.default_skeleton()
    for m, side in zip(motions, sides, strict=True):
        assert m.num_frames == FRAMES and m.skeleton.names == default.names
        assert side["person"]["fitted_frames"][0] == 0 and side["person"]["seen"]
    truth = [bvh.load(scene / f"truth_{i}.bvh") for i in (1, 2)]
    truth_cam = Camera.load(scene / "camera.json")
    # which fit is which truth person: by the keypoints
    from capture import read_keypoints

    order = [owners(read_keypoints(out / f"person_{i}.csv").xy, scene)[0] for i in (1, 2)]
    hips = [default.index("Hips")]
    depth_fit = [np.median(camera.to_camera(m.world_positions()[:, hips])[..., 2]) for m in motions]
    depth_true = [np.median(truth_cam.to_camera(truth[o].world_positions()[:, hips])[..., 2]) for o in order]
    assert (depth_fit[0] < depth_fit[1]) == (depth_true[0] < depth_true[1])  # the farther one is farther
    ratio_fit, ratio_true = depth_fit[0] / depth_fit[1], depth_true[0] / depth_true[1]
    assert abs(ratio_fit / ratio_true - 1) < 0.1
    roots_fit = [m.world_positions()[:, 0] for m in motions]
    roots_true = [truth[o].world_positions()[:, 0] for o in order]
    gap_fit = np.linalg.norm(roots_fit[0] - roots_fit[1], axis=-1)
    gap_true = np.linalg.norm(roots_true[0] - roots_true[1], axis=-1)
    assert abs(np.median(gap_fit / gap_true) - 1) < 0.15  # their distance, in one world


def test_the_preview_shows_everyone_in_their_colour(fitted):
    from monocap.people_preview import person_colour

    *_, out = fitted
    frames = read_frames(out / "p.mp4")
    assert len(frames) == FRAMES
    assert frames[0].shape == (SIZE[1], SIZE[0] + SIZE[1], 3)
    for n in (0, 1):
        colour = np.array(person_colour(n), dtype=int)
        near = np.abs(frames[0].astype(int) - colour).max(axis=-1) < 40
        assert near[:, : SIZE[0]].sum() > 50 and near[:, SIZE[0] :].sum() > 20  # on the video and from above


def test_view_of_the_folder_serves_everyone_where_they_stood(cli, fitted, tmp_path, monkeypatch):
    """`monocap view DIR` (the real command, its server stopped at once): every person's file, in their world
    positions (the page overlays files in one scene); a folder without person files is a one-line error."""
    from monocap.commands import view as view_command
    from monocap.viewer import server as server_module
    from monocap.viewer.data import unpack_positions

    *_, out = fitted
    served = []

    def make_server(files, port):
        served.extend(files)
        return server_module.make_server(files, port)

    def interrupted(self, poll_interval: float = 0.5) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(view_command, "make_server", make_server)
    monkeypatch.setattr(server_module._Server, "serve_forever", interrupted)
    code, text, err = cli("view", out, "--port", "0", "--no-browser")
    assert code == 0, err
    assert "serving 2 file(s)" in text
    assert [f.header["name"] for f in served] == ["person_1.bvh", "person_2.bvh"]
    for packed in served:
        motion = bvh.load(out / packed.header["name"])
        hips = unpack_positions(packed)[:, 0]
        np.testing.assert_allclose(hips, motion.world_positions()[:, 0], atol=1e-4)  # float32 of metres
    gap = np.linalg.norm(unpack_positions(served[0])[:, 0] - unpack_positions(served[1])[:, 0], axis=-1)
    assert gap.max() > 1.0  # two people apart, not both at the origin
    (tmp_path / "empty").mkdir()
    code, _, err = cli("view", tmp_path / "empty", "--no-browser")
    _one_line_error(code, err)
    assert "person_<id>.bvh" in err


def test_an_identity_that_does_not_exist_lists_those_seen(cli, scene, detected, tmp_path):
    *_, out = detected
    summary = json.loads((out / "people.json").read_text())
    code, _, err = cli("detect", scene / "video.mp4", "--people", "2,7", "-o", tmp_path / "x")
    _one_line_error(code, err)
    assert "no person 7" in err
    for p in summary["people"]:
        assert f"person {p['id']} (frames {p['first']}-{p['last']}, seen in {p['frames_seen']})" in err
    assert not (tmp_path / "x").exists()


def test_nobody_is_the_same_error_as_for_one_person(cli, tmp_path):
    blank = tmp_path / "blank.avi"
    writer = cv2.VideoWriter(str(blank), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    for _ in range(5):
        writer.write(np.full((120, 160, 3), 128, np.uint8))
    writer.release()
    errors = []
    for people, out in (([], "out.csv"), (["--people", "all"], "out")):
        code, _, err = cli("detect", blank, "--model", "markers", *people, "-o", tmp_path / out)
        _one_line_error(code, err)
        errors.append(err)
    assert errors[0] == errors[1] and "no person found" in errors[0]


def test_options_for_one_person_and_files_for_a_folder_are_refused_before_any_work(cli, scene, tmp_path, monkeypatch):
    import capture

    def opened(*args, **kwargs):
        raise AssertionError("the video was opened")

    monkeypatch.setattr(capture, "open_video", opened)
    video = scene / "video.mp4"
    for args, needle in (
        (["video", video, "--people", "all", "-o", tmp_path / "out.bvh"], "-o is a folder"),
        (["video", video, "--people", "all", "--person", "0", "-o", tmp_path / "o"], "--person picks one person"),
        (["video", video, "--people", "2", "--keypoints-out", tmp_path / "k.csv", "-o", tmp_path / "o"],
         "--keypoints-out"),
        (["video", video, "--people", "all", "--fit-proportions", "-o", tmp_path / "o"], "--fit-proportions is for"),
        (["detect", video, "--people", "zero", "-o", tmp_path / "o"], "invalid --people"),
        (["detect", video, "--people", "all", "-o", scene], "did not write"),  # a folder of other files
    ):  # fmt: skip
        code, _, err = cli(*args)
        _one_line_error(code, err)
        assert needle in err, err


def test_force_replaces_an_earlier_folder_and_people_1_is_the_one_person_path(cli, scene, detected, tmp_path):
    import shutil

    *_, out = detected
    folder = tmp_path / "again"
    shutil.copytree(out, folder)
    (folder / "person_9.csv").write_text("stale")
    code, _, err = cli("detect", scene / "video.mp4", "--people", "1,", "-o", folder)
    _one_line_error(code, err)  # exists already: needs --force
    code, _, err = cli("detect", scene / "video.mp4", "--people", "1,", "-o", folder, "--force")
    assert code == 0, err
    assert sorted(p.name for p in folder.iterdir()) == ["people.json", "person_1.csv", "person_1.json"]
    code, text, err = cli("detect", scene / "video.mp4", "--people", "1", "-o", tmp_path / "one.csv")
    assert code == 0, err
    assert (tmp_path / "one.csv").is_file() and "with the subject" in text
