"""Running a pose model over a video into one subject's `Track2D`, streaming (two batches of frames in memory: the
next one decodes while the model runs on this one).

Row ``r`` of the track is source frame ``reader.start + r * reader.step`` (fps = ``reader.fps``). Frames that failed
to decode and frames where the subject was not found are rows of NaN keypoints; the `DetectReport` lists both.
Frames are batched by ``model.batch_size``; each frame of a batch gets the tracker's hint box from the last frame
before the batch (widened a little per frame ahead, see `SubjectTracker.hint_box`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .errors import CaptureError
from .models.base import PoseModel
from .track import Track2D
from .tracking import PersonChoice, SubjectTracker, parse_person
from .video import VideoReader


@dataclass(frozen=True)
class DetectReport:
    """What happened while detecting.

    Attributes:
        source: the video file.
        model: the model's name.
        frames: rows of the track (output frames).
        skipped: source frame indices that failed to decode (their rows are NaN).
        missing: row indices where the subject was not found in a decoded frame (NaN rows).
        person: how the subject was chosen (``"largest central person"``, ``"person 1"``, ...).
    """

    source: str
    model: str
    frames: int
    skipped: tuple[int, ...]
    missing: tuple[int, ...]
    person: str

    @property
    def found(self) -> int:
        """Rows with the subject."""
        return self.frames - len(self.missing) - len(self.skipped)

    def summary(self) -> str:
        """One line for the user."""
        text = f"{self.found} of {self.frames} frames with the subject ({self.person})"
        if self.missing:
            text += f"; not found in {len(self.missing)}"
        if self.skipped:
            text += f"; {len(self.skipped)} frames failed to decode and were skipped"
        return text


def _batches(reader: VideoReader, size: int) -> Iterator[list[tuple[int, np.ndarray]]]:
    """Batches of ``(index, frame)``; the next batch is decoded in a background thread while the caller runs the
    model on this one (OpenCV releases the GIL while decoding; two batches in memory at most). Closing the generator
    (an error or Ctrl-C in the caller) stops the decoding after the frame under way, not after the whole batch, and
    releases the video."""
    it = iter(reader)
    stop = threading.Event()

    def read() -> list[tuple[int, np.ndarray]]:
        batch: list[tuple[int, np.ndarray]] = []
        while len(batch) < size and not stop.is_set():
            item = next(it, None)
            if item is None:
                break
            batch.append(item)
        return batch

    pool = ThreadPoolExecutor(1, thread_name_prefix="decode")
    try:
        ahead = pool.submit(read)
        while batch := ahead.result():
            ahead = pool.submit(read)
            yield batch
    finally:
        stop.set()
        pool.shutdown(wait=True, cancel_futures=True)
        if hasattr(it, "close"):
            it.close()


def detect_video(
    reader: VideoReader,
    model: PoseModel,
    *,
    person: PersonChoice | str | None = None,
    progress: Callable[[int], None] | None = None,
    batch: int | None = None,
) -> tuple[Track2D, DetectReport]:
    """Detect the subject in every kept frame of ``reader`` with ``model``.

    Args:
        reader: an opened video (`capture.open_video`).
        model: a pose model (`capture.models.load_model`).
        person: which person to follow (a `PersonChoice` or ``--person`` text); None: the largest, most central.
        progress: called with the number of frames done after each batch.
        batch: frames per model call (default ``model.batch_size``).

    Returns:
        the track (``xy [frames, keypoints, 2]`` pixels, fps and image size of the reader, the model's layout)
        and the report. CaptureError when nobody (or nobody matching ``person``) is found in any frame.
    """
    choice = person if isinstance(person, PersonChoice) else parse_person(person)
    size = int(batch or getattr(model, "batch_size", 1) or 1)
    if size < 1:
        raise CaptureError(f"invalid batch size {batch!r}; valid: an integer >= 1")
    k = model.layout.num_keypoints
    tracker = SubjectTracker(choice, image_size=(reader.width, reader.height))
    rows_xy: list[np.ndarray] = []
    rows_score: list[np.ndarray] = []
    missing: list[int] = []
    nan_xy = np.full((k, 2), np.nan)
    nan_score = np.full(k, np.nan)
    batches = _batches(reader, size)
    try:
        for chunk in batches:
            frames = [frame for _, frame in chunk]
            hints = [tracker.hint_box(frames_ahead=i + 1) for i in range(len(chunk))]
            results = model(frames, hints)
            if len(results) != len(frames):
                raise CaptureError(f"model {model.name} returned {len(results)} results for {len(frames)} frames")
            for (index, _), people in zip(chunk, results, strict=True):
                row = (index - reader.start) // reader.step
                while len(rows_xy) < row:  # frames that failed to decode
                    rows_xy.append(nan_xy)
                    rows_score.append(nan_score)
                subject = tracker.update(people)
                if subject is None:
                    missing.append(row)
                    rows_xy.append(nan_xy)
                    rows_score.append(nan_score)
                    continue
                xy = np.asarray(subject.xy, dtype=np.float64)
                score = np.asarray(subject.kp_score, dtype=np.float64)
                if xy.shape != (k, 2) or score.shape != (k,):
                    raise CaptureError(
                        f"model {model.name} returned keypoints of shape {xy.shape} and scores {score.shape}; "
                        f"expected ({k}, 2) and ({k},) for layout {model.layout.name}"
                    )
                rows_xy.append(xy)
                rows_score.append(np.clip(score, 0.0, 1.0))
            if progress is not None:
                progress(len(chunk))
    finally:
        batches.close()  # an error or Ctrl-C stops the decoding now, not when the generator is collected
    if not tracker.started:
        if tracker.seen_anyone:
            raise CaptureError(f"no {choice} found in {reader.path}; check --person against the first frame")
        raise CaptureError(f"no person found in {reader.path} (model {model.name}); is anybody in view?")
    skipped_rows = {(i - reader.start) // reader.step for i in reader.skipped}
    while len(rows_xy) <= max(skipped_rows, default=-1):  # failed frames after the last decoded one
        rows_xy.append(nan_xy)
        rows_score.append(nan_score)
    track = Track2D(
        layout=model.layout,
        xy=np.stack(rows_xy) if rows_xy else np.zeros((0, k, 2)),
        score=np.stack(rows_score) if rows_score else np.zeros((0, k)),
        fps=reader.fps,
        width=reader.width,
        height=reader.height,
    )
    report = DetectReport(
        source=reader.path,
        model=model.name,
        frames=track.num_frames,
        skipped=tuple(reader.skipped),
        missing=tuple(r for r in missing if r not in skipped_rows),
        person=str(choice),
    )
    return track, report
