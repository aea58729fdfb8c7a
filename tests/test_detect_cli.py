"""Running a pose model over a video (`capture.detect_video`) and `monocap detect`, with a fake model that reads
the frame number from the pixels, and with the real YOLO11n-pose model on the shared clip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_MODEL, SHARED_VIDEO, require
from test_video import _FlakyCapture, read_number, write_video

from capture import COCO17, CaptureError, detect_video, open_video
from capture.keypoint_files import read_keypoints
from capture.tracking import keypoint_box
from capture.video import VideoReader

pytest.importorskip("cv2")

TEMPLATE = np.stack([np.linspace(-0.2, 0.2, 17), np.linspace(-0.5, 0.5, 17)], axis=1)  # 17 points, unit height


def subject_xy(n: int) -> np.ndarray:
    """Where the fake model puts the subject's keypoints in frame ``n`` ``[17, 2]``."""
    return TEMPLATE * 40 + [60 + 1.5 * n, 32 + 0.25 * n]


class FakePerson:
    def __init__(self, xy: np.ndarray, score: float = 0.8) -> None:
        self.xy = xy
        self.kp_score = np.linspace(0.5, 1.0, 17)
        self.score = score
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        self.box = np.concatenate([lo - 2, hi + 2])


class FakeModel:
    """Finds the subject (and a small bystander in the corner) in every frame whose number is not in ``empty``."""

    layout = COCO17
    name = "fake"

    def __init__(self, batch_size: int = 3, empty: frozenset[int] = frozenset(), interrupt_at: int | None = None):
        self.batch_size = batch_size
        self.empty = empty
        self.interrupt_at = interrupt_at
        self.calls: list[tuple[list[int], list[np.ndarray | None]]] = []

    def __call__(self, frames, boxes=None):
        numbers = [read_number(f) for f in frames]
        self.calls.append((numbers, list(boxes) if boxes is not None else [None] * len(frames)))
        if self.interrupt_at is not None and len(self.calls) >= self.interrupt_at:
            raise KeyboardInterrupt
        out = []
        for n in numbers:
            if n in self.empty:
                out.append([])
            else:
                out.append([FakePerson(TEMPLATE * 10 + [10, 10], 0.9), FakePerson(subject_xy(n))])
        return out


class NobodyModel(FakeModel):
    def __call__(self, frames, boxes=None):
        return [[] for _ in frames]


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return write_video(tmp_path_factory.mktemp("det") / "clip.avi", "MJPG", 40)


def test_detect_video_rows_hints_batches_and_report(video):
    reader = open_video(video, start=5, step=2)
    model = FakeModel(batch_size=3, empty=frozenset({15, 16}))
    done = []
    track, report = detect_video(reader, model, progress=done.append)
    kept = list(range(5, 40, 2))
    assert track.num_frames == len(kept) and sum(done) == len(kept)
    assert track.fps == pytest.approx(12.5) and (track.width, track.height) == (160, 64)
    assert track.layout is COCO17
    for row, n in enumerate(kept):
        if n == 15:
            assert np.all(np.isnan(track.xy[row])) and np.all(np.isnan(track.score[row]))
        else:
            np.testing.assert_allclose(track.xy[row], subject_xy(n))
            np.testing.assert_allclose(track.score[row], np.linspace(0.5, 1.0, 17))
    assert report.missing == (kept.index(15),) and report.skipped == () and report.frames == len(kept)
    assert report.found == len(kept) - 1
    # Batches of at most 3; the hint is None until the subject is chosen and right after it was lost, else a box
    # around the previous keypoints that contains the subject in the new frame.
    assert all(len(numbers) <= 3 for numbers, _ in model.calls)
    assert model.calls[0][1] == [None, None, None]
    hints = {n: h for numbers, boxes in model.calls for n, h in zip(numbers, boxes, strict=True)}
    # Batches [5, 7, 9], [11, 13, 15], [17, 19, 21]: the subject was lost in 15, so the next batch has no hints.
    assert hints[17] is None and hints[19] is None and hints[21] is None
    for n in (11, 13, 23, 27, 39):
        box = hints[n]
        xy = subject_xy(n)
        assert box is not None and np.all(box[:2] <= xy.min(axis=0)) and np.all(box[2:] >= xy.max(axis=0))


def test_batch_size_does_not_change_the_result(video):
    a, _ = detect_video(open_video(video), FakeModel(batch_size=1))
    b, _ = detect_video(open_video(video), FakeModel(batch_size=7))
    c, _ = detect_video(open_video(video), FakeModel(batch_size=1), batch=16)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.xy, c.xy)


