"""Reading videos frame by frame through OpenCV's FFmpeg backend (H.264, VP9, MJPEG, ...; MP4, MOV, AVI, WebM).

Conventions:
- Frames are BGR uint8 ``[height, width, 3]``, upright: the rotation stored by phones in the container (the
  display matrix, read by OpenCV as ``CAP_PROP_ORIENTATION_META``) is applied exactly once. OpenCV 5 applies it
  itself when ``CAP_PROP_ORIENTATION_AUTO`` is on (we switch it on); if a build refuses that switch we rotate here.
  ``width``/``height`` are those of the upright frames (taken from the first decoded frame).
- Frame indices are those of the source video, from 0. ``start`` is inclusive and ``end`` exclusive.
- A position (``start``/``end``) is either a frame index or a time in seconds:

  ========================  =========================================
  ``120``, ``"120"``, ``"120f"``   frame 120 (an int, or digits with an optional ``f``)
  ``2.5``, ``"2.5"``, ``"2.5s"``   2.5 s: the first frame whose time ``index / fps`` is >= 2.5 s
  ========================  =========================================

  (a Python float or a number with a decimal point or an ``s`` is seconds.)
- Frame rate: the container's. When it is 0, NaN or absurd (over 1000), it is measured from the timestamps of
  the first frames (``CAP_PROP_POS_MSEC``). Frame count: the container's; when it is 0 or negative the count is
  unknown (``frame_count`` is None) and frames are simply read until the stream ends.
- Frames that fail to decode in the middle of the stream are skipped and their source indices kept in
  ``VideoReader.skipped`` (the caller warns). A stream that ends more than ``max(2, 2%)`` frames before the
  container's frame count is cut short: `CaptureError`. A file that is not a video or has no decodable frame:
  `CaptureError`.

Memory: one decoded frame at a time; nothing is cached, so memory does not grow with the length of the video.
Skipping (before ``start`` and between ``step``s) uses ``grab()`` without converting the frame to BGR.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import CaptureError

MAX_FPS = 1000.0
_RETRIES = 5  # consecutive failed grabs tolerated in the middle of a stream before deciding it has ended
_POSITION = re.compile(r"^\s*(?:(?P<frames>\d+)\s*f?|(?P<seconds>\d+(?:\.\d*)?|\.\d+)\s*s?)\s*$", re.IGNORECASE)


def parse_position(value: int | float | str | None, fps: float) -> int | None:
    """A start/end position as a source frame index (see the module docstring for the syntax); None stays None."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise CaptureError(f"invalid video position {value!r}; valid: a frame (120 or 120f) or seconds (2.5s)")
    if isinstance(value, int | np.integer):
        frames: int | None = int(value)
        seconds = None
    elif isinstance(value, float | np.floating):
        frames, seconds = None, float(value)
    else:
        text = str(value)
        m = _POSITION.match(text)
        if m is None or (m["frames"] is None and m["seconds"] is None):
            raise CaptureError(
                f"invalid video position {text!r}; valid: a frame index (120 or 120f) or seconds (2.5 or 2.5s)"
            )
        if m["frames"] is not None:
            frames, seconds = int(m["frames"]), None
        else:
            frames, seconds = None, float(m["seconds"])
    if frames is not None:
        if frames < 0:
            raise CaptureError(f"invalid video position {value!r}: frames count from 0")
        return frames
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        raise CaptureError(f"invalid video position {value!r}: seconds must be >= 0")
    return max(0, math.ceil(seconds * fps - 1e-6))


def fps_from_timestamps(times_ms: np.ndarray) -> float | None:
    """Frame rate from frame timestamps ``[frames]`` in milliseconds: 1000 / the median positive step; None when
    there are fewer than two distinct timestamps."""
    t = np.asarray(times_ms, dtype=np.float64)
    t = t[np.isfinite(t)]
    steps = np.diff(t)
    steps = steps[steps > 0]
    if steps.size == 0:
        return None
    fps = 1000.0 / float(np.median(steps))
    return fps if 0 < fps <= MAX_FPS else None


