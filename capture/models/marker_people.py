"""Several bodies in one synthetic render: every marker of every colour found, then grouped into people bottom-up, with
nothing but the layout's bones (every body wears the same colours, so grouping is as hard as a real bottom-up
detector's, and identity must come from the tracker).

1. **Peaks** (`marker_peaks`): per keypoint heatmap ``[h, w]`` (`capture.models.markers`), every local maximum of a
   ``5 x 5`` neighbourhood scoring at least `markers.MIN_SCORE`, strongest first, at most ``max_per_keypoint``, each
   refined by the weighted centroid of its neighbourhood (radius `PEAK_RADIUS`; a second marker of the same colour
   that close would pull it). 2. **Grouping** (`group_markers`): a candidate bone joins two peaks of keypoints that
   a bone of the layout (or of `EXTRA_BONES`, which tie the face to the shoulders) connects; in a second pass, a
   path of at most `HOPS` bones joins the groups that the first left apart, so that what is seen on either side of a
   hidden joint (a leg below a hidden hip) still comes together. Each candidate implies a stature: its length in
   pixels divided by the typical share of a person's height of its bone, or of its path (`BONE_SHARE`, summed;
   foreshortening and bent limbs make it shorter, never longer). In each pass candidates are taken shortest implied
   stature first (Kruskal's order); a bone joins two groups when they hold no keypoint in common and, when either
   group has accepted `SURE_BONES` long bones (share >= 0.1: torso, limbs, shoulders; a face bone is too small to
   measure a body), its implied stature, and that of every bone of the layout the join would make between the two
   groups, is at most `STATURE_SPREAD` times the longest implied stature among that group's long bones (a lower
   bound of its stature: foreshortening only shortens). Groups of at least `MIN_GROUP` keypoints are people, most
   keypoints first. Where the video comes with it (the frame's pixels), each peak also carries the colour of the
   surface around it (`surface_tint`: bodies are tinted differently, as people's clothes differ); two groups on
   surfaces of clearly different colours (`TINT_GATE`) are not joined. This is appearance within one frame only, as
   a learned detector has; nothing here follows anyone from frame to frame.
"""

from __future__ import annotations

import numpy as np

from ..layouts import Layout
from .base import Person
from .postprocess import keypoint_box, refine_centroid

PEAK_RADIUS = 2
"""Half-size in heatmap pixels of the window of each peak's centroid (smaller than the one-person decoder's, so two
markers of one colour a few pixels apart keep apart)."""
MIN_GROUP = 4
"""Keypoints a group needs to be a person."""
PEAK_SCORE = 0.5
"""Least peak of a marker's response (1 at a clean marker) for it to count among several people: weaker local
peaks are the edges of other markers and compression noise (the one-person decoder, taking each colour's strongest
response, needs no such floor)."""
HOPS = 3
"""The longest path of bones (through hidden joints) that ties two seen keypoints."""
TINT_SAMPLES = 24
"""Pixels sampled around a marker for the colour of the surface it lies on."""
TINT_RADIUS = 3.8
"""Their circle's radius in heatmap pixels (markers are about 2.5 in radius: just outside the marker)."""
NEUTRAL = 0.025
"""Pixels whose chromaticity is this close to grey are background, not a body."""
TINT_GATE = 0.05
"""Two groups whose surfaces' chromaticities differ by more than this (either coordinate) lie on two bodies."""
STATURE_SPREAD = 1.6
"""A bone's implied stature may exceed a measured group's by this factor at most."""
SURE_BONES = 3
"""Long bones a group needs before its stature bounds the bones it takes."""
LONG_SHARE = 0.1
"""Bones of at least this share of stature are long (they measure a body)."""
BONE_SHARE: dict[frozenset[str], float] = {
    frozenset(pair): share
    for pair, share in (
        (("nose", "left_eye"), 0.025),
        (("nose", "right_eye"), 0.025),
        (("left_eye", "right_eye"), 0.035),
        (("left_eye", "left_ear"), 0.045),
        (("right_eye", "right_ear"), 0.045),
        (("left_ear", "left_shoulder"), 0.13),
        (("right_ear", "right_shoulder"), 0.13),
        (("nose", "left_shoulder"), 0.16),
        (("nose", "right_shoulder"), 0.16),
        (("left_shoulder", "right_shoulder"), 0.21),
        (("left_hip", "right_hip"), 0.12),
        (("left_shoulder", "left_hip"), 0.30),
        (("right_shoulder", "right_hip"), 0.30),
        (("left_shoulder", "left_elbow"), 0.17),
        (("right_shoulder", "right_elbow"), 0.17),
        (("left_elbow", "left_wrist"), 0.15),
        (("right_elbow", "right_wrist"), 0.15),
        (("left_hip", "left_knee"), 0.245),
        (("right_hip", "right_knee"), 0.245),
        (("left_knee", "left_ankle"), 0.25),
        (("right_knee", "right_ankle"), 0.25),
        (("head", "neck"), 0.12),
        (("neck", "hip"), 0.30),
        (("neck", "left_shoulder"), 0.10),
        (("neck", "right_shoulder"), 0.10),
        (("hip", "left_hip"), 0.06),
        (("hip", "right_hip"), 0.06),
        (("head", "nose"), 0.06),
    )
}
"""Typical length of a bone as a share of stature (adult proportions, Winter), by its two keypoints' names."""
DEFAULT_SHARE = 0.08
"""The share of a bone not in `BONE_SHARE` (feet, hands)."""
EXTRA_BONES = (
    ("left_ear", "left_shoulder"),
    ("right_ear", "right_shoulder"),
    ("nose", "left_shoulder"),
    ("nose", "right_shoulder"),
    ("neck", "left_shoulder"),
    ("neck", "right_shoulder"),
    ("hip", "left_hip"),
    ("hip", "right_hip"),
    ("head", "nose"),
)
"""Bones for grouping beyond the layout's edges (COCO's face is not joined to its body)."""


