"""Following everyone through a clip from boxes and keypoints alone (pure numpy; no appearance model): the fragments of
each person online, then people offline. Used by `capture.detect_people`.

Conventions as in `capture.tracking`: keypoints ``[keypoints, 2]`` pixels with scores ``[keypoints]``; a keypoint
counts when its score is at least `capture.tracking.KP_MIN_SCORE`. Rows are the track's frames. A person's *size* is
``sqrt(area)`` of the box of every keypoint it was last seen with (median over `END_ROWS` sightings), so that a
partial view does not make it smaller.

1. **Fragments, online** (`PeopleTracker.update`, once per row). Detections with fewer than `MIN_KEYPOINTS`
   confident keypoints are ignored, and of two whose keypoint boxes overlap by more than `DUPLICATE_IOU` the weaker
   (one person found twice). Each open fragment expects every keypoint it has seen where it was last seen, moved on
   by the body's velocity (the median displacement per row of the keypoints seen in consecutive sightings,
   smoothed). Fragments then *claim keypoints*, not whole detections: a detected keypoint within ``KP_GATE +
   KP_GATE_PER_ROW * (rows since that keypoint was seen - 1)`` sizes (at most `KP_GATE_MAX`) of where a fragment
   expects it may be that fragment's, and each goes to the claim nearest in units of the gate, one keypoint of each
   kind per fragment. A fragment's *main* detection is the one with most keypoints in its gates; it claims from
   another detection only if that one is not the main detection of a fragment seen at least as often (so a person's
   own detection is not raided where two people's keypoints lie close, a detection mixing both is shared, and a
   young fragment of stray keypoints does not keep a person from their own). A keypoint the fragment has not seen
   within `MEMORY_ROWS` rows of its last sighting (or never: a limb turning into view) is theirs only when it comes
   in a detection that gave them two keypoints or more and lies within their expected box grown by
   `NEW_KEYPOINT_MARGIN` sizes. Fragments claim in turn by how lately they were seen (those seen on the last row
   first), so a person hidden for a while never takes the keypoints of one in view. A fragment takes what it claimed
   when that is at least `MIN_KEYPOINTS` keypoints that are consistent with it as a whole: their spread (median over
   pairs of keypoints) within ``subset_ratio`` of the same keypoints' expected spread (a person nearer or farther
   away is bigger or smaller; without enough pairs: the box within ``size_ratio``), and their median displacement
   within ``max_shift + shift_per_lost_frame * rows missing`` sizes. The keypoints of a detection that no fragment
   took, at least `MIN_KEYPOINTS` of them, start a new fragment. A fragment not seen for more than ``max_lost`` rows
   is closed.

   So a detection that mixes two people's keypoints (two bodies overlapping, a top-down crop holding both) is split
   between them, and one person's keypoints that a detector gave as two pieces come together. *At a crossing* both
   fragments stay open; each keeps the keypoints near its own expected ones; the person behind, hidden, claims
   nothing, so its fragment waits (its expectation moving on at its last velocity, its gates growing) and claims
   again when the person shows, within ``max_lost`` rows.

2. **People, offline** (`PeopleTracker.people`). Fragments seen in fewer than `MIN_FRAGMENT_ROWS` rows are dropped
   (flickers, stray keypoints at a crossing). A fragment B continues a fragment A that ended before B began when the
   evidence is clear: (a) the spread of B's first keypoints is within `LINK_SIZE_RATIO` of that of A's last ones
   (the box sizes, without common pairs); (b) after a gap of at most ``max_lost + 1`` rows, B's first keypoints are
   within ``max_shift + shift_per_lost_frame * (gap - 1)`` sizes (median displacement) of A's last ones moved on by
   A's velocity (what the online stage would have allowed); after a longer absence, within `REENTRY_SIZES` sizes of
   where A was last seen (a person who leaves comes back where they left); (c) it is the only such pair for both: no
   other fragment, ending at the same time as A, could be B's past, and no other, starting at the same time as B,
   could be A's future. Anything less gets a new identity. Finally a person seen in fewer than ``min_rows`` rows in
   all is dropped. Identities are numbered 1, 2, ... by first sighting (then from the left).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import CaptureError
from .layouts import Layout
from .people import PersonTrack
from .track import Track2D
from .tracking import KP_MIN_SCORE, Detection, box_iou, box_size, keypoint_box

MIN_KEYPOINTS = 4  # confident keypoints a detection needs to count as a person
DUPLICATE_IOU = 0.8  # keypoint-box overlap above which two detections are one person
MIN_FRAGMENT_ROWS = 3  # fragments seen in fewer rows are dropped before linking
END_ROWS = 5  # rows at each end of a fragment whose median size is compared when linking
LINK_SIZE_RATIO = 1.3  # linked fragments' sizes within this factor
REENTRY_SIZES = 2.0  # a person seen again within this many sizes of where it was last seen may be linked
MEMORY_ROWS = 5  # keypoints seen at most this many rows ago give the body's velocity
PAIR_MIN = 0.15  # pairs of keypoints closer than this many sizes do not measure a change of size
KP_GATE = 0.12  # a keypoint farther than this many sizes from where it is expected is somebody else's...
KP_GATE_PER_ROW = 0.08  # ... plus this much for each further row since it was last seen
KP_GATE_MAX = 1.0  # ... up to this many sizes
NEW_KEYPOINT_MARGIN = 0.25  # a keypoint not seen on a person lately is theirs within their box grown by this many sizes


@dataclass(eq=False)
class _Fragment:
    """One run of sightings of one person (internal, mutable while the clip is read).

    Besides the sightings, it remembers each keypoint's last position and the row it was seen on (a keypoint that
    flickers out for a row is still compared), and the body's velocity: the median displacement per row of the
    keypoints seen in consecutive sightings, smoothed."""

    num_keypoints: int
    rows: list[int] = field(default_factory=list)
    xy: list[np.ndarray] = field(default_factory=list)
    score: list[np.ndarray] = field(default_factory=list)
    sizes: list[float] = field(default_factory=list)
    kbox: np.ndarray = field(default_factory=lambda: np.zeros(4))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # body velocity, pixels per row [2]
    closed: bool = False  # missing for more than max_lost rows: no longer matched

    def __post_init__(self) -> None:
        self.kp_xy = np.full((self.num_keypoints, 2), np.nan)  # last position of each keypoint
        self.kp_row = np.full(self.num_keypoints, -(10**9))  # the row it was seen on

    def size(self, first: bool = False) -> float:
        """The person's size at the end (or the start): the median over `END_ROWS` sightings of the box of every
        keypoint remembered then (a partial view does not make the person smaller)."""
        return float(np.median(self.sizes[:END_ROWS] if first else self.sizes[-END_ROWS:]))

    def predicted(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints ``[keypoints, 2]`` expected on ``row`` (the last position of each, moved on by the body's
        velocity; NaN for those never seen) and the keypoint box ``[4]`` expected."""
        age = row - self.kp_row
        return self.kp_xy + self.velocity * age[:, None], self.kbox + np.tile(self.velocity * (row - self.rows[-1]), 2)

    def start_xy(self) -> np.ndarray:
        """Each keypoint where it was first seen in the first `END_ROWS` sightings ``[keypoints, 2]`` (NaN: not)."""
        out = np.full((self.num_keypoints, 2), np.nan)
        for xy, score in zip(self.xy[:END_ROWS], self.score[:END_ROWS], strict=True):
            new = _confident(xy, score) & np.isnan(out[:, 0])
            out[new] = xy[new]
        return out

    def accept(self, row: int, xy: np.ndarray, score: np.ndarray) -> None:
        """A sighting on ``row``: keypoints ``[keypoints, 2]`` and scores (NaN where not the person's)."""
        ok = _confident(xy, score)
        kbox = keypoint_box(xy, score)
        if self.rows:
            age = row - self.kp_row
            both = ok & (age <= MEMORY_ROWS)  # the velocity from keypoints seen lately
            if both.any():
                v = np.median((xy[both] - self.kp_xy[both]) / age[both, None], axis=0)
                self.velocity = v if len(self.rows) == 1 else 0.5 * self.velocity + 0.5 * v
        self.kp_xy[ok] = xy[ok]
        self.kp_row[ok] = row
        self.rows.append(row)
        self.xy.append(xy)
        self.score.append(score)
        remembered = keypoint_box(self.kp_xy, np.where(np.isfinite(self.kp_xy[:, 0]), 1.0, 0.0))
        self.sizes.append(max(box_size(kbox if remembered is None else remembered), 1.0))
        self.kbox = kbox

    def centre_at_end(self) -> np.ndarray:
        return (self.kbox[:2] + self.kbox[2:]) / 2

    def first_centre(self) -> np.ndarray:
        box = keypoint_box(self.xy[0], self.score[0])
        return (box[:2] + box[2:]) / 2 if box is not None else self.centre_at_end()


