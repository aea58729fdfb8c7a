"""Following several people (`capture.people_tracker`) on synthetic detections with known identities: a crossing
with one person hidden, a detection mixing both people, leaving and coming back, an ambiguous return, flickers;
and choosing people (`capture.people`)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FIGURE, Det

from capture import COCO17, CaptureError, Track2D
from capture.contested import FLICKER_ROWS, drop_contested, run_lengths
from capture.people import PeopleChoice, PersonTrack, choose_people, parse_people
from capture.people_tracker import PeopleTracker
from capture.tracking import keypoint_box

TEMPLATE = FIGURE


def det(xy: np.ndarray, keep: np.ndarray | None = None) -> Det:
    score = np.full(17, 0.9) if keep is None else np.where(keep, 0.9, 0.0)
    xy = np.where(score[:, None] > 0, xy, np.nan)
    return Det(keypoint_box(xy, score), 0.9, xy, score)


def body(cx: float, cy: float, height: float, t: int = 0) -> np.ndarray:
    """A walking figure: arms and legs swinging a little with ``t``."""
    xy = TEMPLATE * height + [cx, cy]
    swing = 0.05 * height * np.sin(0.4 * t)
    xy[[9, 15], 0] += swing
    xy[[10, 16], 0] -= swing
    return xy


def run(frames: list[list[Det]], fps: float = 30.0, **kw) -> list:
    tracker = PeopleTracker(COCO17, fps=fps, width=1280, height=720, **kw)
    for row, people in enumerate(frames):
        tracker.update(row, people)
    return tracker.people()


def owner(person, truths: list[np.ndarray]) -> list[int | None]:
    """Per row, which truth figure the person's keypoints are (within 1 px), or None where not seen."""
    out = []
    for row in range(person.track.num_frames):
        xy = person.track.xy[row]
        if not np.isfinite(xy).any():
            out.append(None)
            continue
        d = [np.nanmedian(np.linalg.norm(xy - t[row], axis=-1)) for t in truths]
        out.append(int(np.argmin(d)) if min(d) < 1.0 else -1)
    return out


def crossing(frames: int = 60, hidden: tuple[int, int] = (26, 34)) -> tuple[list[list[Det]], list[np.ndarray]]:
    """A near person (tall, lower) walking right, a far one (smaller) walking left behind; the far one is hidden on
    rows ``hidden`` and the rows before and after it the two overlap. Detections come in a shuffled order."""
    rng = np.random.default_rng(3)
    near = np.stack([body(300 + 12 * t, 420, 300, t) for t in range(frames)])
    far = np.stack([body(1000 - 12 * t, 380, 220, t + 5) for t in range(frames)])
    out = []
    for t in range(frames):
        people = [det(near[t])]
        if not hidden[0] <= t < hidden[1]:
            people.append(det(far[t]))
        out.append([people[i] for i in rng.permutation(len(people))])
    return out, [near, far]


def test_a_crossing_keeps_both_identities_and_the_hidden_frames_are_unseen():
    frames, truths = crossing()
    people = run(frames)
    assert [p.id for p in people] == [1, 2]
    who = {p.id: owner(p, truths) for p in people}
    near_id = next(i for i, w in who.items() if w[0] == 0)
    far_id = 3 - near_id
    assert who[near_id] == [0] * 60  # the near person throughout, never the other
    assert [w for w in who[far_id] if w is not None] == [1] * 52
    assert [t for t, w in enumerate(who[far_id]) if w is None] == list(range(26, 34))
    far = next(p for p in people if p.id == far_id)
    assert far.runs() == [(0, 25), (34, 59)] and far.fragments == ((0, 59),)  # waited, not a new fragment


def test_a_detection_mixing_both_people_is_split_between_them():
    frames, truths = crossing(hidden=(0, 0))
    for t in (28, 29, 30):  # the detector gives one "person": the near one's upper body and the far one's legs
        mixed = np.where(np.arange(17)[:, None] < 11, truths[0][t], truths[1][t])
        frames[t] = [det(mixed), det(truths[0][t], keep=np.arange(17) >= 11)]
    people = run(frames)
    assert len(people) == 2
    for p in people:
        w = owner(p, truths)
        mine = w[0]
        for t in (28, 29, 30):  # every keypoint it took is its own person's
            xy = p.track.xy[t]
            ok = np.isfinite(xy[:, 0])
            assert ok.sum() >= 4
            np.testing.assert_allclose(xy[ok], truths[mine][t][ok], atol=1e-9)


