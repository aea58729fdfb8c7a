"""`lift`: a track's 2D keypoints -> the learned prior's 3D keypoints per frame, with their uncertainty.

Every frame is predicted from its own window of `NetworkConfig.frames` frames centred on it (the clip's ends padded
with its first and last frames), normalised as `solver.prior.features` says. Windows are run in batches of
`BATCH` (one compiled program whatever the clip's length).

Output frame: the camera's (OpenCV axes: x right, y down, z forward), relative to the mid-hip, in body scales
(`solver.prior.features.body_scale`: the torso plus a leg, about 0.8 of the stature); only directions and ratios of
lengths are meant to be used.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from capture import COCO17

from .features import K, normalised, window_features, windows
from .weights import DEFAULT, shipped

if TYPE_CHECKING:
    from .network import Lifter

BATCH = 256


@dataclass(frozen=True)
class Lifted:
    """The prior's prediction for each frame of a track.

    Attributes:
        points: ``[frames, 17, 3]`` COCO-17 keypoints in the camera frame, relative to the mid-hip, body scales.
        sigma: ``[frames, 17]`` the predicted standard deviation of each keypoint's error per axis, body scales.
    """

    points: np.ndarray
    sigma: np.ndarray


def _apply(model: Lifter, x: Any) -> Any:
    import jax

    return jax.vmap(model)(x)


@lru_cache(maxsize=1)
def _jitted() -> Any:
    import equinox as eqx

    return eqx.filter_jit(_apply)


def apply(model: Lifter, x: np.ndarray) -> Any:
    """The network's outputs ``[n, OUTPUTS]`` for windows ``x [n, frames, FEATURES]`` (compiled once per shape)."""
    return _jitted()(model, x)


def _run(model: Lifter, x: np.ndarray) -> np.ndarray:
    """`apply` in batches of `BATCH` windows (the last padded), as a numpy array."""
    outs = []
    for s in range(0, x.shape[0], BATCH):
        chunk = x[s : s + BATCH]
        pad = BATCH - chunk.shape[0]
        if pad:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], pad, axis=0)])
        outs.append(np.asarray(apply(model, chunk))[: BATCH - pad])
    return np.concatenate(outs) if outs else np.zeros((0, 4 * K), np.float32)


def lift(
    xy: np.ndarray,
    valid: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    weights: Path = DEFAULT,
) -> Lifted:
    """The prior's 3D for every frame of COCO-17 keypoints ``xy [frames, 17, 2]`` (pixels) seen where ``valid
    [frames, 17]``, through a pinhole camera of focal lengths ``fx``, ``fy`` and principal point ``cx``, ``cy``
    (pixels; undistorted keypoints). SolverError when the weights are missing or corrupt."""
    from .network import split_output

    model, meta = shipped(str(weights))
    frames = int(3 ** meta["network"]["levels"])
    n = xy.shape[0]
    if n == 0:
        return Lifted(np.zeros((0, K, 3)), np.zeros((0, K)))
    valid = np.asarray(valid, dtype=bool) & np.all(np.isfinite(xy), axis=-1)
    xy_n = normalised(np.where(valid[..., None], xy, 0.0), fx, fy, cx, cy)
    # the clip and its mirror image (x -> -x, left and right swapped), both lifted, the mirror's answer mirrored
    # back, the two averaged (the test-time flip of VideoPose3D: the network's left-right bias cancels)
    perm = COCO17.flip_permutation
    mirror = np.array([-1.0, 1.0])
    feats = np.concatenate([
        window_features(windows(xy_n, frames), windows(valid, frames)),
        window_features(windows(xy_n[:, perm] * mirror, frames), windows(valid[:, perm], frames)),
    ])  # fmt: skip
    pos, log_sigma = (np.asarray(a, dtype=np.float64) for a in split_output(_run(model, feats)))
    pos_m = pos[n:, perm] * np.array([-1.0, 1.0, 1.0])
    sigma, sigma_m = np.exp(log_sigma[:n]), np.exp(log_sigma[n:, perm])
    mean = 0.5 * (pos[:n] + pos_m)
    # the average's spread: the two predictions' own (they come from one network: as correlated, their mean) and
    # half their disagreement, per axis
    spread = np.sqrt((0.5 * (sigma + sigma_m)) ** 2 + np.sum((pos[:n] - pos_m) ** 2, axis=-1) / 12.0)
    return Lifted(mean, spread)