def _confident(xy: np.ndarray, score: np.ndarray) -> np.ndarray:
    return np.isfinite(score) & (score >= KP_MIN_SCORE) & np.all(np.isfinite(xy), axis=-1)


def compare_keypoints(ref: np.ndarray, xy: np.ndarray, size: float) -> tuple[float | None, float | None]:
    """How the keypoints present in both ``ref`` and ``xy`` (``[keypoints, 2]``, NaN where absent) differ:
    ``(spread ratio, displacement)``. The ratio is the median over pairs of keypoints (at least `PAIR_MIN`
    ``size`` apart in ``ref``) of their distance in ``xy`` over that in ``ref``; the displacement the median
    distance between the two positions of a keypoint, in ``size`` units; so that a misplaced keypoint or a
    partial view changes neither. None where too few keypoints are common."""
    common = np.nonzero(np.all(np.isfinite(ref), axis=-1) & np.all(np.isfinite(xy), axis=-1))[0]
    if common.size == 0:
        return None, None
    dist = float(np.median(np.linalg.norm(xy[common] - ref[common], axis=-1))) / size
    a, b = np.triu_indices(common.size, 1)
    span_ref = np.linalg.norm(ref[common[a]] - ref[common[b]], axis=-1)
    far = span_ref >= PAIR_MIN * size
    if not far.any():
        return None, dist
    span = np.linalg.norm(xy[common[a]] - xy[common[b]], axis=-1)
    return float(np.median(span[far] / span_ref[far])), dist


