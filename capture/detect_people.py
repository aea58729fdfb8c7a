"""Running a pose model over a video into one `Track2D` per person (`capture.people`), streaming as
`capture.detect.detect_video` does (two batches of frames in memory).

The model is called without hint boxes, so it looks at the whole of every frame (a top-down model runs its person
detector, a bottom-up one returns everyone it finds; the built-in marker model must be built for several people:
``load_model("markers", max_people=...)``). Row ``r`` of every track is source frame ``reader.start + r *
reader.step``; frames that failed to decode are rows where nobody is seen. After tracking, the keypoints a person
was given only briefly where somebody else stands are dropped as the other's (`capture.contested`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .contested import drop_contested
from .detect import _batches
from .errors import CaptureError
from .models.base import PoseModel
from .people import PeopleChoice, PersonTrack, choose_people
from .people_tracker import PeopleTracker
from .video import VideoReader


@dataclass(frozen=True)
class PeopleReport:
    """What happened while detecting several people.

    Attributes:
        source: the video file; model: the model's name; frames: rows of every track.
        skipped: source frame indices that failed to decode.
        people: every person tracked (after linking and dropping), kept or not: ``(id, first row, last row, rows
            seen)``.
        kept: the identities ``choice`` kept, in order.
        dropped_fragments: fragments dropped as too short to be anybody (`capture.people`).
        links: fragments joined to an earlier one of the same person.
        choice: how the people were chosen (``"everyone"``, ``"people 1,3"``, ...).
        contested: keypoints dropped as another person's (`capture.contested`), over everyone tracked.
    """

    source: str
    model: str
    frames: int
    skipped: tuple[int, ...]
    people: tuple[tuple[int, int, int, int], ...]
    kept: tuple[int, ...]
    dropped_fragments: int
    links: int
    choice: str
    contested: int = 0

    def summary(self) -> str:
        """One line for the user."""
        seen = ", ".join(f"person {i} (frames {a}-{b}, seen in {n})" for i, a, b, n in self.people if i in self.kept)
        text = f"{len(self.kept)} of {len(self.people)} people tracked kept ({self.choice}): {seen}"
        if self.links:
            text += f"; {self.links} re-identified after a gap"
        if self.skipped:
            text += f"; {len(self.skipped)} frames failed to decode and were skipped"
        return text


def detect_people(
    reader: VideoReader,
    model: PoseModel,
    *,
    choice: PeopleChoice | None = None,
    progress: Callable[[int], None] | None = None,
    batch: int | None = None,
    tracker: PeopleTracker | None = None,
) -> tuple[list[PersonTrack], PeopleReport]:
    """Detect and track everyone in every kept frame of ``reader`` with ``model``; keep those ``choice`` says.

    Returns the kept people (each a `PersonTrack` with a track of the clip's rows) and the report. CaptureError
    when nobody is found in any frame (the message of `capture.detect_video`), when nobody is seen long enough to
    count, or when ``choice`` names an identity that was not seen (listing those that were).
    """
    choice = choice or PeopleChoice()
    size = int(batch or getattr(model, "batch_size", 1) or 1)
    if size < 1:
        raise CaptureError(f"invalid batch size {batch!r}; valid: an integer >= 1")
    if tracker is None:
        tracker = PeopleTracker(model.layout, fps=reader.fps, width=reader.width, height=reader.height)
    k = model.layout.num_keypoints
    batches = _batches(reader, size)
    try:
        for chunk in batches:
            results = model([frame for _, frame in chunk], None)
            if len(results) != len(chunk):
                raise CaptureError(f"model {model.name} returned {len(results)} results for {len(chunk)} frames")
            for (index, _), people in zip(chunk, results, strict=True):
                for p in people:
                    if np.shape(p.xy) != (k, 2) or np.shape(p.kp_score) != (k,):
                        raise CaptureError(
                            f"model {model.name} returned keypoints of shape {np.shape(p.xy)} and scores "
                            f"{np.shape(p.kp_score)}; expected ({k}, 2) and ({k},) for layout {model.layout.name}"
                        )
                tracker.update((index - reader.start) // reader.step, people)
            if progress is not None:
                progress(len(chunk))
    finally:
        batches.close()
    if not tracker.seen_anyone:
        raise CaptureError(f"no person found in {reader.path} (model {model.name}); is anybody in view?")
    skipped_rows = {(i - reader.start) // reader.step for i in reader.skipped}
    last = max(skipped_rows, default=-1)
    if last >= tracker.rows:  # failed frames after the last decoded one
        tracker.update(last, [])
    everyone, contested = drop_contested(tracker.people())
    if not everyone:
        raise CaptureError(
            f"no person seen in {reader.path} for at least {tracker.min_rows} frames (model {model.name}); is "
            "anybody in view for longer than a flicker?"
        )
    kept = choose_people(everyone, choice)
    report = PeopleReport(
        source=reader.path,
        model=model.name,
        frames=tracker.rows,
        skipped=tuple(reader.skipped),
        people=tuple((p.id, p.first, p.last, p.rows_seen) for p in everyone),
        kept=tuple(p.id for p in kept),
        dropped_fragments=tracker.dropped,
        links=sum(len(p.fragments) - 1 for p in everyone),
        choice=str(choice),
        contested=contested,
    )
    return kept, report
