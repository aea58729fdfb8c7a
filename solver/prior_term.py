"""The learned prior as the objective's direction targets: per frame and prior bone, a unit direction and a weight.

The prior (`solver.prior.lift`) sees the track's COCO-17 keypoints through the fit's camera and predicts each frame's
3D in the camera's frame with a standard deviation per keypoint; each of the model's prior bones
(`solver.prior.bones`) gets that prediction's direction, turned into the world frame of the fit, and a weight of
`FitConfig.learned_prior_weight` over its predicted angular variance (radians^2, floored at
`MIN_PRIOR_SIGMA_RAD`^2): the objective (`solver.objective`) pulls the fitted direction toward it.

The whole-sequence solve weighs the prior once more by how well the skeleton explains the track (`residual_gain`):
the per-frame solutions' reprojection error (its robust spread, px per axis) against the noise the prefilter
measured (at least `REFERENCE_NOISE_PX`, what the weights are set for). Where the error is larger than the noise,
the keypoints hold errors that white noise does not explain (a detector's slow drift, surface landmarks against
joint centres, bone lengths that are not the subject's), and the data's variance is that error's, not the noise's:
the prior's pull grows by the ratio of the two variances (clipped to `RESIDUAL_GAIN_RANGE`). Tracks that the
skeleton explains to within their noise (every clean or white-noise capture) keep the prior's weight as it is.

A learned detector's error has a slow part too (`FitConfig.slow_error`, a fraction of the body's size in the image,
`slow_error_px`): it lingers over many frames, so the prefilter's noise misses it and the per-frame fits absorb it as
depth rather than show it as a residual. Its variance adds to the data's in every stage (`slow_gain`: the prior's
pull grows by ``1 + slow^2 / noise^2``) and to the residual's in the whole-sequence solve.
"""

from __future__ import annotations

import numpy as np

from capture import Camera, Track2D

from .config import FitConfig
from .objective import Objective
from .observations import REFERENCE_NOISE_PX

MIN_PRIOR_SIGMA_RAD = 0.03
RESIDUAL_GAIN_RANGE = (1.0, 16.0)


def prior_directions(
    obj: Objective,
    track: Track2D,
    xy: np.ndarray,
    weight: np.ndarray,
    camera: Camera,
    config: FitConfig,
    gain: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(directions [frames, bones, 3] world frame, weights [frames, bones])`` for ``obj``'s prior bones from the
    cleaned track's keypoints ``xy [frames, keypoints, 2]`` (every keypoint of its layout, NaN where missing) and
    weights ``[frames, keypoints]``; all weights 0 without the prior (`FitConfig.learned_prior_weight` 0, or a
    layout without COCO-17's limbs); ``gain``: the factor on every weight, the slow error's (`slow_gain` of
    `slow_error_px`). SolverError when the prior's weights file is missing or corrupt."""
    from .prior.bones import bone_matrices
    from .prior.features import coco17_from

    n, b = xy.shape[0], obj.num_bones
    coco = coco17_from(track.layout)
    if config.learned_prior_weight <= 0 or b == 0 or np.any(coco[5:] < 0):
        return np.zeros((n, b, 3)), np.zeros((n, b))
    from .prior import lift

    at = np.maximum(coco, 0)
    seen = (coco >= 0)[None, :] & (weight[:, at] > 0) & np.isfinite(xy[:, at, 0])
    lifted = lift(np.nan_to_num(xy[:, at]), seen, camera.fx, camera.fy, camera.cx, camera.cy)
    _, rows, _ = bone_matrices(list(obj.model.joint_map.as_dict()))
    d_cam = np.einsum("bk,fkc->fbc", rows, lifted.points)
    length = np.linalg.norm(d_cam, axis=-1)
    sigma = np.sqrt(np.einsum("bk,fk->fb", rows**2, lifted.sigma**2)) / np.maximum(length, 1e-6)
    unit = (d_cam @ np.asarray(camera.R_cam_world)) / np.maximum(length, 1e-9)[..., None]  # R^T d per direction
    w = config.learned_prior_weight * gain / np.maximum(sigma, MIN_PRIOR_SIGMA_RAD) ** 2
    return unit, np.where(length > 1e-6, w, 0.0)


def slow_error_px(xy: np.ndarray, weight: np.ndarray, config: FitConfig) -> float:
    """`FitConfig.slow_error` in px per axis for the track ``xy [frames, keypoints, 2]`` (px, NaN where missing)
    with weights ``[frames, keypoints]``: the fraction times the body's size in the image, the median over frames of
    the larger side of the weighted keypoints' bounding box (0 without frames of two keypoints or more)."""
    if config.slow_error <= 0:
        return 0.0
    ok = (weight > 0) & np.all(np.isfinite(xy), axis=-1)
    rows = np.sum(ok, axis=1) >= 2
    if not np.any(rows):
        return 0.0
    pts = np.where(ok[..., None], xy, np.nan)[rows]
    side = np.max(np.nanmax(pts, axis=1) - np.nanmin(pts, axis=1), axis=-1)
    return float(config.slow_error * np.median(side))


def slow_gain(noise_px: float, slow_px: float) -> float:
    """The prior's factor in every stage from the slow error (module docstring): the data's variance, the measured
    noise's (at least `REFERENCE_NOISE_PX`) plus the slow error's, over the noise's; clipped to
    `RESIDUAL_GAIN_RANGE`."""
    n2 = max(noise_px, REFERENCE_NOISE_PX) ** 2
    return float(np.clip((n2 + slow_px**2) / n2, *RESIDUAL_GAIN_RANGE))


def residual_gain(
    projected: np.ndarray, xy: np.ndarray, weight: np.ndarray, noise_px: float, slow_px: float = 0.0
) -> float:
    """The whole-sequence solve's factor on the prior's weights (module docstring): ``projected [frames, n, 2]``, the
    per-frame solutions' keypoints in the image, against the cleaned track's ``xy [frames, n, 2]`` (px; NaN where
    missing) where ``weight [frames, n] > 0``; ``noise_px``: the measured noise (px per axis); ``slow_px``: the slow
    error (`slow_error_px`), whose variance adds to the residual's. The residual's spread is read robustly (from
    the median absolute error), so that a few outliers do not count as a misfit of the whole track."""
    e = projected - xy
    ok = (weight > 0) & np.all(np.isfinite(e), axis=-1)
    if not np.any(ok):
        return slow_gain(noise_px, slow_px)
    # the error's spread per axis, robust to outliers (1.4826 x the median absolute error: the RMS of Gaussian
    # errors): a detector's few wild keypoints, which the robust loss already discounts, are not an error the
    # skeleton cannot explain, and must not raise the prior over the whole clip
    spread = 1.4826 * float(np.median(np.abs(e[ok])))
    return float(np.clip((spread**2 + slow_px**2) / max(noise_px, REFERENCE_NOISE_PX) ** 2, *RESIDUAL_GAIN_RANGE))
