"""Video reading: formats, fps/size/count, start/end/step, rotation metadata, streaming memory, broken files."""

from __future__ import annotations

import struct
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_VIDEO, require

from capture import CaptureError, open_video
from capture.video import fps_from_timestamps, parse_position

cv2 = pytest.importorskip("cv2")

BITS = 8  # frame number encoded as 8 black/white 16x16 blocks along the top row
W, H = 160, 64


def number_frame(n: int) -> np.ndarray:
    """A BGR frame ``[H, W, 3]`` whose top row of blocks spells ``n`` in binary; a white square marks its
    top-left corner (for orientation) and the rest is mid grey."""
    f = np.full((H, W, 3), 90, np.uint8)
    for b in range(BITS):
        f[16:32, 16 * (b + 1) : 16 * (b + 2)] = 255 if (n >> b) & 1 else 0
    f[40:56, 0:16] = 255
    return f


def read_number(frame: np.ndarray) -> int:
    gray = frame.mean(axis=2)
    return sum(1 << b for b in range(BITS) if gray[20:28, 16 * (b + 1) + 4 : 16 * (b + 2) - 4].mean() > 128)


def write_video(path: Path, fourcc: str, n: int, fps: float = 25.0) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    if not w.isOpened():
        pytest.skip(f"this OpenCV build cannot write {fourcc} to {path.suffix}")
    for i in range(n):
        w.write(number_frame(i))
    w.release()
    return path


@pytest.fixture(scope="module")
def avi(tmp_path_factory) -> Path:
    return write_video(tmp_path_factory.mktemp("v") / "clip.avi", "MJPG", 40)


@pytest.fixture(scope="module")
def mp4(tmp_path_factory) -> Path:
    return write_video(tmp_path_factory.mktemp("v") / "clip.mp4", "mp4v", 40)


@pytest.mark.parametrize(
    ("name", "fourcc"), [("a.avi", "MJPG"), ("a.mp4", "mp4v"), ("a.mov", "mp4v"), ("a.webm", "VP90")]
)
def test_formats_fps_size_count_and_content(tmp_path, name, fourcc):
    path = write_video(tmp_path / name, fourcc, 30, fps=30.0)
    reader = open_video(path)
    assert (reader.width, reader.height) == (W, H)
    assert reader.fps == pytest.approx(30.0)
    assert reader.frame_count == 30
    frames = list(reader)
    assert [i for i, _ in frames] == list(range(30))
    assert [read_number(f) for _, f in frames] == list(range(30))
    assert all(f.shape == (H, W, 3) and f.dtype == np.uint8 for _, f in frames)
    assert reader.skipped == [] and reader.frames_read == 30


@pytest.mark.parametrize(
    ("start", "end", "step", "expected"),
    [
        (None, None, 1, list(range(40))),
        ("10", "20", 1, list(range(10, 20))),
        ("10f", None, 7, list(range(10, 40, 7))),
        ("0.4s", "1.0s", 2, list(range(10, 25, 2))),  # 25 fps: 0.4 s is frame 10, 1.0 s is frame 25 (exclusive)
        (0.41, 12, 1, [11]),  # a float is seconds: first frame at or after 0.41 s is 11 (0.44 s)
        (5, None, 50, [5]),
    ],
)
def test_start_end_step(avi, start, end, step, expected):
    reader = open_video(avi, start=start, end=end, step=step)
    assert reader.frame_count == len(expected)
    assert reader.fps == pytest.approx(25.0 / step)
    got = [(i, read_number(f)) for i, f in reader]
    assert got == [(i, i) for i in expected]


def test_positions_syntax():
    assert parse_position("120", 30) == 120
    assert parse_position("120f", 30) == 120
    assert parse_position(" 7 F", 30) == 7
    assert parse_position("2.5s", 30) == 75
    assert parse_position("2.5", 30) == 75
    assert parse_position(".1s", 30) == 3
    assert parse_position("1s", 30) == 30
    assert parse_position(2.51, 30) == 76  # 2.51 s * 30 = 75.3 -> the first frame at or after it
    assert parse_position(None, 30) is None
    for bad in ("abc", "-3", "1.5f", "2m", "", True):
        with pytest.raises(CaptureError, match="invalid video position"):
            parse_position(bad, 30)