def surface_tint(frame: np.ndarray, xy: np.ndarray, radius: float) -> np.ndarray:
    """The chromaticity ``(r, g) / (r + g + b)`` ``[2]`` of the surface around a marker at ``xy`` (frame pixels) in
    ``frame`` (BGR uint8): the median over `TINT_SAMPLES` pixels on a circle of ``radius`` of those that are neither
    marker-like (saturated) nor neutral grey (the background); NaN when fewer than 4 are left."""
    h, w = frame.shape[:2]
    angles = np.linspace(0.0, 2 * np.pi, TINT_SAMPLES, endpoint=False)
    px = np.rint(xy[0] - 0.5 + radius * np.cos(angles)).astype(int)
    py = np.rint(xy[1] - 0.5 + radius * np.sin(angles)).astype(int)
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    rgb = frame[py[inside], px[inside], ::-1].astype(np.float64)
    if len(rgb) == 0:
        return np.full(2, np.nan)
    total = np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)
    chroma = rgb[:, :2] / total
    body = (np.ptp(rgb, axis=1) < 90) & (np.abs(chroma - 1 / 3).max(axis=1) > NEUTRAL)
    return np.median(chroma[body], axis=0) if body.sum() >= 4 else np.full(2, np.nan)


def marker_peaks(
    heatmaps: np.ndarray, downscale: int, max_per_keypoint: int, min_score: float, frame: np.ndarray | None = None
) -> list[tuple[int, float, np.ndarray, np.ndarray]]:
    """Every marker in one frame's heatmaps ``[K, h, w]``: ``(keypoint, score, xy [2] frame pixels, tint [2])``;
    the tint (`surface_tint`, NaN without ``frame``) is that of the surface the marker lies on."""
    import cv2

    hm = np.ascontiguousarray(heatmaps, dtype=np.float32)
    k = hm.shape[0]
    kernel = np.ones((5, 5), np.uint8)
    out = []
    for j in range(k):
        local = cv2.dilate(hm[j], kernel)
        ys, xs = np.nonzero((hm[j] >= local) & (hm[j] >= min_score))
        if xs.size == 0:
            continue
        order = np.argsort(-hm[j, ys, xs], kind="stable")
        chosen: list[tuple[int, int]] = []
        for n in order:  # plateaus: one peak per blob (2 heatmap pixels apart at least)
            x, y = int(xs[n]), int(ys[n])
            if all(abs(x - a) > 2 or abs(y - b) > 2 for a, b in chosen):
                chosen.append((x, y))
            if len(chosen) >= max_per_keypoint:
                break
        peaks = np.array(chosen, dtype=np.float64)
        refined = refine_centroid(np.repeat(hm[j : j + 1], len(chosen), axis=0), peaks, PEAK_RADIUS)
        for (x, y), p in zip(chosen, refined, strict=True):
            xy = (p + 0.5) * downscale
            tint = np.full(2, np.nan) if frame is None else surface_tint(frame, xy, TINT_RADIUS * downscale)
            out.append((j, float(min(hm[j, y, x], 1.0)), xy, tint))
    return out