@contextlib.contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """The process's stderr (file descriptor 2) pointed at the null device for the block: FFmpeg and OpenCV print
    their own lines there when a file will not open ("moov atom not found", "can't be used to capture by name"),
    which would stand above the one-line error we raise. Python's ``sys.stderr`` is flushed first; where there is no
    descriptor 2 to save (an embedding host), nothing is changed."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
        finally:
            os.close(null)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _open_capture(path: str):  # -> cv2.VideoCapture
    import cv2

    with _native_stderr_silenced():  # only the opening: decoding messages later (a damaged frame) stay visible
        cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        raise CaptureError(
            f"{path}: not a video OpenCV/FFmpeg can read (empty, cut short, or another kind of file); "
            "valid: MP4, MOV, AVI, WebM, MKV with H.264, VP9, MJPEG, ..."
        )
    cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 1)
    return cap


class VideoReader:
    """A video opened for reading; iterate it for ``(source_frame_index, frame_bgr)``.

    Attributes:
        path: the file.
        source_fps: frames per second of the file (container, or measured).
        fps: frames per second of the output (``source_fps / step``).
        width, height: size of the upright frames in pixels.
        rotation: degrees of rotation applied to make frames upright (0, 90, 180, 270), from the container.
        start, end, step: source frames ``start, start + step, ...`` below ``end`` (None: to the end).
        source_frame_count: frames in the file according to the container, or None when unknown.
        frame_count: frames the iteration yields (after start/end/step), or None when unknown.
        skipped: source indices of frames that failed to decode (filled while iterating).
        frames_read: frames yielded so far.
    """

    def __init__(self, path: str | os.PathLike[str], *, start=None, end=None, step: int = 1) -> None:
        import cv2

        self.path = str(path)
        if not Path(self.path).is_file():
            raise CaptureError(f"{self.path}: no such video file")
        if Path(self.path).stat().st_size == 0:
            raise CaptureError(f"{self.path}: the file is empty; expected a video")
        if isinstance(step, bool) or not isinstance(step, int | np.integer) or step < 1:
            raise CaptureError(f"invalid step {step!r}; valid: an integer >= 1 (keep every Nth frame)")
        self.step = int(step)
        cap = _open_capture(self.path)
        try:
            fps = float(cap.get(cv2.CAP_PROP_FPS))
            count = float(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            meta = round(cap.get(cv2.CAP_PROP_ORIENTATION_META) or 0) % 360
            auto = bool(cap.get(cv2.CAP_PROP_ORIENTATION_AUTO))
            ok, first = cap.read()
            if not ok or first is None or first.size == 0:
                raise CaptureError(f"{self.path}: no frame could be decoded (empty, cut short or corrupt video)")
            if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
                fps = self._measure_fps(cap, fps)
        finally:
            cap.release()
        self.rotation = meta if meta in (90, 180, 270) else 0
        self._rotate_here = self.rotation if not auto else 0
        first = self._upright(first)
        self.height, self.width = int(first.shape[0]), int(first.shape[1])
        self.source_fps = fps
        self.fps = fps / self.step
        self.source_frame_count = int(count) if math.isfinite(count) and count > 0 else None
        self.start = parse_position(start, fps) or 0
        self.end = parse_position(end, fps)
        if self.end is not None and self.end <= self.start:
            raise CaptureError(
                f"{self.path}: --end ({end}) is not after --start ({start}); the end is exclusive, give a later one"
            )
        if self.source_frame_count is not None and self.start >= self.source_frame_count:
            last = self.source_frame_count - 1
            raise CaptureError(
                f"{self.path}: start {start} (frame {self.start}) is past the end of the video "
                f"({self.source_frame_count} frames at {fps:.4g} fps: the last, frame {last}, is at {last / fps:.3f} s)"
            )
        stop = self.end
        if self.source_frame_count is not None:
            stop = self.source_frame_count if stop is None else min(stop, self.source_frame_count)
        self.frame_count = None if stop is None else len(range(self.start, stop, self.step))
        self.skipped: list[int] = []
        self.frames_read = 0

    def _measure_fps(self, cap, claimed: float) -> float:
        import cv2

        times = [cap.get(cv2.CAP_PROP_POS_MSEC)]
        for _ in range(30):
            if not cap.grab():
                break
            times.append(cap.get(cv2.CAP_PROP_POS_MSEC))
        fps = fps_from_timestamps(np.array(times))
        if fps is None:
            raise CaptureError(
                f"{self.path}: the container gives no usable frame rate ({claimed!r}) and the frame timestamps "
                "do not tell it either; re-encode the video with a fixed frame rate"
            )
        return fps

    def _upright(self, frame: np.ndarray) -> np.ndarray:
        if not self._rotate_here:
            return frame
        import cv2

        code = {90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}
        return cv2.rotate(frame, code[self._rotate_here])

    def __repr__(self) -> str:
        return (
            f"VideoReader({self.path!r}, {self.width}x{self.height}, {self.fps:g} fps, "
            f"frames {self.start}:{self.end}:{self.step}, frame_count={self.frame_count})"
        )

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        """``(source_frame_index, frame_bgr [height, width, 3] uint8)`` for each kept frame, in order."""
        self.skipped = []
        self.frames_read = 0
        cap = _open_capture(self.path)
        try:
            yield from self._frames(cap)
        finally:
            cap.release()

    def _frames(self, cap) -> Iterator[tuple[int, np.ndarray]]:
        index = 0  # source index of the next frame the stream gives
        failures = 0
        stop = self.end
        while stop is None or index < stop:
            wanted = index >= self.start and (index - self.start) % self.step == 0
            if not cap.grab():
                if self.source_frame_count is None or index >= self.source_frame_count or failures >= _RETRIES:
                    break
                failures += 1
                if wanted:
                    self.skipped.append(index)
                index += 1
                continue
            failures = 0
            if wanted:
                ok, frame = cap.retrieve()
                if ok and frame is not None and frame.size:
                    frame = self._upright(frame)
                    if frame.shape[:2] != (self.height, self.width):
                        raise CaptureError(
                            f"{self.path}: frame {index} is {frame.shape[1]}x{frame.shape[0]}, the first was "
                            f"{self.width}x{self.height}; videos that change size are not supported"
                        )
                    self.frames_read += 1
                    yield index, frame
                else:
                    self.skipped.append(index)
            index += 1
        # Frames counted as failed just before the end were the end itself, not decode failures.
        end_of_stream = index - failures
        self.skipped = [i for i in self.skipped if i < end_of_stream]
        self._check_complete(end_of_stream)

    def _check_complete(self, end_of_stream: int) -> None:
        expected = self.source_frame_count
        if expected is None:
            return
        target = expected if self.end is None else min(self.end, expected)
        if end_of_stream >= target:
            return
        if target - end_of_stream > max(2, round(0.02 * expected)):
            raise CaptureError(
                f"{self.path}: the video is cut short: the container says {expected} frames but decoding stopped "
                f"at frame {end_of_stream}; the file is probably incomplete (copy or export it again)"
            )


def open_video(path: str | os.PathLike[str], *, start=None, end=None, step: int = 1) -> VideoReader:
    """Open a video for streaming reading; see the module docstring for positions, rotation and failures.

    Args:
        path: the video file.
        start: first source frame kept (inclusive): a frame index (``120``, ``"120f"``) or seconds (``"2.5s"``).
        end: source position where reading stops (exclusive), same syntax; None: to the end.
        step: keep every ``step``-th frame from ``start`` (the output fps is ``source_fps / step``).
    """
    return VideoReader(path, start=start, end=end, step=step)