def test_leaving_and_coming_back_where_they_left_is_the_same_person():
    """The person walks out at the right edge (rows 0-29), is gone for 2 s, and comes back in at the same place;
    another person stays on the left all along."""
    stay = [body(200, 400, 250, t) for t in range(120)]
    frames = []
    for t in range(120):
        people = [det(stay[t])]
        if t < 30:
            people.append(det(body(900 + 10 * t, 400, 250, t)))
        elif t >= 90:
            people.append(det(body(1190 - 10 * (t - 90), 400, 250, t)))
        frames.append(people)
    people = run(frames)
    assert len(people) == 2
    back = next(p for p in people if p.first > 0 or p.runs() != [(0, 119)])
    assert back.runs() == [(0, 29), (90, 119)] and len(back.fragments) == 2


def test_an_ambiguous_return_is_a_new_identity():
    """Two people of the same size leave at the same place; one comes back: which one cannot be told."""
    frames = []
    for t in range(100):
        people = []
        if t < 30:
            people += [det(body(1000 + 8 * t, 400, 250, t)), det(body(1000 + 8 * t, 330, 250, t))]
        if t >= 80:
            people.append(det(body(1230, 360, 250, t)))
        frames.append(people)
    people = run(frames)
    assert len(people) == 3
    assert sorted((p.first, p.last) for p in people) == [(0, 29), (0, 29), (80, 99)]


def test_somebody_new_far_from_where_anyone_left_is_new():
    frames = [[det(body(200 + 5 * t, 400, 250, t))] if t < 30 else [det(body(1100, 400, 250, t))] for t in range(80)]
    people = run(frames)
    assert [(p.id, p.first, p.last) for p in people] == [(1, 0, 29), (2, 30, 79)]


def test_flickers_and_brief_people_are_dropped():
    frames = [[det(body(300, 400, 250, t))] for t in range(40)]
    frames[10].append(det(body(900, 300, 200)))  # one row
    for t in (20, 21, 22, 23):  # four rows: a fragment, but under a quarter of a second at 30 fps
        frames[t].append(det(body(1000, 300, 200, t)))
    for t in (5, 6):  # too few keypoints to be anybody
        frames[t].append(det(body(700, 300, 200), keep=np.arange(17) < 3))
    people = run(frames)
    assert [(p.id, p.rows_seen) for p in people] == [(1, 40)]


def test_nobody_and_rows_out_of_order():
    tracker = PeopleTracker(COCO17, fps=30, width=640, height=480)
    tracker.update(0, [])
    tracker.update(3, [])
    assert tracker.people() == [] and not tracker.seen_anyone
    with pytest.raises(CaptureError, match="rows must increase"):
        tracker.update(2, [])


def test_parse_people():
    assert parse_people("all") == PeopleChoice()
    assert parse_people(" 2 ") == PeopleChoice(count=2)
    assert parse_people("1").single and not parse_people("2").single and not parse_people("1,").single
    assert parse_people("3,1") == PeopleChoice(ids=(3, 1))
    assert parse_people("4,") == PeopleChoice(ids=(4,))
    for bad in ("0", "-1", "two", "1,1", ",", "1,x", ""):
        with pytest.raises(CaptureError, match="invalid --people"):
            parse_people(bad)


def test_choose_people_by_count_and_identity_and_the_error_lists_who_was_seen():
    frames, _ = crossing()
    people = run(frames)
    assert [p.id for p in choose_people(people, PeopleChoice(count=1))] == [next(p.id for p in people if p.rows_seen
                                                                                   == 60)]  # fmt: skip
    assert [p.id for p in choose_people(people, PeopleChoice(ids=(2,)))] == [2]
    assert [p.id for p in choose_people(people, PeopleChoice(count=5))] == [1, 2]
    with pytest.raises(CaptureError) as err:
        choose_people(people, PeopleChoice(ids=(1, 7)))
    message = str(err.value)
    assert "no person 7" in message
    for p in people:
        assert f"person {p.id} (frames {p.first}-{p.last}, seen in {p.rows_seen})" in message