def _usable(people: Sequence[Detection]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """``(xy, score, keypoint box, person score)`` of the detections that count, duplicates removed."""
    found = []
    for p in people:
        xy = np.asarray(p.xy, dtype=np.float64)
        score = np.asarray(p.kp_score, dtype=np.float64)
        if _confident(xy, score).sum() < MIN_KEYPOINTS:
            continue
        kbox = keypoint_box(xy, score)
        found.append((xy, score, kbox, float(np.nanmean(np.where(_confident(xy, score), score, np.nan)))))
    found.sort(key=lambda d: -d[3] * _confident(d[0], d[1]).sum())
    kept: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
    for d in found:
        if all(box_iou(d[2], k[2]) <= DUPLICATE_IOU for k in kept):
            kept.append(d)
    return kept


def _allowed(g: int, j: int, main: list[int], near: np.ndarray) -> bool:
    """Whether fragment ``g`` may claim keypoints of detection ``j``: its main one (``main`` per fragment), or one
    that is not the main one of another fragment with at least as many of its keypoints in its gates (``near``
    ``[fragments, detections]``)."""
    return main[g] == j or not any(m == j and near[h, j] >= near[g, j] for h, m in enumerate(main) if h != g)


class PeopleTracker:
    """Follows everyone through a clip; call `update` once per row, in order, then `people` (see the module).

    Args:
        layout: the keypoint layout of the detections.
        fps, width, height: of the track rows (for the `Track2D` of each person).
        size_ratio, max_shift, shift_per_lost_frame: the gates (see the module).
        subset_ratio: the size gate when enough keypoints are seen on both sides (their spread's ratio).
        max_lost: rows a fragment waits for its person before it is closed (default: half a second).
        min_rows: a person seen in fewer rows is dropped (default: a quarter of a second, at least 3).
    """

    def __init__(
        self,
        layout: Layout,
        *,
        fps: float,
        width: int,
        height: int,
        size_ratio: float = 1.5,
        subset_ratio: float = 1.25,
        max_shift: float = 0.5,
        shift_per_lost_frame: float = 0.25,
        max_lost: int | None = None,
        min_rows: int | None = None,
    ) -> None:
        self.layout = layout
        self.fps, self.width, self.height = float(fps), int(width), int(height)
        self.size_ratio = float(size_ratio)
        self.subset_ratio = float(subset_ratio)
        self.max_shift = float(max_shift)
        self.shift_per_lost_frame = float(shift_per_lost_frame)
        self.max_lost = max(1, round(0.5 * fps)) if max_lost is None else int(max_lost)
        self.min_rows = max(MIN_FRAGMENT_ROWS, round(0.25 * fps)) if min_rows is None else int(min_rows)
        self.rows = 0  # rows seen so far
        self.seen_anyone = False
        self.fragments: list[_Fragment] = []
        self.dropped = 0  # fragments dropped by the last `people` call (too short, or a person seen too briefly)

    def _allowed(self, lost: int) -> float:
        """Largest centre shift from the prediction, in sizes, ``lost`` rows after the next expected one."""
        return self.max_shift + self.shift_per_lost_frame * lost

    def _gates(self, frag: _Fragment, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Where ``frag``'s keypoints are expected on ``row`` ``[keypoints, 2]`` and how far from there (pixels,
        ``[keypoints]``) one of them may be: ``KP_GATE + KP_GATE_PER_ROW * (rows since it was seen - 1)`` sizes, at
        most `KP_GATE_MAX`; NaN for a keypoint that was not seen within `MEMORY_ROWS` rows of the fragment's last
        sighting (or never): where it is now is not known well enough (see `update`)."""
        pred_xy, _ = frag.predicted(row)
        age = row - frag.kp_row
        gate = np.minimum(KP_GATE + KP_GATE_PER_ROW * np.maximum(age - 1, 0), KP_GATE_MAX) * frag.size()
        known = frag.rows[-1] - frag.kp_row <= MEMORY_ROWS
        return np.where(known[:, None], pred_xy, np.nan), np.where(known, gate, np.nan)

    def _consistent(self, frag: _Fragment, row: int, xy: np.ndarray) -> bool:
        """Whether keypoints ``xy`` ``[keypoints, 2]`` (NaN where absent) can be ``frag``'s person on ``row``: the
        spread of those seen before within ``subset_ratio`` of theirs (or the box within ``size_ratio``), their
        median displacement within the allowed shift."""
        pred_xy, pred_kbox = frag.predicted(row)
        size = frag.size()
        ratio, dist = compare_keypoints(pred_xy, xy, size)
        limit = self.subset_ratio
        if ratio is None or dist is None:
            kbox = keypoint_box(xy, np.where(np.isfinite(xy[:, 0]), 1.0, 0.0))
            if kbox is None:
                return False
            ratio, limit = max(box_size(kbox), 1.0) / max(box_size(pred_kbox), 1.0), self.size_ratio
            dist = float(np.linalg.norm((kbox[:2] + kbox[2:]) / 2 - (pred_kbox[:2] + pred_kbox[2:]) / 2)) / size
        return 1 / limit <= ratio <= limit and dist <= self._allowed(row - frag.rows[-1] - 1)

    def update(self, row: int, people: Sequence[Detection]) -> None:
        """This row's detections (rows in increasing order; rows skipped count as rows without anybody)."""
        if row < self.rows:
            raise CaptureError(f"tracker rows must increase: row {row} after row {self.rows - 1}")
        self.rows = row + 1
        found = [(xy, score) for xy, score, _, _ in _usable(people)]
        if people:
            self.seen_anyone = True
        k = self.layout.num_keypoints
        free = np.array([_confident(xy, score) for xy, score in found], dtype=bool).reshape(len(found), k)
        for frag in self.fragments:  # missing for more than max_lost rows (rows not given count as empty)
            frag.closed = frag.closed or row - frag.rows[-1] - 1 > self.max_lost
        for age in sorted({row - f.rows[-1] for f in self.fragments if not f.closed}):
            # those seen most lately claim first: a person hidden for a while never takes a visible one's keypoints
            group = [f for f in self.fragments if not f.closed and row - f.rows[-1] == age]
            claims = []
            near = np.zeros((len(group), len(found)), dtype=int)  # keypoints of each detection in each one's gates
            for g, frag in enumerate(group):
                pred, gate = self._gates(frag, row)
                for j, (xy, _) in enumerate(found):
                    with np.errstate(invalid="ignore"):
                        d = np.linalg.norm(xy - pred, axis=-1)
                    inside = np.nonzero(free[j] & (d <= gate))[0]
                    near[g, j] = inside.size
                    claims += [(d[kp] / gate[kp], g, j, int(kp)) for kp in inside]
            # each person's main detection: the one holding most of their keypoints; a keypoint of another
            # detection is theirs only if that detection is nobody else's main one (a person's own detection is
            # not raided where two people's keypoints lie close; a detection mixing both is shared)
            main = [int(np.argmax(near[g])) if len(found) and near[g].max() > 0 else -1 for g in range(len(group))]
            claims = [c for c in claims if _allowed(c[1], c[2], main, near)]
            owned: dict[int, dict[int, int]] = {}  # group index -> keypoint -> detection
            taken = np.zeros_like(free)
            for _, g, j, kp in sorted(claims):  # each keypoint to the nearest claim, one per keypoint and person
                if not taken[j, kp] and kp not in owned.setdefault(g, {}):
                    owned[g][kp] = j
                    taken[j, kp] = True
            for g, frag in enumerate(group):  # keypoints not seen on this person lately: with the detection's others
                pred, _ = self._gates(frag, row)
                _, box = frag.predicted(row)
                box = box + np.array([-1, -1, 1, 1]) * NEW_KEYPOINT_MARGIN * frag.size()
                sources = list(owned.setdefault(g, {}).values())
                for j in sorted({j for j in sources if sources.count(j) >= 2}):
                    xy = found[j][0]
                    inside = np.all((xy >= box[:2]) & (xy <= box[2:]), axis=-1)
                    new = free[j] & ~taken[j] & np.isnan(pred[:, 0]) & inside
                    for kp in np.nonzero(new)[0]:
                        if kp not in owned[g]:
                            owned[g][int(kp)] = j
                            taken[j, kp] = True
            for g, frag in enumerate(group):
                mine = owned.get(g, {})
                xy, score = np.full((k, 2), np.nan), np.full(k, np.nan)
                for kp, j in mine.items():
                    xy[kp], score[kp] = found[j][0][kp], found[j][1][kp]
                if len(mine) >= MIN_KEYPOINTS and self._consistent(frag, row, xy):
                    frag.accept(row, xy, score)
                    for kp, j in mine.items():
                        free[j, kp] = False
        for j, (xy, score) in enumerate(found):  # what no one claimed: somebody new
            if free[j].sum() >= MIN_KEYPOINTS:
                frag = _Fragment(k)
                frag.accept(row, np.where(free[j][:, None], xy, np.nan), np.where(free[j], score, np.nan))
                self.fragments.append(frag)

    # --- offline: fragments -> people -----------------------------------------------------------------------
    def _continues(self, a: _Fragment, b: _Fragment) -> bool:
        """Whether ``b`` (starting after ``a`` ended) may be ``a``'s person: gates (a) and (b) of the module."""
        gap = b.rows[0] - a.rows[-1]
        if gap < 1:
            return False
        size = a.size()
        start = b.start_xy()
        ratio, _ = compare_keypoints(a.kp_xy, start, size)
        if ratio is None:
            ratio = b.size(first=True) / size
        if not 1 / LINK_SIZE_RATIO <= ratio <= LINK_SIZE_RATIO:
            return False
        if gap <= self.max_lost + 1:  # a short gap: as the online tracker would have allowed
            _, dist = compare_keypoints(a.kp_xy + a.velocity * gap, start, size)
            return dist is not None and dist <= self._allowed(gap - 1)
        _, at_exit = compare_keypoints(a.kp_xy, start, size)  # a long absence: back where they were last seen
        return at_exit is not None and at_exit <= REENTRY_SIZES

    def _links(self, frags: list[_Fragment]) -> dict[int, int]:
        """Fragment index -> the index of the fragment that continues it (gate (c): unique both ways)."""
        n = len(frags)
        ok = np.zeros((n, n), dtype=bool)
        for i in range(n):
            for j in range(n):
                ok[i, j] = i != j and self._continues(frags[i], frags[j])
        links = {}
        for i in range(n):
            nexts = np.nonzero(ok[i])[0]
            if nexts.size == 0:
                continue
            first_end = min(frags[j].rows[-1] for j in nexts)
            rivals = [j for j in nexts if frags[j].rows[0] <= first_end]  # alternatives at the same time
            if len(rivals) != 1:
                continue
            j = rivals[0]
            befores = np.nonzero(ok[:, j])[0]
            last_start = max(frags[k].rows[0] for k in befores)
            if [k for k in befores if frags[k].rows[-1] >= last_start] == [i]:
                links[i] = j
        return links

    def people(self) -> list[PersonTrack]:
        """Everyone seen, after linking and dropping (see the module), identities 1, 2, ... by first sighting."""
        frags = [f for f in self.fragments if len(f.rows) >= MIN_FRAGMENT_ROWS]
        links = self._links(frags)
        heads = sorted(set(range(len(frags))) - set(links.values()))
        chains = []
        for h in heads:
            chain = [h]
            while chain[-1] in links:
                chain.append(links[chain[-1]])
            chains.append([frags[i] for i in chain])
        kept = [c for c in chains if sum(len(f.rows) for f in c) >= self.min_rows]
        self.dropped = len(self.fragments) - sum(len(c) for c in kept)
        chains = kept
        chains.sort(key=lambda c: (c[0].rows[0], float(c[0].first_centre()[0])))
        k = self.layout.num_keypoints
        out = []
        for n, chain in enumerate(chains, start=1):
            xy = np.full((self.rows, k, 2), np.nan)
            score = np.full((self.rows, k), np.nan)
            seen = np.zeros(self.rows, dtype=bool)
            for frag in chain:
                xy[frag.rows] = np.stack(frag.xy)
                score[frag.rows] = np.clip(np.stack(frag.score), 0.0, 1.0)
                seen[frag.rows] = True
            track = Track2D(self.layout, xy, score, self.fps, self.width, self.height)
            out.append(PersonTrack(n, track, seen, tuple((f.rows[0], f.rows[-1]) for f in chain)))
        return out
