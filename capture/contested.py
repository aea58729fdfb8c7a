"""Keypoints a person was given only briefly where somebody else stands: dropped (offline, after tracking).

Where two people overlap, a detector (or the tracker's claims, `capture.people_tracker`) can give one of them a keypoint
of the other: most often a keypoint of theirs that is hidden at that moment, taken from the other body for a few frames.
Such a keypoint is rarely seen for long: a run of at most `FLICKER_ROWS` rows of that keypoint on that person, between
rows where the person does not show it (a run at the clip's start or end is not known to be short). So a keypoint of a
person is dropped (``xy`` and ``score`` NaN) when both hold: its run on that person is at most `FLICKER_ROWS` rows long,
and on that row it lies inside another person's keypoint box (of their confident keypoints,
`capture.tracking.keypoint_box`) grown by `CONTEST_MARGIN` times that box's size (``sqrt(area)``). A keypoint that
flickers where nobody else is, and one that stays, are kept.

Measured on the synthetic crossings of `benchmarks/accuracy/people.py` (two walkers; a walker passing a person
doing jumping jacks; before this step, against the truth's markers): of 30 keypoints given to the wrong person, 23
were such, against 53 of the 6,337 right ones; one wrong keypoint, confident, was enough to throw a fitted frame off
by a metre.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .people import PersonTrack
from .tracking import KP_MIN_SCORE, box_size, keypoint_box

FLICKER_ROWS = 4
"""A keypoint seen on a person for at most this many rows in a row is a flicker."""
CONTEST_MARGIN = 0.25
"""Another person's keypoint box is grown by this many times its size (``sqrt(area)``) for "where they stand"."""


def run_lengths(present: np.ndarray) -> np.ndarray:
    """``[rows, keypoints]``: the length of the run of rows each present keypoint is part of (0 where absent; a run
    that reaches the first or the last row counts as long, ``rows``: how long it is is not known)."""
    rows = present.shape[0]
    out = np.zeros(present.shape, dtype=np.int64)
    for k in range(present.shape[1]):
        padded = np.r_[False, present[:, k], False].astype(np.int8)
        starts, stops = np.nonzero(np.diff(padded) == 1)[0], np.nonzero(np.diff(padded) == -1)[0]
        for a, b in zip(starts, stops, strict=True):
            out[a:b, k] = rows if a == 0 or b == rows else b - a
    return out


def _grown_boxes(person: PersonTrack) -> np.ndarray:
    """``[rows, 4]`` the person's keypoint box on each row grown by `CONTEST_MARGIN` sizes (NaN where not seen)."""
    track = person.track
    out = np.full((track.num_frames, 4), np.nan)
    for row in np.nonzero(person.seen)[0]:
        box = keypoint_box(track.xy[row], np.nan_to_num(track.score[row]))
        if box is not None:
            out[row] = box + np.array([-1.0, -1.0, 1.0, 1.0]) * CONTEST_MARGIN * box_size(box)
    return out


def contested_flickers(people: Sequence[PersonTrack]) -> list[np.ndarray]:
    """Per person, ``[rows, keypoints]`` True where a keypoint is a flicker inside another person's grown box (see
    the module); the people's tracks must have the same rows."""
    boxes = [_grown_boxes(p) for p in people]
    masks = []
    for i, person in enumerate(people):
        xy = person.track.xy
        present = np.all(np.isfinite(xy), axis=-1)
        flicker = present & (run_lengths(present) <= FLICKER_ROWS)
        inside = np.zeros_like(flicker)
        for j, box in enumerate(boxes):
            if j == i:
                continue
            with np.errstate(invalid="ignore"):
                inside |= np.all((xy >= box[:, None, :2]) & (xy <= box[:, None, 2:]), axis=-1)
        masks.append(flicker & inside)
    return masks


def drop_contested(people: Sequence[PersonTrack]) -> tuple[list[PersonTrack], int]:
    """``people`` without their contested flickers (`contested_flickers`), and how many keypoints were dropped. A
    row left with no confident keypoint of a person is no longer one where they were seen (a person left with no
    such row keeps their rows: they are not dropped here)."""
    out, dropped = [], 0
    for person, mask in zip(people, contested_flickers(people), strict=True):
        if not mask.any():
            out.append(person)
            continue
        dropped += int(mask.sum())
        track = person.track
        xy = np.where(mask[..., None], np.nan, track.xy)
        score = np.where(mask, np.nan, track.score)
        seen = person.seen & np.any(np.nan_to_num(score) >= KP_MIN_SCORE, axis=1)
        seen = seen if seen.any() else person.seen
        track = dataclasses.replace(track, xy=xy, score=score)
        out.append(dataclasses.replace(person, track=track, seen=seen))
    return out, dropped
