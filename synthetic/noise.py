"""A detector-like noise model for clean keypoint tracks, with a record of what was done.

Units: pixels. Every random choice comes from ``numpy.random.default_rng(config.seed)``, in a fixed order, so the
same clean track and config give the same noisy track. Steps, in order:

1. self-occlusion (``occlusion``): a keypoint whose image position is inside the torso quadrilateral (shoulders and
   hips, grown by 10 % about its centre) and that is farther from the camera than the torso plane along its viewing
   ray gets a score in [0.1, 0.4] and twice the pixel noise (so none when ``pixel_sigma`` is 0). Needs ``depth``.
2. Gaussian pixel noise of std ``pixel_sigma`` on x and y; and drift (``drift_sigma``): per keypoint and axis a
   stationary Gaussian process of std ``drift_sigma`` px whose correlation between frames ``dt`` seconds apart is
   ``exp(-dt / drift_seconds)`` (a first-order autoregression), the slow error of a real detector, which stays put
   over frames where the same appearance gives the same wrong answer, so that no low-pass removes it. Drift leaves
   the scores as they are (a detector is as sure of a slowly wrong point) and is drawn from its own generator
   (``default_rng([seed, 1])``), so that the other choices are the same with or without it.
3. whole-body left/right swaps: each frame, with probability ``swaps``, every left keypoint takes its right twin's
   label (position and score) and vice versa.
4. single-limb swaps: each frame, with probability ``limb_swaps``, one limb chosen uniformly (left/right arm:
   elbow, wrist, hand points; leg: knee, ankle, foot points) trades labels with its twin.
5. outliers: each present keypoint, with probability ``outliers``, moves to a uniformly random point of the image,
   with a score in [0.05, 0.45].
6. dropout: each present keypoint, with probability ``dropout``, goes missing (NaN).

Scores: a clean keypoint keeps 1 when no noise is asked for; with pixel noise a keypoint's score is
``exp(-0.5 (e / 3 sigma)^2) * U(0.85, 1)`` where e is its actual pixel error, so scores fall with the error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np

from capture import Track2D

from .errors import SyntheticError

_ARM = ("elbow", "wrist", "pinky", "index", "thumb")
_LEG = ("knee", "ankle", "heel", "big_toe", "small_toe", "foot_index")


@dataclass(frozen=True)
class NoiseConfig:
    """Noise settings (all shares are probabilities in [0, 1]).

    Attributes:
        pixel_sigma: std of the Gaussian noise added to x and y, pixels.
        dropout: share of keypoints missing (NaN), chosen independently per frame and keypoint.
        outliers: share of keypoints moved to a uniformly random place in the image (score 0.05-0.45).
        swaps: share of frames whose whole-body left/right labels are swapped.
        limb_swaps: share of frames with one limb's (an arm's or a leg's) left/right keypoints swapped.
        occlusion: keypoints behind the torso get a low score (0.1-0.4) and twice the pixel noise.
        drift_sigma: std of the slow, temporally correlated error on x and y, pixels (0: none).
        drift_seconds: its correlation time, seconds (how long a detector's error lingers).
        seed: seed of every random choice.
    """

    pixel_sigma: float = 0.0
    dropout: float = 0.0
    outliers: float = 0.0
    swaps: float = 0.0
    limb_swaps: float = 0.0
    occlusion: bool = True
    drift_sigma: float = 0.0
    drift_seconds: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pixel_sigma) and self.pixel_sigma >= 0):
            raise SyntheticError(f"pixel noise must be >= 0 pixels, got {self.pixel_sigma!r}")
        if not (np.isfinite(self.drift_sigma) and self.drift_sigma >= 0):
            raise SyntheticError(f"drift must be >= 0 pixels, got {self.drift_sigma!r}")
        if not (np.isfinite(self.drift_seconds) and self.drift_seconds > 0):
            raise SyntheticError(f"drift time must be a positive number of seconds, got {self.drift_seconds!r}")
        for name in ("dropout", "outliers", "swaps", "limb_swaps"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise SyntheticError(f"{name.replace('_', ' ')} must be a share between 0 and 1, got {v!r}")


@dataclass(frozen=True, eq=False)
class NoiseTruth:
    """What `add_noise` did, per frame and keypoint of the noisy track.

    Attributes:
        source: ``[frames, keypoints]`` int, the clean keypoint whose (noisy) position each label holds (equal to
            the keypoint's own index unless swapped).
        swapped: ``[frames]`` bool, whole-body left/right swap.
        limb_swapped: ``[frames]`` int, the limb swapped in that frame (index into `limbs`), -1 for none.
        limbs: names of the swappable limbs (``"arm"``, ``"leg"``): a swap trades the left one's labels with the
            right one's.
        occluded: ``[frames, keypoints]`` bool, behind the torso (indexed by the clean keypoint, before swaps).
        outlier: ``[frames, keypoints]`` bool, moved to a random place (by label).
        dropped: ``[frames, keypoints]`` bool, made missing by dropout (by label).
        error: ``[frames, keypoints, 2]`` the pixel noise added to each clean keypoint, Gaussian and drift (before
            swaps).
    """

    source: np.ndarray
    swapped: np.ndarray
    limb_swapped: np.ndarray
    limbs: tuple[str, ...]
    occluded: np.ndarray
    outlier: np.ndarray
    dropped: np.ndarray
    error: np.ndarray


def limb_groups(keypoints: tuple[str, ...]) -> list[tuple[str, list[tuple[int, int]]]]:
    """The layout's limbs as ``(name, [(left index, right index), ...])`` pairs: arms first, then legs."""
    out = []
    for limb, parts in (("arm", _ARM), ("leg", _LEG)):
        pairs = []
        for i, k in enumerate(keypoints):
            m = re.match(r"^left_(.+)$", k)
            if m and m.group(1) in parts and f"right_{m.group(1)}" in keypoints:
                pairs.append((i, keypoints.index(f"right_{m.group(1)}")))
        if pairs:
            out.append((limb, pairs))
    return out


def torso_occlusion(track: Track2D, depth: np.ndarray, points_cam: np.ndarray | None = None) -> np.ndarray:
    """``[frames, keypoints]`` True where a keypoint is behind the torso (see the module docstring).

    Args:
        track: the clean track (image positions).
        depth: ``[frames, keypoints]`` camera depth of each keypoint, or, through ``points_cam``, the full camera
            coordinates ``[frames, keypoints, 3]`` (better: the exact ray-plane test).
    """
    names = track.layout.keypoints
    corner_names = ("left_shoulder", "right_shoulder", "right_hip", "left_hip")
    if not all(n in names for n in corner_names):
        return np.zeros(track.xy.shape[:2], dtype=bool)
    corners = [names.index(n) for n in corner_names]
    quad = track.xy[:, corners]  # [frames, 4, 2]
    centre = quad.mean(axis=1, keepdims=True)
    quad = centre + 1.1 * (quad - centre)
    inside = np.ones(track.xy.shape[:2], dtype=bool)
    # a convex quadrilateral: the point is on the same side of every edge (either orientation)
    signs = []
    for e in range(4):
        a, b = quad[:, e], quad[:, (e + 1) % 4]
        edge = b - a
        rel = track.xy - a[:, None]
        signs.append(edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0])
    s = np.stack(signs)
    with np.errstate(invalid="ignore"):
        inside = np.all(s > 0, axis=0) | np.all(s < 0, axis=0)
    if points_cam is not None:
        c = points_cam[:, corners]  # [frames, 4, 3]
        normal = np.cross(c[:, 2] - c[:, 0], c[:, 3] - c[:, 1])
        mid = c.mean(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.einsum("fi,fi->f", normal, mid)[:, None] / np.einsum("fi,fki->fk", normal, points_cam)
            behind = (t > 0) & (t < 0.98)
    else:
        corner_depth = depth[:, corners].mean(axis=1, keepdims=True)
        with np.errstate(invalid="ignore"):
            behind = depth > corner_depth * 1.02
    out = inside & behind
    out[:, corners] = False
    return out & np.isfinite(track.xy[..., 0])


def _drift(frames: int, keypoints: int, sigma: float, frames_correlated: float, seed: int) -> np.ndarray:
    """``[frames, keypoints, 2]`` px: per keypoint and axis a stationary first-order autoregression of std ``sigma``
    whose lag-1 correlation is ``exp(-1 / frames_correlated)``."""
    rng = np.random.default_rng([seed, 1])
    a = float(np.exp(-1.0 / frames_correlated))
    shocks = rng.standard_normal((frames, keypoints, 2)) * (sigma * np.sqrt(1.0 - a * a))
    out = np.empty_like(shocks)
    out[0] = rng.standard_normal((keypoints, 2)) * sigma  # the stationary start
    for t in range(1, frames):
        out[t] = a * out[t - 1] + shocks[t]
    return out


def add_noise(
    track: Track2D, config: NoiseConfig, *, depth: np.ndarray | None = None, points_cam: np.ndarray | None = None
) -> tuple[Track2D, NoiseTruth]:
    """A noisy copy of a clean ``track`` and the record of the noise (see the module docstring).

    Args:
        track: clean keypoints ``[frames, keypoints, 2]``.
        config: the noise settings.
        depth: ``[frames, keypoints]`` camera depths for self-occlusion; or ``points_cam [frames, keypoints, 3]``
            camera-frame positions (preferred). Without either, no keypoint is occluded.
    """
    rng = np.random.default_rng(config.seed)
    frames, k = track.xy.shape[:2]
    present = np.isfinite(track.xy[..., 0])
    xy = track.xy.copy()
    score = np.where(present, 1.0, np.nan)
    if config.occlusion and (depth is not None or points_cam is not None):
        d = points_cam[..., 2] if depth is None else depth
        occluded = torso_occlusion(track, d, points_cam)
    else:
        occluded = np.zeros((frames, k), dtype=bool)
    sigma = np.where(occluded, 2.0, 1.0) * config.pixel_sigma
    error = rng.standard_normal((frames, k, 2)) * sigma[..., None]
    xy = xy + error
    if config.pixel_sigma > 0:
        e = np.linalg.norm(error, axis=-1)
        score = np.exp(-0.5 * (e / (3.0 * config.pixel_sigma)) ** 2) * rng.uniform(0.85, 1.0, (frames, k))
    if config.drift_sigma > 0:
        drift = _drift(frames, k, config.drift_sigma, config.drift_seconds * track.fps, config.seed)
        xy = xy + drift
        error = error + drift
    occ_score = rng.uniform(0.1, 0.4, (frames, k))
    score = np.where(occluded, np.minimum(score, occ_score), score)
    score = np.where(present, score, np.nan)
    source = np.broadcast_to(np.arange(k), (frames, k)).copy()
    swapped = rng.random(frames) < config.swaps
    source[swapped] = source[swapped][:, track.layout.flip_permutation]
    limbs = limb_groups(track.layout.keypoints)
    limb_pick = rng.integers(0, max(len(limbs), 1), frames)
    limb_swapped = np.where((rng.random(frames) < config.limb_swaps) & bool(limbs), limb_pick, -1)
    limb_names = tuple(name for name, _ in limbs)
    for f in np.nonzero(limb_swapped >= 0)[0]:
        _, pairs = limbs[limb_swapped[f]]
        for a, b in pairs:
            source[f, a], source[f, b] = source[f, b], source[f, a]
    rows = np.arange(frames)[:, None]
    xy, score = xy[rows, source], score[rows, source]
    present = np.isfinite(xy[..., 0])
    outlier = present & (rng.random((frames, k)) < config.outliers)
    random_xy = rng.uniform(0.0, 1.0, (frames, k, 2)) * np.array([track.width, track.height])
    xy = np.where(outlier[..., None], random_xy, xy)
    score = np.where(outlier, rng.uniform(0.05, 0.45, (frames, k)), score)
    dropped = present & (rng.random((frames, k)) < config.dropout)
    xy[dropped] = np.nan
    score[dropped] = np.nan
    truth = NoiseTruth(
        source=source,
        swapped=swapped,
        limb_swapped=limb_swapped,
        limbs=limb_names,
        occluded=occluded,
        outlier=outlier,
        dropped=dropped,
        error=error,
    )
    return replace(track, xy=xy, score=np.clip(score, 0.0, 1.0)), truth
