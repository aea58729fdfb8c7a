"""What the fit fits: the track cleaned, low-passed and weighed, on the model's keypoints.

Stages (`prepare`): clean the track (`solver.preprocess`: left/right swaps undone, low scores dropped); low-pass it
with a zero-phase Butterworth filter (`FitConfig.prefilter_hz`), measuring on the way the keypoint noise (what the
filter removed, px per axis); weigh the reprojection term by that noise (`FitConfig.noise_weighting`: a clean track
counts more against the priors, a noisy one less) and the whole-sequence solve's acceleration penalty
(`FitConfig.accel_noise_weighting`). Pixels throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from capture import Track2D

from .config import FitConfig
from .errors import SolverError
from .model import BodyModel
from .preprocess import Cleaned, clean_for_fit

REFERENCE_NOISE_PX = 2.0  # keypoint noise (px per axis) the priors' and FitConfig.accel_scale's weights are set for
# the range of the acceleration penalty's noise gain (`FitConfig.accel_noise_weighting`): down to a 256th on clean
# tracks (an acceleration scale 16 times as large), up to 9 times at 4.2 px and more
ACCEL_GAIN_RANGE = (1.0 / 256.0, 9.0)
DATA_GAIN_RANGE = (1.0 / 9.0, 16.0)
TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")


@dataclass(frozen=True, eq=False)
class Prepared:
    """A track made ready for the solves.

    Attributes:
        cleaned: the cleaned track (`solver.preprocess.Cleaned`, every keypoint of the layout).
        fit_xy: ``[frames, keypoints, 2]`` the cleaned keypoints low-passed (NaN where missing), every keypoint.
        xy: ``[frames, n, 2]`` the model's mapped keypoints of ``fit_xy`` (0 where missing).
        w: ``[frames, n]`` their weights (0 = unused); w_fit: the same times ``gain``.
        usable: ``[frames]`` frames with at least `FitConfig.min_keypoints` weighted keypoints (the others are
            bridged by the solves around them); torso: ``[frames]`` usable frames that see both shoulders and hips.
        noise_px: the measured keypoint noise, px per axis; gain: the reprojection term's weight from it;
            accel_gain: the acceleration penalty's.
    """

    cleaned: Cleaned
    fit_xy: np.ndarray
    xy: np.ndarray
    w: np.ndarray
    w_fit: np.ndarray
    usable: np.ndarray
    torso: np.ndarray
    noise_px: float
    gain: float
    accel_gain: float

    @property
    def w_track(self) -> np.ndarray:
        """``w_fit`` with unusable frames at 0 ``[frames, n]``."""
        return np.where(self.usable[:, None], self.w_fit, 0.0)


def noise_level(residual: np.ndarray, weight: np.ndarray, cutoff_ratio: float) -> float:
    """Robust per-axis standard deviation (px) of white keypoint noise from what a low-pass of relative cutoff
    ``cutoff_ratio`` (cutoff / fps) removed: ``residual [frames, keypoints, 2]``, used where ``weight > 0``."""
    d = residual[(weight > 0) & np.all(np.isfinite(residual), axis=-1)].reshape(-1)
    if d.size < 20:
        return REFERENCE_NOISE_PX
    kept = max(1.0 - 2.0 * cutoff_ratio, 0.1)  # share of white noise power above the cutoff
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(kept))


def prepare(track: Track2D, model: BodyModel, config: FitConfig) -> Prepared:
    """The track ready for the solves (see the module docstring); SolverError when no frame can be fitted."""
    cleaned = clean_for_fit(track, config)
    fit_xy = cleaned.xy
    if config.prefilter_hz > 0 and track.fps > 2.5 * config.prefilter_hz and track.num_frames >= 16:
        from capture.filtering import butterworth

        score = np.where(cleaned.weight > 0, cleaned.weight, np.nan)
        smooth = butterworth(replace(track, xy=cleaned.xy, score=score), cutoff_hz=config.prefilter_hz)
        fit_xy = np.where(np.isfinite(cleaned.xy), smooth.xy, np.nan)
        noise_px = noise_level(cleaned.xy - smooth.xy, cleaned.weight, config.prefilter_hz / track.fps)
    else:
        noise_px = REFERENCE_NOISE_PX
    kp = model.kp_index
    w = cleaned.weight[:, kp]
    # the reprojection term in units of the measured noise (MAP weighting): relative to the priors, limits and
    # temporal terms (set for REFERENCE_NOISE_PX), a clean track counts more and a noisy one less
    gain = float(np.clip((REFERENCE_NOISE_PX / max(noise_px, 1e-9)) ** config.noise_weighting, *DATA_GAIN_RANGE))
    # the whole-sequence solve's acceleration prior, weighed by the noise (more steeply than MAP would)
    accel_gain = float(np.clip((noise_px / REFERENCE_NOISE_PX) ** config.accel_noise_weighting, *ACCEL_GAIN_RANGE))
    usable = np.sum(w > 0, axis=1) >= config.min_keypoints
    torso = usable & np.all(cleaned.weight[:, [track.layout.index(k) for k in TORSO]] > 0, axis=1)
    if not np.any(torso):
        raise SolverError(
            "no frame has enough keypoints to fit (needs both shoulders and hips and at least "
            f"{config.min_keypoints} keypoints with score >= {config.min_score}); check the keypoint file's scores"
        )
    return Prepared(cleaned, fit_xy, np.nan_to_num(fit_xy[:, kp]), w, w * gain, usable, torso, noise_px, gain,
                    accel_gain)  # fmt: skip