def test_bad_ranges(avi):
    with pytest.raises(CaptureError, match="not after"):
        open_video(avi, start=20, end=10)
    with pytest.raises(CaptureError, match="past the end"):
        open_video(avi, start="5s")
    with pytest.raises(CaptureError, match="step"):
        open_video(avi, step=0)


def test_fps_from_timestamps():
    t = np.arange(20) * 1000 / 29.97
    assert fps_from_timestamps(t) == pytest.approx(29.97)
    t[5] = t[4]  # a repeated timestamp does not bias the median step
    assert fps_from_timestamps(t) == pytest.approx(29.97)
    assert fps_from_timestamps(np.array([0.0, 0.0])) is None
    assert fps_from_timestamps(np.array([0.0, 0.1])) is None  # 10000 fps is absurd


def _rotate_mp4(src: Path, dst: Path) -> None:
    """Copy an MP4 and set its track's display matrix to "rotate 90 degrees clockwise" (ISO 14496-12 tkhd:
    a=0, b=1, c=-1, d=0, tx=height), as phones do for portrait videos."""
    data = bytearray(src.read_bytes())
    i = data.find(b"tkhd")
    assert i > 0 and data[i + 4] == 0  # version 0 tkhd
    off = i + 4 + 4 + 20 + 8 + 8  # version/flags, 5 x 32-bit fields, reserved, layer/group/volume/reserved
    assert struct.unpack(">9i", data[off : off + 36]) == (1 << 16, 0, 0, 0, 1 << 16, 0, 0, 0, 1 << 30)
    data[off : off + 36] = struct.pack(">9i", 0, 1 << 16, 0, -(1 << 16), 0, 0, H << 16, 0, 1 << 30)
    dst.write_bytes(bytes(data))


def test_rotation_metadata_applied_exactly_once(mp4, tmp_path):
    rotated = tmp_path / "portrait.mp4"
    _rotate_mp4(mp4, rotated)
    reader = open_video(rotated)
    assert reader.rotation == 90
    assert (reader.width, reader.height) == (H, W)
    for i, frame in reader:
        assert frame.shape == (W, H, 3)
        upright = np.rot90(number_frame(i), k=-1)  # clockwise
        assert np.abs(frame.astype(float) - upright).mean() < 12
        assert read_number(np.rot90(frame, k=1)) == i  # undoing the rotation gives the original back


def test_memory_does_not_grow_with_length(tmp_path):
    path = write_video(tmp_path / "long.avi", "MJPG", 300)
    frame_bytes = W * H * 3
    bound = 12 * frame_bytes
    # Control: keeping 40 frames is seen by tracemalloc (so the bound below is a real one).
    tracemalloc.start()
    kept = [f for i, f in open_video(path, end=40)]
    _, peak_kept = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(kept) == 40 and peak_kept > 40 * frame_bytes
    del kept
    tracemalloc.start()
    count = 0
    for _, frame in open_video(path):
        count += int(frame[0, 0, 0] >= 0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert count == 300
    assert peak < bound, f"peak {peak} bytes for 300 frames of {frame_bytes} bytes"


def test_not_a_video_empty_and_missing(tmp_path):
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n" * 50)
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    for path, match in ((text, "not a video"), (empty, "empty"), (tmp_path / "nope.mp4", "no such")):
        with pytest.raises(CaptureError, match=match) as info:
            open_video(path)
        assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_real_mp4_cut_in_half(tmp_path):
    src = require(SHARED_VIDEO)
    data = src.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CaptureError, match=r"cut\.mp4") as info:
        reader = open_video(cut)
        for _ in reader:
            pass
    assert "\n" not in str(info.value)


