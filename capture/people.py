"""Several people in one clip: which to keep (``--people``) and each one's track.

`capture.people_tracker` follows everyone (identities 1, 2, ... by first sighting); `choose_people` keeps those the
user asked for; `capture.detect_people` chains both over a video.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import CaptureError
from .track import Track2D


@dataclass(frozen=True)
class PeopleChoice:
    """Which people to keep (``--people``).

    Attributes:
        count: keep the ``count`` people seen in the most rows (ties: the lower identity); None: see ``ids``.
        ids: keep exactly these identities; None with ``count`` None: everyone.
    """

    count: int | None = None
    ids: tuple[int, ...] | None = None

    @property
    def single(self) -> bool:
        """``--people 1``: one person, followed as without ``--people`` (`capture.tracking`)."""
        return self.count == 1

    def __str__(self) -> str:
        if self.ids is not None:
            return "people " + ",".join(str(i) for i in self.ids)
        return "everyone" if self.count is None else f"the {self.count} people seen longest"


def parse_people(text: str) -> PeopleChoice:
    """``--people`` text: ``all``; ``N`` (the N people seen longest, N >= 1); ``ID,ID,...`` (those identities; one
    alone is written ``ID,``)."""
    raw = str(text).strip().lower()
    if raw == "all":
        return PeopleChoice()
    try:
        if "," not in raw:
            count = int(raw)
            if count >= 1:
                return PeopleChoice(count=count)
        else:
            ids = tuple(int(p) for p in raw.split(",") if p.strip())
            if ids and all(i >= 1 for i in ids) and len(set(ids)) == len(ids):
                return PeopleChoice(ids=ids)
    except ValueError:
        pass
    raise CaptureError(
        f"invalid --people {text!r}; valid: all, a number N >= 1 (the N people seen longest; 1 follows one person "
        "as without --people), or identities ID,ID (one alone: ID,) as listed by an earlier run"
    )


@dataclass(frozen=True, eq=False)
class PersonTrack:
    """One person of a clip.

    Attributes:
        id: the identity (1, 2, ... by first sighting).
        track: the person's keypoints over the whole clip (``xy [frames, keypoints, 2]``, NaN where not seen).
        seen: ``[frames]`` True on the rows where the person was seen.
        fragments: ``(first row, last row)`` of each fragment joined into this person, in order.
    """

    id: int
    track: Track2D
    seen: np.ndarray
    fragments: tuple[tuple[int, int], ...]

    @property
    def first(self) -> int:
        return int(np.argmax(self.seen))

    @property
    def last(self) -> int:
        return int(len(self.seen) - 1 - np.argmax(self.seen[::-1]))

    @property
    def rows_seen(self) -> int:
        return int(self.seen.sum())

    def runs(self) -> list[tuple[int, int]]:
        """The runs of rows where the person was seen, ``(first, last)`` inclusive."""
        m = np.r_[False, self.seen, False].astype(np.int8)
        starts, stops = np.nonzero(np.diff(m) == 1)[0], np.nonzero(np.diff(m) == -1)[0]
        return [(int(a), int(b) - 1) for a, b in zip(starts, stops, strict=True)]

    def describe(self) -> str:
        """``person 2 (rows 10-95, seen in 80)``."""
        return f"person {self.id} (frames {self.first}-{self.last}, seen in {self.rows_seen})"


def choose_people(people: Sequence[PersonTrack], choice: PeopleChoice) -> list[PersonTrack]:
    """The people ``choice`` keeps, by identity; CaptureError naming the identities seen (with their frames) when
    an identity asked for does not exist."""
    if choice.ids is not None:
        by_id = {p.id: p for p in people}
        absent = [i for i in choice.ids if i not in by_id]
        if absent:
            seen = "; ".join(p.describe() for p in people) or "nobody"
            raise CaptureError(
                f"--people {','.join(str(i) for i in choice.ids)}: no person {', '.join(str(i) for i in absent)} in "
                f"this clip; the people seen: {seen}"
            )
        return [by_id[i] for i in sorted(choice.ids)]
    if choice.count is None:
        return list(people)
    longest = sorted(people, key=lambda p: (-p.rows_seen, p.id))[: choice.count]
    return sorted(longest, key=lambda p: p.id)