def test_frames_that_fail_to_decode_are_nan_rows(video, monkeypatch):
    reader = open_video(video)
    monkeypatch.setattr(reader, "_frames", lambda cap: VideoReader._frames(reader, _FlakyCapture(40, {3, 4})))
    track, report = detect_video(reader, FakeModel())
    assert track.num_frames == 40 and report.skipped == (3, 4) and report.missing == ()
    assert np.all(np.isnan(track.xy[3:5])) and np.all(np.isfinite(track.xy[5]))
    assert report.found == 38 and "2 frames failed to decode" in report.summary()


def test_nobody_in_the_video(video):
    with pytest.raises(CaptureError, match=r"no person found in .*clip\.avi"):
        detect_video(open_video(video), NobodyModel())
    with pytest.raises(CaptureError, match="no person in box"):
        detect_video(open_video(video), FakeModel(), person="150,0,160,5")


# --- the command ------------------------------------------------------------------------------------------------


@pytest.fixture
def fake_load(monkeypatch):
    import capture.models

    made = []

    def install(model):
        def load_model(spec, *, model_type=None, detector=None, threads=None, max_people=1):
            assert max_people == 1  # one person: the models find one (several: tests/test_people_cli.py)
            made.append((spec, model_type, detector, threads))
            return model

        monkeypatch.setattr(capture.models, "load_model", load_model, raising=False)
        return made

    return install


def test_cli_writes_long_csv_and_sidecar(cli, video, tmp_path, fake_load):
    made = fake_load(FakeModel())
    out = tmp_path / "k.csv"
    code, stdout, err = cli(
        "detect", video, "-o", out, "--model", "markers", "--start", "4", "--end", "0.8s", "--step", "3", "--threads", 2
    )
    assert code == 0, err
    assert made == [("markers", None, None, 2)]
    side = json.loads((tmp_path / "k.json").read_text())
    assert side == {"fps": pytest.approx(25 / 3), "width": 160, "height": 64, "layout": "coco17"}
    track = read_keypoints(out)
    kept = list(range(4, 20, 3))
    assert track.num_frames == len(kept)
    for row, n in enumerate(kept):
        np.testing.assert_allclose(track.xy[row], subject_xy(n), atol=1e-6)
    assert f"{len(kept)} of {len(kept)} frames" in stdout and "wrote" in stdout


def test_cli_person_box_and_filter(cli, video, tmp_path, fake_load):
    fake_load(FakeModel())
    out = tmp_path / "corner.csv"
    code, _, err = cli(
        "detect", video, "-o", out, "--model", "markers", "--person", "5,5,15,15", "--filter", "butterworth"
    )
    assert code == 0, err
    track = read_keypoints(out)
    centre = keypoint_box(track.xy[20], track.score[20])
    # The small corner person (static) was followed; Butterworth leaves a static track where it was.
    np.testing.assert_allclose(centre, [8, 5, 12, 15], atol=1e-6)


def test_cli_corrupt_video_nobody_and_bad_options(cli, video, tmp_path, fake_load):
    fake_load(NobodyModel())
    bad = tmp_path / "bad.mp4"
    bad.write_text("not a video\n" * 100)
    out = tmp_path / "k.csv"
    for args, match in (
        ((bad, "-o", out), "not a video"),
        ((video, "-o", out), "no person found"),
        ((video, "-o", out, "--person", "1,2"), "invalid --person"),
        ((video, "-o", out, "--filter", "kalman"), "unknown --filter"),
        ((video, "-o", out, "--start", "soon"), "invalid video position"),
        ((video, "-o", tmp_path / "k.txt"), ".csv"),
        ((video, "-o", video), ".csv"),
    ):
        code, _, err = cli("detect", *args, "--model", "markers")
        assert code == 2, (args, err)
        assert err.startswith("monocap: error:") and err.strip().count("\n") == 0 and match in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mp4"]


def test_cli_interrupt_leaves_no_output(cli, video, tmp_path, fake_load):
    fake_load(FakeModel(batch_size=2, interrupt_at=3))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code, _, _ = cli("detect", video, "-o", out_dir / "k.csv", "--model", "markers")
    assert code == 130
    assert list(out_dir.iterdir()) == []


def test_cli_help_says_default_model(cli):
    code, out, _ = cli("detect", "--help")
    assert code == 0 and "markers" in out and "--person" in out
    assert "[default: auto]" in out and "rtmpose-m" in out


def _real_load_model():
    import capture.models

    load = getattr(capture.models, "load_model", None)
    if load is None:
        pytest.skip("capture.models.load_model is not available yet")
    return load