def test_avi_cut_short_while_reading(avi, tmp_path):
    data = avi.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    reader = open_video(cut)  # the header is intact: it opens and says 40 frames
    assert reader.frame_count == 40
    seen = []
    with pytest.raises(CaptureError, match="cut short"):
        for i, frame in reader:
            seen.append(read_number(frame) == i)
    assert 5 < len(seen) < 30 and all(seen)


class _FlakyCapture:
    """A stand-in for cv2.VideoCapture over frames 0..n-1 whose frames in ``bad`` fail to decode."""

    def __init__(self, n: int, bad: set[int]) -> None:
        self.n, self.bad, self.pos = n, bad, 0

    def grab(self) -> bool:
        self.pos += 1
        return self.pos - 1 < self.n and (self.pos - 1) not in self.bad

    def retrieve(self):
        return True, number_frame(self.pos - 1)


def test_frames_failing_mid_stream_are_skipped_and_counted(avi):
    reader = open_video(avi, step=2)
    got = [i for i, _ in reader._frames(_FlakyCapture(40, {4, 5, 6, 21}))]
    assert reader.skipped == [4, 6]  # 5 and 21 are not kept by step 2 anyway
    assert got == [i for i in range(0, 40, 2) if i not in (4, 6)]


class _LyingCapture:
    """A real cv2.VideoCapture whose container says fps 0 and frame count -1 (as some streams and muxers do)."""

    def __init__(self, cap) -> None:
        self._cap = cap

    def get(self, prop):
        if prop == cv2.CAP_PROP_FPS:
            return 0.0
        if prop == cv2.CAP_PROP_FRAME_COUNT:
            return -1.0
        return self._cap.get(prop)

    def __getattr__(self, name):
        return getattr(self._cap, name)


def test_container_that_lies_about_fps_and_count(avi, monkeypatch):
    import capture.video as video

    real_open = video._open_capture
    monkeypatch.setattr(video, "_open_capture", lambda path: _LyingCapture(real_open(path)))
    reader = open_video(avi, start="0.2s", step=5)
    assert reader.source_fps == pytest.approx(25.0)  # measured from the 40 ms timestamps
    assert reader.fps == pytest.approx(5.0) and reader.start == 5
    assert reader.frame_count is None and reader.source_frame_count is None
    got = [(i, read_number(f)) for i, f in reader]
    assert got == [(i, i) for i in range(5, 40, 5)] and reader.frames_read == 7


def test_rotation_applied_here_when_the_build_does_not(mp4, tmp_path, monkeypatch):
    import capture.video as video

    rotated = tmp_path / "portrait.mp4"
    _rotate_mp4(mp4, rotated)
    auto = [(i, f.copy()) for i, f in open_video(rotated)]
    real_open = video._open_capture

    def no_auto(path):
        cap = real_open(path)
        cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 0)  # as a build without automatic rotation behaves
        return cap

    monkeypatch.setattr(video, "_open_capture", no_auto)
    reader = open_video(rotated)
    assert reader.rotation == 90 and (reader.width, reader.height) == (H, W)
    manual = list(reader)
    assert len(manual) == len(auto) == 40
    for (i, a), (j, b) in zip(auto, manual, strict=True):
        assert i == j and b.shape == a.shape
        assert np.abs(a.astype(float) - b).mean() < 1.0


def test_a_file_that_will_not_open_prints_nothing_but_our_error(tmp_path, capfd):
    """FFmpeg's and OpenCV's own lines for a file they cannot open ("moov atom not found", "can't be used to
    capture by name") do not reach the process's stderr; only the raised error speaks. Read at the descriptor
    level (``capfd``), where the native libraries write."""
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 40)
    capfd.readouterr()
    with pytest.raises(CaptureError, match="not a video"):
        open_video(bad)
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    print("stderr still works", file=sys.stderr)  # descriptor 2 is restored after the opening
    sys.stderr.flush()
    assert capfd.readouterr().err == "stderr still works\n"
