"""`FitDiagnostics`: what the fit saw and did, per frame and keypoint (pixels; flags by name)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from capture import Camera, Track2D

    from .model import BodyModel
    from .observations import Prepared

POOR_FIT_RATIO = 3.0  # a frame's RMS reprojection error above this many times the sequence's median is poor ...
POOR_FIT_MIN_PX = 8.0  # ... and above this many pixels


@dataclass(frozen=True)
class FitDiagnostics:
    """What the fit saw and did, per frame and keypoint.

    Attributes:
        keypoints: layout keypoint names ``[keypoints]``.
        reprojection_px: reprojection error of each mapped keypoint ``[frames, keypoints]`` (NaN: unmapped/missing).
        weight: weight used ``[frames, keypoints]``.
        flags: per frame, a tuple of flag names: ``swap_fixed``, ``limb_swap_fixed``, ``bridged`` (too few
            keypoints: filled from the neighbours), ``poor_fit`` (reprojection error far above the sequence's),
            ``not_converged`` (without the temporal stage, ``--smooth 0``: the frame's per-frame solve, which is
            then the output, stopped at its step cap before converging; with it the sequence solve gives every
            frame, and the per-frame solves' step caps, reached on most frames, say nothing about the result).
        focal_px: focal length used; focal_estimated: True when it was estimated from the track; focal_typical: True
            when it was to be estimated but the keypoints did not fix it, so a typical camera's was used
            (`solver.focal.TYPICAL_FOV_DEG`): pass the camera's field of view or focal length instead.
        rmse_px: RMS reprojection error over weighted keypoints.
        timings: seconds per stage.
        noise_px: the keypoint noise measured on the track (px per axis; what the 2D prefilter removed);
            data_gain: the weight the reprojection term got from it (`FitConfig.noise_weighting`); accel_gain: the
            weight the whole-sequence solve's acceleration term got from it (`FitConfig.accel_noise_weighting`);
            prior_gain: the factor on the learned prior's weights in the whole-sequence solve, from the detector's
            slow error (`FitConfig.slow_error`) and how far the per-frame solutions' reprojection error exceeds
            that noise (`solver.prior_term.residual_gain`; 1: neither).
        contact_share: share of frame pairs and ankles the whole-sequence solve held still (`solver.contacts`:
            where the ankle keypoint stands still in the image).
        planted: per held keypoint (``left_ankle``, or ``left_heel`` and ``left_big_toe`` where the layout has
            them; `solver.contacts.contact_points`), the frames where it was held planted
            ``[frames]`` bool (in a held pair with the frame before or after): the stance phases; empty when none.
    """

    keypoints: tuple[str, ...]
    reprojection_px: np.ndarray
    weight: np.ndarray
    flags: tuple[tuple[str, ...], ...]
    focal_px: float
    focal_estimated: bool
    rmse_px: float
    timings: dict[str, float] = field(default_factory=dict)
    noise_px: float = float("nan")
    data_gain: float = 1.0
    accel_gain: float = 1.0
    prior_gain: float = 1.0
    focal_typical: bool = False
    contact_share: float = 0.0
    planted: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def flagged_share(self) -> float:
        """Share of frames with at least one flag."""
        return float(np.mean([bool(f) for f in self.flags])) if self.flags else 0.0

    def to_json(self) -> dict[str, Any]:
        def clean(a: np.ndarray) -> list[list[float | None]]:
            return [[None if not np.isfinite(v) else round(float(v), 3) for v in row] for row in a]

        return {
            "keypoints": list(self.keypoints),
            "rmse_px": self.rmse_px,
            "focal_px": self.focal_px,
            "focal_estimated": self.focal_estimated,
            "focal_typical": self.focal_typical,
            "flagged_share": self.flagged_share,
            "noise_px": None if not np.isfinite(self.noise_px) else round(self.noise_px, 3),
            "data_gain": round(self.data_gain, 3),
            "accel_gain": round(self.accel_gain, 3),
            "prior_gain": round(self.prior_gain, 3),
            "contact_share": round(self.contact_share, 3),
            "planted": {k: frame_runs(v) for k, v in self.planted.items()},
            "flags": {str(t): list(f) for t, f in enumerate(self.flags) if f},
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
            "reprojection_px": clean(self.reprojection_px),
            "weight": clean(self.weight),
        }


def frame_runs(mask: np.ndarray) -> list[list[int]]:
    """The runs of True in ``mask [frames]`` as ``[first, last]`` frame indices (inclusive), in order."""
    m = np.r_[False, np.asarray(mask, dtype=bool), False].astype(np.int8)
    starts, stops = np.nonzero(np.diff(m) == 1)[0], np.nonzero(np.diff(m) == -1)[0]
    return [[int(a), int(b) - 1] for a, b in zip(starts, stops, strict=True)]


def build_diagnostics(
    track: Track2D,
    model: BodyModel,
    prep: Prepared,
    errors: np.ndarray,
    converged: np.ndarray,
    camera: Camera,
    timings: dict[str, float],
    *,
    planted: dict[str, np.ndarray],
    contact_share: float,
    focal_estimated: bool,
    focal_typical: bool,
    prior_gain: float = 1.0,
) -> FitDiagnostics:
    """The diagnostics of a fit: ``errors [frames, n]`` the fitted keypoints' distances to the cleaned track's (px;
    the model's mapped keypoints), ``converged [frames]`` whether each frame's kept per-frame solve converged;
    the rest as `FitDiagnostics` names them."""
    w = prep.w
    n_frames = track.num_frames
    reproj = np.full((n_frames, track.num_keypoints), np.nan)
    weight = np.zeros((n_frames, track.num_keypoints))
    reproj[:, model.kp_index] = np.where(w > 0, errors, np.nan)
    weight[:, model.kp_index] = w
    rmse = float(np.sqrt(np.nansum(np.where(w > 0, errors, 0.0) ** 2) / max(np.sum(w > 0), 1)))
    with np.errstate(invalid="ignore"):
        frame_rms = np.sqrt(np.nanmean(np.where(w > 0, errors, np.nan) ** 2, axis=1))
    median_rms = float(np.nanmedian(frame_rms)) if np.any(np.isfinite(frame_rms)) else 0.0
    poor = np.isfinite(frame_rms) & (frame_rms > max(POOR_FIT_RATIO * median_rms, POOR_FIT_MIN_PX))
    named = (
        ("swap_fixed", prep.cleaned.swapped),
        ("limb_swap_fixed", prep.cleaned.limb_swapped),
        ("bridged", ~prep.usable),
        ("poor_fit", poor),
        ("not_converged", prep.usable & ~np.asarray(converged, dtype=bool)),
    )
    flags = tuple(tuple(name for name, mask in named if mask[t]) for t in range(n_frames))
    return FitDiagnostics(
        keypoints=track.layout.keypoints,
        reprojection_px=reproj,
        weight=weight,
        flags=flags,
        focal_px=float(camera.fx),
        focal_estimated=focal_estimated,
        focal_typical=focal_typical,
        rmse_px=rmse,
        timings=timings,
        noise_px=prep.noise_px,
        data_gain=prep.gain,
        accel_gain=prep.accel_gain,
        prior_gain=prior_gain,
        contact_share=contact_share,
        planted=planted,
    )
