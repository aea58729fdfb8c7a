"""Foot contacts: where a foot point stands still in the image, the fitted foot is held still there in 3D.

A static camera sees a planted foot as keypoints that do not move. One camera cannot tell that foot's depth, and
the fit's per-frame solves let it wander along the viewing ray (or slide with the root's depth noise): the foot
skates, and in the worst case (a flipped thigh that carries the shank along) floats toward the camera while the
image stays right. The second whole-sequence solve (`solver.sequence`, ``ContactTerm``) therefore adds, for each
frame pair ``(t, t + 1)`` where a foot point is still in the image, the robust residual ``s (p_{t+1} - p_t)`` of
that point's world position ``p``: a planted foot's 3D speed is penalised like a reprojection error. The points
(`contact_points`): the heel and the big toe (or BlazePose's foot index) where the layout has them, held each on
its own (the heel rises first as the foot rolls off; on Halpe-26 round trips, realistic noise, against the ankle:
MPJPE 36.6 -> 36.4 mm, the ankles' slide 1.31 -> 0.99 mm/frame), else the ankle (COCO-17).

Stillness is read off the (low-passed) track: a point is still over a centred window of `WINDOW_S` seconds when
every point of the window lies within a radius of the window's mean; the radius is `RADIUS` torso lengths in the
image (the distance between the shoulders' and the hips' midpoints, per frame), and at least `NOISE_RADIUS` times
the track's measured noise. Every frame of a still window is still; a frame pair is held where both are. A point
moving along the viewing ray stands still in the image too (a foot swung straight toward the camera): a pair is
also required to move slower than `MAX_SPEED` in the first whole-sequence solve (median over the window), and its
residual is robust (Cauchy's loss of scale `FitConfig.contact_robust`).

Conventions: pixels for the image, skeleton units and seconds for the weight (`FitConfig.contact_speed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter, uniform_filter1d

WINDOW_S = 0.2  # seconds an ankle must stay within the radius to count as planted
# the radius, in torso lengths in the image. 0.06 rather than 0.03 (the round trip, same environment, clean /
# realistic / hard: MPJPE 25.0 / 35.6 / 47.9 -> 24.8 / 36.5 / 47.4 mm, the fit's ankle slide where the truth's
# stand, mean over the cases, 2.71 / 3.06 / 7.66 -> 2.83 / 2.41 / 6.95 mm a frame; with a detector's drift,
# `--noise detector`, 89.3 -> 87.1 mm and a median slide of 6.92 -> 5.01; 0.1 lost the frontal walk01 there,
# 216 -> 281 mm): real detectors' ankles wobble more than white noise of their measured level
RADIUS = 0.06
NOISE_RADIUS = 1.5  # ... and at least this many times the track's measured noise (px per axis)
# the points held, per side: the heel and the toes where the layout has them (Halpe-26, BlazePose-33: the heel
# rises first and the toes stay down as the foot rolls off), else the ankle (COCO-17)
FOOT_POINTS = (("heel", "big_toe"), ("heel", "foot_index"), ("ankle",))
MAX_SPEED = 4.0  # bone lengths per second (0.84 m/s for a 1.75 m figure): a faster foot in the solves is not held


@dataclass(frozen=True)
class Contacts:
    """Which keypoints are held still between consecutive frames.

    Attributes:
        points: indices of the held keypoints among the model's mapped keypoints ``[m]`` (`contact_points`).
        held: ``[frames - 1, m]``: True where keypoint ``points[i]`` is held still from frame t to t + 1.
    """

    points: np.ndarray
    held: np.ndarray


def still_frames(xy: np.ndarray, valid: np.ndarray, radius: np.ndarray, window: int) -> np.ndarray:
    """Frames ``[frames]`` inside a still window: a centred run of ``window`` frames, all ``valid``, whose points
    ``xy [frames, 2]`` all lie within ``radius`` (px; ``[frames]``, the smallest in the window counts) of the
    run's mean."""
    n = xy.shape[0]
    window = max(1, int(window))
    if n < window:
        return np.zeros(n, dtype=bool)
    filled = np.where(valid[:, None], xy, 0.0)
    mean = uniform_filter1d(filled, window, axis=0, mode="nearest")
    # the farthest point of each window from that window's mean: the window's points, each against the mean
    half = window // 2
    centres = np.arange(half, n - (window - 1 - half))
    idx = centres[:, None] + np.arange(-half, window - half)[None]  # [windows, window]
    dist = np.linalg.norm(filled[idx] - mean[centres][:, None], axis=-1).max(axis=1)
    ok = np.all(valid[idx], axis=1) & (dist <= radius[idx].min(axis=1))
    still_centre = np.zeros(n, dtype=bool)
    still_centre[centres] = ok
    # every frame of a still window is still: frame t is in the windows centred on t - (window - 1 - half) .. t + half
    covered = np.convolve(still_centre.astype(np.float64), np.ones(window), mode="full")
    return covered[half : half + n] > 0.5


def contact_points(names: list[str]) -> list[int]:
    """Indices into ``names`` (the model's mapped keypoints) of the points held, left side first: per side the
    first of `FOOT_POINTS` whose keypoints are all mapped."""
    out: list[int] = []
    for side in ("left", "right"):
        for group in FOOT_POINTS:
            keys = [f"{side}_{k}" for k in group]
            if all(k in names for k in keys):
                out += [names.index(k) for k in keys]
                break
    return out


def detect_contacts(
    xy: np.ndarray,
    weight: np.ndarray,
    names: list[str],
    fps: float,
    noise_px: float,
    speed: np.ndarray | None = None,
    points: list[int] | None = None,
) -> Contacts | None:
    """The held foot points (`contact_points`) of a track in the model's keypoint order: ``xy [frames, n, 2]``
    (px, the low-passed track), ``weight [frames, n]`` (0 where missing), ``names [n]`` the keypoint names.
    ``speed [frames - 1, points]`` (optional): the points' 3D speed in a solved trajectory (bone lengths per
    second); a pair is held only where its median over the window is below `MAX_SPEED` (a foot swung along the
    viewing ray stands still in the image but not in the solves; a one-frame jump does not move the median).
    ``points``: other keypoints to test instead (indices into ``names``). None when the map has no foot points or
    not the hips and shoulders that set the scale."""
    need = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
    feet = contact_points(names) if points is None else list(points)
    if not feet or any(k not in names for k in need):
        return None
    ls, rs, lh, rh = (xy[:, names.index(k)] for k in need)
    torso_ok = np.all(weight[:, [names.index(k) for k in need]] > 0, axis=1)
    torso = np.linalg.norm(0.5 * (ls + rs) - 0.5 * (lh + rh), axis=-1)
    if not np.any(torso_ok):
        return None
    # a frame without the torso takes the nearest frame's size (the minimum over the window is what counts)
    torso = np.interp(np.arange(torso.size), np.nonzero(torso_ok)[0], torso[torso_ok])
    radius = np.maximum(RADIUS * torso, NOISE_RADIUS * noise_px)
    window = max(3, round(WINDOW_S * fps))
    held = np.zeros((xy.shape[0] - 1, len(feet)), dtype=bool)
    for i, k in enumerate(feet):
        still = still_frames(xy[:, k], weight[:, k] > 0, radius, window)
        held[:, i] = still[1:] & still[:-1]
        if speed is not None and speed.shape[0] >= 1:
            held[:, i] &= median_filter(speed[:, i], size=window, mode="nearest") < MAX_SPEED
    return Contacts(points=np.asarray(feet), held=held)
