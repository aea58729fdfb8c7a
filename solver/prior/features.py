"""What the lifter sees and predicts: windows of camera-normalised 2D keypoints in, root-relative 3D keypoints out.

Pure numpy, shared by training and inference, so both normalise alike.

Keypoints: COCO-17 (`capture.COCO17` order: nose, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles);
other layouts that contain them (Halpe-26, BlazePose-33, OpenPose BODY_25) are read by name (`coco17_from`).

Input, per window of ``R`` frames centred on the frame predicted:
- camera-normalised coordinates ``((u - cx) / fx, (v - cy) / fy)``, so that the image size, the crop and the focal
  length do not matter (a focal length given or estimated);
- per frame, the keypoints relative to that frame's centre (the mid-hip; where a hip is missing, the nearest frame's
  in the window), divided by the window's scale ``s`` (the median over its frames of the keypoints' RMS distance
  from the centre); missing keypoints are 0 with their flag 0;
- per frame, its centre relative to the middle frame's (divided by ``s``: how the body moves in the image); the
  middle frame's centre and ``log s`` (where in the field of view the body is and how large it looks: perspective).

Output, for the middle frame: the 17 keypoints in the camera frame (OpenCV axes: x right, y down, z forward),
relative to the mid-hip, divided by the body's scale (`body_scale`, metres: torso plus leg length), and per keypoint
the log of its predicted error's standard deviation per axis, in the same units.
"""

from __future__ import annotations

import numpy as np

from capture import COCO17, Layout

KEYPOINTS = COCO17.keypoints
K = len(KEYPOINTS)
_I = {name: i for i, name in enumerate(KEYPOINTS)}
LEFT_HIP, RIGHT_HIP = _I["left_hip"], _I["right_hip"]
FEATURES = 2 * K + K + 2 + 3  # pose, flags, the centre's path, the middle centre and log scale


def coco17_from(layout: Layout) -> np.ndarray:
    """Index of each COCO-17 keypoint in ``layout`` (-1 where it has none) ``[17]``."""
    return np.array([layout.keypoints.index(k) if k in layout.keypoints else -1 for k in KEYPOINTS], dtype=np.int64)


def normalised(xy: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Camera-normalised coordinates ``[..., 2]`` of pixels ``xy [..., 2]``."""
    return np.stack([(xy[..., 0] - cx) / fx, (xy[..., 1] - cy) / fy], axis=-1)


def body_scale(points: np.ndarray) -> float:
    """The body's scale of 3D keypoints ``[frames, 17, 3]``: the median over frames of the mid-hip to mid-shoulder
    distance plus the mean of both legs' hip-knee-ankle lengths (the unit of the lifter's output)."""
    p = points
    mid_hip = 0.5 * (p[:, LEFT_HIP] + p[:, RIGHT_HIP])
    mid_sh = 0.5 * (p[:, _I["left_shoulder"]] + p[:, _I["right_shoulder"]])
    legs = [
        np.linalg.norm(p[:, _I[f"{s}_knee"]] - p[:, _I[f"{s}_hip"]], axis=-1)
        + np.linalg.norm(p[:, _I[f"{s}_ankle"]] - p[:, _I[f"{s}_knee"]], axis=-1)
        for s in ("left", "right")
    ]
    return float(np.nanmedian(np.linalg.norm(mid_sh - mid_hip, axis=-1) + 0.5 * (legs[0] + legs[1])))


def centres(xy: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Each frame's centre ``[..., R, 2]`` of windows ``xy [..., R, 17, 2]`` (``valid [..., R, 17]``): the mid-hip
    where both hips are seen, else the nearest such frame's in the window, else the mean of the seen keypoints (0
    when none is)."""
    both = valid[..., LEFT_HIP] & valid[..., RIGHT_HIP]
    hip = 0.5 * (xy[..., LEFT_HIP, :] + xy[..., RIGHT_HIP, :])
    r = xy.shape[-3]
    t = np.arange(r)
    dist = np.abs(t[:, None] - t[None, :]).astype(np.float64)  # [R (frame), R (source)]
    cost = np.where(both[..., None, :], dist, np.inf)  # [..., R, R]
    nearest = np.argmin(cost, axis=-1)
    filled = np.take_along_axis(hip, nearest[..., None], axis=-2)
    count = valid.sum(-1, keepdims=True)
    mean = np.where(count > 0, np.sum(np.where(valid[..., None], xy, 0.0), axis=-2) / np.maximum(count, 1), 0.0)
    return np.where(np.any(both, axis=-1)[..., None, None], filled, mean)


def window_features(xy: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The lifter's input ``[..., R, FEATURES]`` from camera-normalised windows ``xy [..., R, 17, 2]`` and their
    flags ``valid [..., R, 17]`` (True where the keypoint is seen); see the module's docstring."""
    xy = np.where(valid[..., None], xy, 0.0)
    c = centres(xy, valid)
    rel = xy - c[..., None, :]
    radius = np.sqrt(np.sum(np.where(valid, np.sum(rel**2, -1), 0.0), -1) / np.maximum(valid.sum(-1), 1))
    ok = valid.sum(-1) >= 2  # [..., R]
    # the median over the frames with a radius; windows without any get 1 (all their features are then 0)
    radius = np.where(ok, radius, np.where(np.any(ok, axis=-1, keepdims=True), np.nan, 1.0))
    s = np.nanmedian(radius, axis=-1)
    s = np.where(np.isfinite(s) & (s > 1e-6), s, 1.0)[..., None, None]  # [..., 1, 1]
    r = xy.shape[-3]
    mid = c[..., r // 2, :][..., None, :]  # [..., 1, 2]
    pose = np.where(valid[..., None], rel / s[..., None], 0.0).reshape(*xy.shape[:-2], 2 * K)
    path = (c - mid) / s
    glob = np.concatenate([mid, np.log(s)], axis=-1)  # [..., 1, 3]
    glob = np.broadcast_to(glob, (*xy.shape[:-3], r, 3))
    return np.concatenate([pose, valid.astype(xy.dtype), path, glob], axis=-1).astype(np.float32)


def windows(x: np.ndarray, r: int) -> np.ndarray:
    """Every frame's window of ``r`` frames ``[frames, r, ...]`` from ``x [frames, ...]``, centred on it, the ends
    padded with the first and last frames (``r`` odd)."""
    h = r // 2
    idx = np.clip(np.arange(x.shape[0])[:, None] + np.arange(-h, h + 1)[None, :], 0, x.shape[0] - 1)
    return x[idx]