def test_two_coming_back_where_one_left_are_both_new():
    """One person leaves; two of the same size come back at the place where it left: which one it is cannot be
    told, so neither gets its identity."""
    frames = []
    for t in range(100):
        people = [det(body(200, 400, 250, t))]
        if t < 30:
            people.append(det(body(1000 + 8 * t, 400, 250, t)))
        if t >= 80:
            people += [det(body(1232, 400, 250, t)), det(body(1232, 330, 250, t))]
        frames.append(people)
    people = run(frames)
    assert sorted((p.first, p.last, len(p.fragments)) for p in people) == [(0, 29, 1), (0, 99, 1), (80, 99, 1),
                                                                             (80, 99, 1)]  # fmt: skip


def test_coming_back_after_a_long_absence_elsewhere_is_somebody_new():
    """Gone for a second and a half (longer than a fragment waits): back three sizes from where it left is not
    clear evidence; back at the same place is."""
    for back_at, same in ((1000.0 + 8 * 29 - 750, False), (1000.0 + 8 * 29, True)):
        frames = [[det(body(1000 + 8 * t, 400, 250, t))] if t < 30 else [] for t in range(75)]
        frames += [[det(body(back_at, 400, 250, t))] for t in range(75, 100)]
        people = run(frames)
        assert len(people) == (1 if same else 2)


def test_somebody_of_another_size_back_where_one_left_is_new():
    """Back at the same place after a long absence, but a third smaller: another person."""
    for height, same in ((250.0, True), (180.0, False)):
        frames = [[det(body(1000 + 8 * t, 400, 250, t))] if t < 30 else [] for t in range(75)]
        frames += [[det(body(1000.0 + 8 * 29, 400, height, t))] for t in range(75, 100)]
        assert len(run(frames)) == (1 if same else 2)


def _person(pid: int, xy: np.ndarray) -> PersonTrack:
    score = np.where(np.all(np.isfinite(xy), axis=-1), 0.9, np.nan)
    track = Track2D(COCO17, xy, score, 30.0, 1280, 720)
    seen = np.all(np.isfinite(xy), axis=-1).any(axis=1)
    return PersonTrack(pid, track, seen, ((0, len(xy) - 1),))


def test_a_keypoint_given_briefly_where_somebody_else_stands_is_dropped():
    rows = 12
    near = np.stack([body(700, 400, 300, t) for t in range(rows)])  # person 2, whole
    far = np.stack([body(450, 380, 200, t) for t in range(rows)])  # person 1, left wrist and ankle hidden
    lw, rw, la = COCO17.index("left_wrist"), COCO17.index("right_wrist"), COCO17.index("left_ankle")
    far[:, [lw, la]] = np.nan
    far[5:7, lw] = near[5:7, COCO17.index("right_wrist")]  # 2 rows: the near person's wrist, taken
    far[8:10, rw] = [300.0, 250.0]  # 2 rows, far from anybody else: a flicker of their own
    far[1 : 2 + FLICKER_ROWS, la] = near[1 : 2 + FLICKER_ROWS, la]  # one row longer than a flicker: kept
    people, dropped = drop_contested([_person(1, far), _person(2, near)])
    assert dropped == 2
    xy = people[0].track.xy
    assert np.isnan(xy[5:7, lw]).all() and np.isnan(people[0].track.score[5:7, lw]).all()
    np.testing.assert_array_equal(xy[8:10, rw], far[8:10, rw])
    np.testing.assert_array_equal(xy[:, la], far[:, la])
    np.testing.assert_array_equal(people[1].track.xy, near)  # the near person's own flicker-free track
    assert people[0].seen.all() and people[0].id == 1


def test_run_lengths_count_each_run_of_rows():
    present = np.array([[0, 0, 1], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]], dtype=bool)
    runs = [[0, 0, 6], [2, 0, 0], [2, 3, 0], [0, 3, 0], [1, 3, 0], [0, 0, 6]]  # 6: at the start or the end
    np.testing.assert_array_equal(run_lengths(present), runs)
