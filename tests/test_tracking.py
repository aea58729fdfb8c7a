"""Person selection and tracking on synthetic detections: crossing people, a bigger bystander, a lost subject."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FIGURE, Det

from capture import CaptureError
from capture.tracking import PersonChoice, SubjectTracker, box_iou, keypoint_box, parse_person, scale_box

TEMPLATE = FIGURE


def person(who: str, cx: float, cy: float, height: float, arms: float = 0.0) -> Det:
    xy = TEMPLATE * height + [cx, cy]
    xy[9:11, 1] -= arms * height  # raise the wrists: a different pose
    box = scale_box(keypoint_box(xy, np.ones(17)), 1.1)
    return Det(box=box, score=0.9, xy=xy, kp_score=np.full(17, 0.9), who=who)


def run(tracker: SubjectTracker, frames: list[list[Det]]) -> list[str | None]:
    out = []
    for people in frames:
        found = tracker.update(people)
        out.append(None if found is None else found.who)
    return out


def test_parse_person():
    assert parse_person(None) == PersonChoice()
    assert parse_person("2").index == 2
    choice = parse_person("10, 20,110,220")
    np.testing.assert_array_equal(choice.box, [10, 20, 110, 220])
    for bad in ("-1", "a", "1,2,3", "10,10,5,20", "1,2,3,nan"):
        with pytest.raises(CaptureError, match="invalid --person"):
            parse_person(bad)


def test_box_helpers():
    a = np.array([0.0, 0, 10, 10])
    b = np.array([5.0, 0, 15, 10])
    assert box_iou(a, b) == pytest.approx(50 / 150)
    assert box_iou(a, np.array([20.0, 20, 30, 30])) == 0.0
    np.testing.assert_allclose(scale_box(a, 1.25), [-1.25, -1.25, 11.25, 11.25])
    xy = np.array([[1.0, 2], [5, 9], [100, 100]])
    np.testing.assert_allclose(keypoint_box(xy, np.array([0.9, 0.8, 0.1])), [1, 2, 5, 9])  # low score left out
    assert keypoint_box(xy, np.array([0.9, 0.1, 0.1])) is None


def test_default_choice_is_largest_most_central():
    big_corner = person("corner", 80, 300, 260)
    central = person("centre", 640, 360, 240)
    small_central = person("small", 600, 360, 100)
    tracker = SubjectTracker(image_size=(1280, 720))
    assert run(tracker, [[big_corner, small_central, central]]) == ["centre"]
    tracker = SubjectTracker(image_size=(1280, 720))
    assert run(tracker, [[small_central, person("big", 500, 360, 300)]]) == ["big"]


def test_choice_by_index_and_box():
    people = [person("right", 900, 360, 200), person("left", 200, 360, 200), person("middle", 600, 360, 200)]
    for index, who in ((0, "left"), (1, "middle"), (2, "right")):
        assert run(SubjectTracker(PersonChoice(index=index), image_size=(1280, 720)), [people]) == [who]
    with pytest.raises(CaptureError, match="only 3"):
        SubjectTracker(PersonChoice(index=3), image_size=(1280, 720)).update(people)
    box = parse_person("850,250,950,470")
    assert run(SubjectTracker(box, image_size=(1280, 720)), [people]) == ["right"]
    # A box that overlaps nobody: no subject yet, and the next frame with someone there starts the track.
    tracker = SubjectTracker(parse_person("0,0,50,50"), image_size=(1280, 720))
    assert run(tracker, [people, [person("corner", 30, 30, 40)]]) == [None, "corner"]


def test_waits_for_the_first_frame_with_people():
    tracker = SubjectTracker(image_size=(640, 480))
    assert run(tracker, [[], [], [person("a", 320, 240, 200)]]) == [None, None, "a"]
    assert tracker.started and tracker.seen_anyone


def test_two_people_crossing():
    """The subject walks right, another person walks left a little behind (higher in the image, smaller, arms
    up); the bystander is listed first every frame. Identity must survive the crossing."""
    frames = []
    for t in range(41):
        subject = person("subject", 200 + 20 * t, 400, 240)
        other = person("other", 1000 - 20 * t, 380, 225, arms=0.2)
        frames.append([other, subject])
    tracker = SubjectTracker(PersonChoice(index=0), image_size=(1280, 720))  # the one on the left at the start
    assert run(tracker, frames) == ["subject"] * 41


def test_bigger_bystander_never_takes_over():
    """A person twice the subject's size walks in from the right and in front of the subject, hiding it for a few
    frames; the subject stays put. The bystander is never chosen, those frames are empty, and the subject is
    found again after."""
    frames = []
    hidden = set(range(14, 19))
    for t in range(30):
        people = [person("bystander", 1300 - 40 * t, 360, 480)] if t >= 4 else []  # at x=640 at t=16.5
        if t not in hidden:
            people.append(person("subject", 640 + 2 * t, 400, 240))
        frames.append(people)
    tracker = SubjectTracker(image_size=(1280, 720))
    got = run(tracker, frames)
    assert got == [None if t in hidden else "subject" for t in range(30)]


def test_same_size_bystander_far_away_while_lost():
    frames = [[person("subject", 300, 400, 200)] for _ in range(5)]
    frames += [[person("bystander", 1000, 400, 200)] for _ in range(3)]  # the subject left; someone else is far
    frames += [[person("bystander", 1000, 400, 200), person("subject", 320, 400, 200)]]
    tracker = SubjectTracker(image_size=(1280, 720))
    assert run(tracker, frames) == ["subject"] * 5 + [None] * 3 + ["subject"]


def test_missing_then_found_again_and_hint_boxes():
    tracker = SubjectTracker(image_size=(1280, 720))
    assert tracker.hint_box() is None  # nothing chosen yet: the model looks at the whole frame
    first = person("subject", 600, 400, 240)
    assert tracker.update([first]) is first
    hint = tracker.hint_box()
    kp = keypoint_box(first.xy, first.kp_score)
    np.testing.assert_allclose(hint, scale_box(kp, 1.25))
    assert np.all(hint[:2] <= first.xy.min(axis=0)) and np.all(hint[2:] >= first.xy.max(axis=0))
    wider = tracker.hint_box(frames_ahead=4)
    assert wider[2] - wider[0] == pytest.approx((kp[2] - kp[0]) * 1.4)
    for _ in range(4):
        assert tracker.update([]) is None
        assert tracker.hint_box() is None  # lost: re-detection over the whole frame
    back = person("subject", 640, 400, 240)
    assert tracker.update([back]) is back
    assert tracker.lost == 0 and tracker.hint_box() is not None


def test_box_style_changes_and_occluded_legs_keep_the_subject():
    """Frames 0-4: tight detector boxes; 5-9: the model returns a 1.6x hint-style box; 10-14: the legs are not
    seen (scores 0, the keypoint box halves). A same-size bystander stands far enough away the whole time."""
    frames = []
    for t in range(15):
        subject = person("subject", 500 + 3 * t, 400, 240)
        if 5 <= t < 10:
            subject = Det(scale_box(subject.box, 1.6), subject.score, subject.xy, subject.kp_score, "subject")
        elif t >= 10:
            kp = subject.kp_score.copy()
            kp[11:] = 0.0
            subject = Det(subject.box, subject.score, subject.xy, kp, "subject")
        frames.append([person("bystander", 900, 400, 240), subject])
    tracker = SubjectTracker(PersonChoice(index=0), image_size=(1280, 720))
    assert run(tracker, frames) == ["subject"] * 15