def _bones(layout: Layout, hops: int) -> list[tuple[int, int, float]]:
    """``(keypoint a, keypoint b, share)``: every pair of keypoints joined by a path of at most ``hops`` bones of
    the layout (and `EXTRA_BONES`), with the path's total share (the shortest); a path through a hidden joint ties
    what is seen on either side of it (a knee to a shoulder when the hip is hidden)."""
    names = layout.keypoints
    pairs = {tuple(sorted(e)) for e in layout.edge_indices}
    for a, b in EXTRA_BONES:
        if a in names and b in names:
            pairs.add(tuple(sorted((names.index(a), names.index(b)))))
    k = layout.num_keypoints
    share = np.full((k, k), np.inf)
    for a, b in pairs:
        share[a, b] = share[b, a] = BONE_SHARE.get(frozenset((names[a], names[b])), DEFAULT_SHARE)
    best = share.copy()
    reach = share.copy()
    for _ in range(hops - 1):  # paths one bone longer
        reach = np.min(reach[:, :, None] + share[None, :, :], axis=1)
        best = np.minimum(best, reach)
    np.fill_diagonal(best, np.inf)
    return [(a, b, float(best[a, b])) for a in range(k) for b in range(a + 1, k) if np.isfinite(best[a, b])]


def group_markers(peaks: list[tuple[int, float, np.ndarray, np.ndarray]], layout: Layout) -> list[Person]:
    """The people the ``peaks`` of one frame (`marker_peaks`) make up (see the module), most keypoints first."""
    n = len(peaks)
    if n == 0:
        return []
    kp = np.array([p[0] for p in peaks])
    xy = np.stack([p[2] for p in peaks])
    by_kp: dict[int, list[int]] = {}
    for i, j in enumerate(kp):
        by_kp.setdefault(int(j), []).append(i)

    def candidates(hops: int) -> list[tuple[float, bool, int, int]]:
        out = []
        for a, b, share in _bones(layout, hops):
            for i in by_kp.get(a, []):
                for j in by_kp.get(b, []):
                    out.append((float(np.linalg.norm(xy[i] - xy[j])) / share, share >= LONG_SHARE, i, j))
        return sorted(out)

    parent = list(range(n))
    members: dict[int, set[int]] = {i: {int(kp[i])} for i in range(n)}
    peaks_of: dict[int, list[int]] = {i: [i] for i in range(n)}
    direct = {(a, b): share for a, b, share in _bones(layout, 1)}
    direct.update({(b, a): share for (a, b), share in list(direct.items())})

    def _stretched(mine: list[int], theirs: list[int], stature: float) -> bool:
        """Whether joining two groups would stretch a bone of the layout between them beyond the stature."""
        for i in mine:
            for j in theirs:
                share = direct.get((int(kp[i]), int(kp[j])))
                if share is not None and np.linalg.norm(xy[i] - xy[j]) > STATURE_SPREAD * stature * share:
                    return True
        return False

    tints: dict[int, list[np.ndarray]] = {i: [p[3]] if np.all(np.isfinite(p[3])) else [] for i, p in enumerate(peaks)}
    stature = dict.fromkeys(range(n), 0.0)  # the longest implied stature of a group's long bones
    long_bones = dict.fromkeys(range(n), 0)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for hops in (1, HOPS):  # bones first; then paths through hidden joints, to gather the pieces
        for implied, is_long, i, j in candidates(hops):
            ri, rj = root(i), root(j)
            if ri == rj or members[ri] & members[rj]:
                continue
            tallest = max(stature[r] for r in (ri, rj) if long_bones[r] >= SURE_BONES) if any(
                long_bones[r] >= SURE_BONES for r in (ri, rj)) else 0.0  # fmt: skip
            if tallest > 0 and (implied > STATURE_SPREAD * tallest or _stretched(peaks_of[ri], peaks_of[rj], tallest)):
                continue
            if tints[ri] and tints[rj]:
                gap = np.abs(np.median(tints[ri], axis=0) - np.median(tints[rj], axis=0)).max()
                if gap > TINT_GATE:
                    continue  # on two differently coloured bodies
            tints[ri] += tints.pop(rj)
            peaks_of[ri] += peaks_of.pop(rj)
            parent[rj] = ri
            members[ri] |= members.pop(rj)
            stature[ri] = max(stature[ri], stature[rj], implied if is_long else 0.0)
            long_bones[ri] += long_bones[rj] + int(is_long)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    people = []
    k = layout.num_keypoints
    for idx in groups.values():
        if len(idx) < MIN_GROUP:
            continue
        pxy = np.full((k, 2), np.nan)
        score = np.zeros(k)
        for i in idx:
            pxy[kp[i]] = xy[i]
            score[kp[i]] = peaks[i][1]
        found = score > 0
        people.append(Person(keypoint_box(pxy), float(score[found].mean()), pxy, score))
    people.sort(key=lambda p: (-int(np.sum(p.kp_score > 0)), -p.score))
    return people
