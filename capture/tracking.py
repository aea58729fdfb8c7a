"""Person selection and tracking: one subject per output, followed from frame to frame (pure numpy).

Conventions: boxes are ``[4]`` ``x1, y1, x2, y2`` in pixels of the original frame; keypoints ``[keypoints, 2]``
pixels with scores ``[keypoints]`` in [0, 1] (any object with ``box``, ``score``, ``xy``, ``kp_score``, such as
`capture.models.Person`, is a detection). The subject's *size* is ``sqrt(box area)`` in pixels.

Selection (first frame with detections): ``PersonChoice.index`` picks the N-th person counted from the left
(by box centre x); ``PersonChoice.box`` picks the person whose box overlaps it most; by default the person with the
largest ``size * (1 - 0.5 * distance of the box centre from the image centre / half diagonal)``: the largest, most
central one.

Tracking: each frame, every detection is compared with where the subject is expected (its last keypoints moved by
their recent velocity). A detection can only be the subject if it is consistent with the subject's last position
and size: its size within a factor ``size_ratio`` of the last size, and its centre within ``max_shift`` subject
sizes of the predicted centre (the allowed shift grows with each frame the subject has been lost). Each gate is
checked on the detection box and on the box of the confident keypoints, and passing with either is enough: models
box people differently (a top-down model given a hint box returns that box) and occlusion shrinks the keypoint
box. Among those, the lowest cost ``(1 - IoU of keypoint boxes) + mean keypoint distance / size`` wins. A bigger
bystander fails the size gate; one far away fails the position gate; so a bystander never takes over merely by
being the biggest box. When nobody passes, the frame has no subject (all keypoints NaN) and the subject is *lost*;
the hint box for the next frame is then None (top-down models run their own person detector: re-detection). After
a long loss, a person of the subject's size anywhere near the predicted position (the allowed shift keeps growing)
is taken as the subject again: identity cannot be told from boxes and keypoints alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import CaptureError

KP_MIN_SCORE = 0.3  # keypoints below this score are not used for boxes and distances
HINT_SCALE = 1.25  # hint box = box of the last keypoints scaled by this around its centre


class Detection(Protocol):
    """What the tracker needs of a detected person (`capture.models.Person` is one)."""

    box: np.ndarray
    score: float
    xy: np.ndarray
    kp_score: np.ndarray


@dataclass(frozen=True)
class PersonChoice:
    """Which person to follow (``--person``).

    Attributes:
        index: the N-th person from the left in the first frame with detections (0 = leftmost), or None.
        box: ``[4]`` ``x1, y1, x2, y2`` pixels: the person overlapping it most, or None.
        Both None: the largest, most central person.
    """

    index: int | None = None
    box: np.ndarray | None = None

    def __str__(self) -> str:
        if self.index is not None:
            return f"person {self.index}"
        if self.box is not None:
            return "person in box " + ",".join(f"{v:g}" for v in self.box)
        return "largest central person"


def parse_person(text: str | None) -> PersonChoice:
    """``--person`` text: ``N`` (index from the left) or ``x1,y1,x2,y2`` (a box in pixels); None: the default."""
    if text is None or not str(text).strip():
        return PersonChoice()
    parts = [p.strip() for p in str(text).split(",")]
    try:
        if len(parts) == 1:
            index = int(parts[0])
            if index < 0:
                raise ValueError
            return PersonChoice(index=index)
        if len(parts) == 4:
            box = np.array([float(p) for p in parts], dtype=np.float64)
            if np.all(np.isfinite(box)) and box[2] > box[0] and box[3] > box[1]:
                return PersonChoice(box=box)
    except ValueError:
        pass
    raise CaptureError(
        f"invalid --person {text!r}; valid: an index N >= 0 (people counted from the left in the first frame) "
        "or a box x1,y1,x2,y2 in pixels with x2 > x1 and y2 > y1"
    )


def box_size(box: np.ndarray) -> float:
    """``sqrt(area)`` of a box ``[4]`` in pixels (0 for an empty box)."""
    return float(np.sqrt(max(box[2] - box[0], 0.0) * max(box[3] - box[1], 0.0)))


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boxes ``[4]``."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = box_size(a) ** 2 + box_size(b) ** 2 - inter
    return float(inter / union) if union > 0 else 0.0


def keypoint_box(xy: np.ndarray, score: np.ndarray, min_score: float = KP_MIN_SCORE) -> np.ndarray | None:
    """Tight box ``[4]`` around the confident keypoints (``xy [keypoints, 2]``, ``score [keypoints]``), or None
    when fewer than two are confident."""
    ok = np.isfinite(score) & (score >= min_score) & np.all(np.isfinite(xy), axis=-1)
    if ok.sum() < 2:
        return None
    p = xy[ok]
    return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()], dtype=np.float64)


def scale_box(box: np.ndarray, factor: float, min_size: float = 0.0) -> np.ndarray:
    """The box scaled by ``factor`` around its centre (each side at least ``min_size`` pixels)."""
    c = (box[:2] + box[2:]) / 2
    half = np.maximum((box[2:] - box[:2]) * factor, min_size) / 2
    return np.concatenate([c - half, c + half])


def _person_kbox(xy: np.ndarray, kp: np.ndarray, box: np.ndarray) -> np.ndarray:
    kbox = keypoint_box(xy, kp)
    return box if kbox is None else kbox


def _centre(box: np.ndarray) -> np.ndarray:
    return (np.asarray(box[:2], dtype=np.float64) + np.asarray(box[2:], dtype=np.float64)) / 2


class SubjectTracker:
    """Follows one person through a sequence of frames' detections; call `update` once per frame, in order.

    Args:
        choice: which person to follow.
        image_size: ``(width, height)`` in pixels (for "most central").
        size_ratio: a detection's size must be within ``[last / size_ratio, last * size_ratio]``.
        max_shift: largest centre displacement from the prediction, in subject sizes, one frame after the last
            sighting; it grows by ``shift_per_lost_frame`` for each further frame the subject is lost.
    """

    def __init__(
        self,
        choice: PersonChoice | None = None,
        *,
        image_size: tuple[int, int],
        size_ratio: float = 1.5,
        max_shift: float = 0.5,
        shift_per_lost_frame: float = 0.25,
    ) -> None:
        self.choice = choice or PersonChoice()
        self.width, self.height = int(image_size[0]), int(image_size[1])
        self.size_ratio = float(size_ratio)
        self.max_shift = float(max_shift)
        self.shift_per_lost_frame = float(shift_per_lost_frame)
        self.started = False  # a subject has been chosen
        self.seen_anyone = False  # some frame had a detection
        self.lost = 0  # frames since the subject was last found
        self._xy: np.ndarray | None = None  # last keypoints [keypoints, 2]
        self._kp: np.ndarray | None = None  # last keypoint scores [keypoints]
        self._box: np.ndarray | None = None  # last detection box [4]
        self._kbox: np.ndarray | None = None  # last keypoint box [4] (the detection box if too few keypoints)
        self._velocity: np.ndarray | None = None  # keypoint velocity in pixels per frame [keypoints, 2]

    # --- the public interface -------------------------------------------------------------------------------

    def hint_box(self, frames_ahead: int = 1) -> np.ndarray | None:
        """The box ``[4]`` to give a top-down model ``frames_ahead`` frames after the last update: the last
        keypoints' box moved by their recent mean velocity times ``frames_ahead`` and scaled by 1.25 (plus 5% per
        extra frame ahead, at most 1.6); None before the subject is chosen or while it is lost (the model must then
        look at the whole frame)."""
        if not self.started or self.lost > 0 or self._xy is None:
            return None
        box = self._kbox
        if self._velocity is not None:
            box = box + np.tile(self._mean_velocity() * frames_ahead, 2)
        factor = min(HINT_SCALE + 0.05 * max(frames_ahead - 1, 0), 1.6)
        return scale_box(box, factor, min_size=16.0)

    def _mean_velocity(self) -> np.ndarray:
        """Mean keypoint velocity ``[2]`` in pixels per frame (0 when unknown)."""
        if self._velocity is None:
            return np.zeros(2)
        v = np.nanmean(self._velocity, axis=0)
        return np.where(np.isfinite(v), v, 0.0)

    def update(self, people: Sequence[Detection]) -> Detection | None:
        """The subject among ``people`` (this frame's detections), or None when it is not found."""
        if people:
            self.seen_anyone = True
        if not self.started:
            chosen = self._choose(people)
            if chosen is None:
                return None
            self.started = True
            self._accept(chosen, first=True)
            return chosen
        chosen = self._match(people)
        if chosen is None:
            self.lost += 1
            return None
        self._accept(chosen, first=False)
        return chosen

    # --- selection and matching -----------------------------------------------------------------------------

    def _choose(self, people: Sequence[Detection]) -> Detection | None:
        if not people:
            return None
        boxes = [np.asarray(p.box, dtype=np.float64) for p in people]
        if self.choice.index is not None:
            order = sorted(range(len(people)), key=lambda i: _centre(boxes[i])[0])
            if self.choice.index >= len(people):
                raise CaptureError(
                    f"--person {self.choice.index}: the first frame with people has only {len(people)} "
                    f"(valid: 0 to {len(people) - 1}, counted from the left)"
                )
            return people[order[self.choice.index]]
        if self.choice.box is not None:
            ious = [box_iou(self.choice.box, b) for b in boxes]
            best = int(np.argmax(ious))
            return people[best] if ious[best] > 0 else None
        centre = np.array([self.width, self.height], dtype=np.float64) / 2
        half_diag = float(np.hypot(*centre))
        scores = [box_size(b) * (1 - 0.5 * np.linalg.norm(_centre(b) - centre) / half_diag) for b in boxes]
        return people[int(np.argmax(scores))]

    def _predicted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted keypoints ``[keypoints, 2]``, detection box ``[4]`` and keypoint box ``[4]`` now."""
        steps = self.lost + 1
        xy = self._xy if self._velocity is None else self._xy + self._velocity * steps
        shift = np.tile(self._mean_velocity() * steps, 2)
        return xy, self._box + shift, self._kbox + shift

    def _consistent(self, box: np.ndarray, kbox: np.ndarray, pred_box: np.ndarray, pred_kbox: np.ndarray) -> bool:
        """Size and position gates. Each is passed by the detection box or by the keypoint box (models box people
        differently, e.g. a top-down model returns the hint box; occlusion shrinks the keypoint box)."""
        size_ok = False
        near = False
        for mine, last, pred in ((box, self._box, pred_box), (kbox, self._kbox, pred_kbox)):
            size = max(box_size(last), 1.0)
            ratio = box_size(mine) / size
            size_ok |= 1 / self.size_ratio <= ratio <= self.size_ratio
            allowed = (self.max_shift + self.shift_per_lost_frame * self.lost) * size
            near |= bool(np.linalg.norm(_centre(mine) - _centre(pred)) <= allowed)
        return size_ok and near

    def _match(self, people: Sequence[Detection]) -> Detection | None:
        if not people:
            return None
        pred_xy, pred_box, pred_kbox = self._predicted()
        size = max(box_size(self._kbox), 1.0)
        last_ok = np.isfinite(self._kp) & (self._kp >= KP_MIN_SCORE) & np.all(np.isfinite(pred_xy), axis=-1)
        best, best_cost = None, np.inf
        for p in people:
            box = np.asarray(p.box, dtype=np.float64)
            xy = np.asarray(p.xy, dtype=np.float64)
            kp = np.asarray(p.kp_score, dtype=np.float64)
            kbox = _person_kbox(xy, kp, box)
            if not self._consistent(box, kbox, pred_box, pred_kbox):
                continue
            both = last_ok & np.isfinite(kp) & (kp >= KP_MIN_SCORE) & np.all(np.isfinite(xy), axis=-1)
            dist = float(np.mean(np.linalg.norm(xy[both] - pred_xy[both], axis=-1))) / size if both.any() else 1.0
            cost = (1 - box_iou(kbox, pred_kbox)) + dist
            if cost < best_cost:
                best, best_cost = p, cost
        return best

    def _accept(self, person: Detection, *, first: bool) -> None:
        xy = np.asarray(person.xy, dtype=np.float64)
        if not first and self.lost == 0 and self._xy is not None:
            v = xy - self._xy
            v = np.where(np.isfinite(v), v, 0.0)
            self._velocity = v if self._velocity is None else 0.5 * self._velocity + 0.5 * v
        else:
            self._velocity = None
        self._xy = xy
        self._kp = np.asarray(person.kp_score, dtype=np.float64)
        self._box = np.asarray(person.box, dtype=np.float64)
        self._kbox = _person_kbox(self._xy, self._kp, self._box)
        self.lost = 0