def test_cli_non_onnx_model_file(cli, video, tmp_path):
    _real_load_model()
    model = tmp_path / "model.onnx"
    model.write_text("definitely not an ONNX protobuf\n")
    out = tmp_path / "k.csv"
    code, _, err = cli("detect", video, "-o", out, "--model", model)
    assert code == 2 and err.startswith("monocap: error:") and err.strip().count("\n") == 0, err
    assert not out.exists()


def test_real_model_first_20_frames():
    video = require(SHARED_VIDEO)
    model = _real_load_model()(str(require(SHARED_MODEL)), threads=2)
    reader = open_video(video, end=20)
    track, report = detect_video(reader, model)
    assert (track.width, track.height) == (1088, 1920) and track.fps == pytest.approx(60)
    assert track.num_frames == 20 and report.missing == () and report.skipped == ()
    assert track.layout.num_keypoints == 17
    xy = track.xy
    assert np.all(np.isfinite(xy))
    assert np.all((xy[..., 0] >= 0) & (xy[..., 0] <= 1088) & (xy[..., 1] >= 0) & (xy[..., 1] <= 1920))
    # The man stands in the lab: the body spans a good part of the image height, and barely moves in 1/3 s.
    height = np.nanmax(xy[..., 1], axis=1) - np.nanmin(xy[..., 1], axis=1)
    assert np.all(height > 0.3 * 1920)
    assert np.nanmax(np.abs(np.diff(np.nanmean(xy, axis=1), axis=0))) < 40


def test_cli_creates_missing_folders_and_refuses_existing_outputs(cli, video, tmp_path, fake_load):
    """Issue 26.3 and 26.6: `-o missing/d.csv` failed after the whole detection; now the folder is made. An existing
    output (the CSV or its sidecar) needs --force."""
    fake_load(FakeModel())
    out = tmp_path / "missing" / "deeper" / "d.csv"
    code, _, err = cli("detect", video, "-o", out, "--model", "markers", "--end", "6")
    assert code == 0, err
    assert sorted(p.name for p in out.parent.iterdir()) == ["d.csv", "d.json"]
    (out.parent / "d.csv").unlink()  # the sidecar alone is an output that exists
    code, _, err = cli("detect", video, "-o", out, "--model", "markers", "--end", "6")
    assert code == 2 and f"{out.parent / 'd.json'}: the sidecar of -o" in err and "--force" in err
    code, _, err = cli("detect", video, "-o", out, "--model", "markers", "--end", "6", "--force")
    assert code == 0, err
    assert read_keypoints(out).num_frames == 6


def test_cli_output_problems_stop_before_the_video_is_opened(cli, video, tmp_path, monkeypatch, fake_load):
    """Issue 26.3: every output path is checked before the first frame is decoded."""
    import capture

    fake_load(FakeModel())
    opened = []
    monkeypatch.setattr(capture, "open_video", lambda *a, **k: opened.append(a) or open_video(*a, **k))
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "k.json").write_text("{}")
    for out, needle in (
        (tmp_path / "a_file" / "k.csv", "is a file, not a folder"),
        (tmp_path / "k.csv", "k.json: the sidecar of -o"),
        (tmp_path / "folder.csv", "is an existing folder"),
    ):
        if out.name == "folder.csv":
            out.mkdir()
        code, _, err = cli("detect", video, "-o", out, "--model", "markers")
        assert code == 2 and needle in err and err.count("\n") == 1, err
    assert opened == []


def test_cli_failure_removes_the_folders_it_created(cli, video, tmp_path, fake_load):
    fake_load(NobodyModel())
    code, _, err = cli("detect", video, "-o", tmp_path / "new" / "sub" / "k.csv", "--model", "markers")
    assert code == 2 and "no person found" in err
    assert list(tmp_path.iterdir()) == []


def test_one_frame_is_one_frame(cli, video, tmp_path, fake_load):
    """Issue 26.8: "1 of 1 frames"."""
    fake_load(FakeModel())
    code, out, err = cli("detect", video, "-o", tmp_path / "k.csv", "--model", "markers", "--end", "1")
    assert code == 0, err
    assert "1 of 1 frame with the subject" in out and "frames" not in out.splitlines()[0]


def test_cli_a_missing_model_file_stops_before_the_video_is_opened(cli, video, tmp_path, monkeypatch):
    import capture

    opened = []
    monkeypatch.setattr(capture, "open_video", lambda *a, **k: opened.append(a) or open_video(*a, **k))
    code, _, err = cli("detect", video, "-o", tmp_path / "k.csv", "--model", tmp_path / "yolo.onnx")
    assert code == 2 and err.count("\n") == 1 and "no such file, and not a model name" in err, err
    assert "auto, markers, rtmpose-m" in err and opened == [] and list(tmp_path.iterdir()) == []
