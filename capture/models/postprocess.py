"""Pure-numpy decoding of pose-model outputs into keypoints (in model-input pixels) and scores.

Conventions: boxes ``[N, 4]`` are ``x1, y1, x2, y2``; keypoints ``[..., K, 2]`` are ``(x, y)`` in model-input
pixels (callers map them back to the frame with `preprocess.unletterbox` / `preprocess.uncrop`); scores are
clipped to ``[0, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SCORE_THRESHOLD = 0.25
"""Person score below which a YOLO candidate is dropped (Ultralytics' default ``conf``)."""
IOU_THRESHOLD = 0.7
"""IoU above which NMS suppresses the lower-scoring box (Ultralytics' default ``iou``)."""


@dataclass(frozen=True)
class Detections:
    """People decoded from one image, in model-input pixels.

    Attributes:
        boxes: ``[N, 4]`` ``x1, y1, x2, y2``.
        scores: ``[N]`` person scores.
        xy: ``[N, K, 2]`` keypoints (``K = 0`` for a box-only detector).
        kp_score: ``[N, K]``.
    """

    boxes: np.ndarray
    scores: np.ndarray
    xy: np.ndarray
    kp_score: np.ndarray


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box ``[4]`` with each of ``boxes`` ``[N, 4]`` -> ``[N]`` (0 where the union is empty)."""
    x1 = np.maximum(box[0], boxes[:, 0])
    y1 = np.maximum(box[1], boxes[:, 1])
    x2 = np.minimum(box[2], boxes[:, 2])
    y2 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float = IOU_THRESHOLD) -> np.ndarray:
    """Greedy non-maximum suppression: indices ``[M]`` of the kept boxes, best score first."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        if order.size == 1:
            break
        iou = box_iou(boxes[i], boxes[order[1:]])
        order = order[1:][iou <= iou_threshold]
    return np.array(keep, dtype=np.int64)


def _clip01(x: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)


def decode_yolo_raw(
    output: np.ndarray,
    num_keypoints: int,
    *,
    score_threshold: float = SCORE_THRESHOLD,
    iou_threshold: float = IOU_THRESHOLD,
) -> Detections:
    """Decode one image of an Ultralytics pose head without NMS: ``output`` ``[4 + 1 + 3K, anchors]`` (``cx, cy, w,
    h``, person score, then ``K x (x, y, visibility)``), scores already sigmoid'ed. Keeps score > threshold, NMS."""
    rows = np.asarray(output, dtype=np.float64).T
    rows = rows[rows[:, 4] > score_threshold]
    cx, cy, w, h = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    keep = nms(boxes, rows[:, 4], iou_threshold)
    kpts = rows[keep, 5 : 5 + 3 * num_keypoints].reshape(-1, num_keypoints, 3)
    return Detections(boxes[keep], _clip01(rows[keep, 4]), kpts[..., :2], _clip01(kpts[..., 2]))


def decode_yolo_nms(output: np.ndarray, num_keypoints: int, *, score_threshold: float = SCORE_THRESHOLD) -> Detections:
    """Decode one image of an Ultralytics pose model exported with NMS inside: ``output`` ``[max_det, 6 + 3K]``
    (``x1, y1, x2, y2``, score, class, then ``K x (x, y, visibility)``); keeps score > threshold."""
    rows = np.asarray(output, dtype=np.float64)
    rows = rows[rows[:, 4] > score_threshold]
    rows = rows[np.argsort(-rows[:, 4], kind="stable")]
    kpts = rows[:, 6 : 6 + 3 * num_keypoints].reshape(-1, num_keypoints, 3)
    return Detections(rows[:, :4], _clip01(rows[:, 4]), kpts[..., :2], _clip01(kpts[..., 2]))


def decode_simcc(
    simcc_x: np.ndarray, simcc_y: np.ndarray, split_ratio: float = 2.0, *, score: str = "mean"
) -> tuple[np.ndarray, np.ndarray]:
    """SimCC (RTMPose) decoding of ``simcc_x`` ``[K, W * ratio]``, ``simcc_y`` ``[K, H * ratio]``.

    Returns keypoints ``[K, 2]`` in input pixels (``argmax / split_ratio``) and scores ``[K]``: the ``mean``
    (rtmlib) or ``min`` (mmpose) of the two maxima, clipped to ``[0, 1]``.
    """
    sx, sy = np.asarray(simcc_x, dtype=np.float64), np.asarray(simcc_y, dtype=np.float64)
    xy = np.stack([sx.argmax(axis=-1), sy.argmax(axis=-1)], axis=-1) / split_ratio
    mx, my = sx.max(axis=-1), sy.max(axis=-1)
    s = np.minimum(mx, my) if score == "min" else 0.5 * (mx + my)
    return xy, _clip01(s)


def decode_heatmap(heatmaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MSRA decoding of heatmaps ``[K, h, w]``: the argmax, shifted a quarter pixel toward the higher neighbour on
    each axis (when both neighbours exist). Returns keypoints ``[K, 2]`` in heatmap pixels and the maxima ``[K]``
    clipped to ``[0, 1]``. Multiply by the stride (input size / heatmap size, 4 for HRNet) for input pixels."""
    hm = np.asarray(heatmaps, dtype=np.float64)
    k, h, w = hm.shape
    flat = hm.reshape(k, -1)
    idx = flat.argmax(axis=1)
    ys, xs = np.divmod(idx, w)
    xy = np.stack([xs, ys], axis=1).astype(np.float64)
    for j in range(k):
        x, y = xs[j], ys[j]
        if 0 < x < w - 1:
            xy[j, 0] += 0.25 * np.sign(hm[j, y, x + 1] - hm[j, y, x - 1])
        if 0 < y < h - 1:
            xy[j, 1] += 0.25 * np.sign(hm[j, y + 1, x] - hm[j, y - 1, x])
    return xy, _clip01(flat[np.arange(k), idx])


def refine_centroid(heatmaps: np.ndarray, peaks: np.ndarray, radius: int) -> np.ndarray:
    """Weighted centroid of each heatmap ``[K, h, w]`` in a ``(2 radius + 1)^2`` window around its integer peak
    ``peaks`` ``[K, 2]`` ``(x, y)``; weights are the (non-negative part of the) heatmap. Returns ``[K, 2]``
    sub-pixel positions in heatmap pixels (the peak itself where the window holds no weight)."""
    hm = np.asarray(heatmaps, dtype=np.float64)
    _, h, w = hm.shape
    out = np.asarray(peaks, dtype=np.float64).copy()
    for j, (px, py) in enumerate(np.rint(out).astype(np.int64)):
        x0, x1 = max(px - radius, 0), min(px + radius + 1, w)
        y0, y1 = max(py - radius, 0), min(py + radius + 1, h)
        win = np.clip(hm[j, y0:y1, x0:x1], 0, None)
        total = win.sum()
        if total > 0:
            out[j, 0] = (win.sum(axis=0) * np.arange(x0, x1)).sum() / total
            out[j, 1] = (win.sum(axis=1) * np.arange(y0, y1)).sum() / total
    return out


def decode_movenet(output: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MoveNet single-pose output ``[K, 3]`` = ``(y, x, score)`` normalised to the input -> keypoints ``[K, 2]``
    ``(x, y)`` in ``[0, 1]`` of the input's width and height, and scores ``[K]``."""
    o = np.asarray(output, dtype=np.float64)
    return o[:, [1, 0]], _clip01(o[:, 2])


def keypoint_box(xy: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Bounding box ``[4]`` of the keypoints ``[K, 2]`` that are finite (and ``valid`` ``[K]``, when given); NaN
    when none is."""
    ok = np.all(np.isfinite(xy), axis=1)
    if valid is not None:
        ok &= valid
    if not ok.any():
        return np.full(4, np.nan)
    p = xy[ok]
    return np.concatenate([p.min(axis=0), p.max(axis=0)])
