"""The subject's segment lengths as the learned prior sees them: per frame from its 3D, the median over the frames
it is most sure of.

`solver.prior.lift` predicts each frame's COCO-17 keypoints in body scales with a standard deviation per keypoint;
a segment's length is measured in every frame where both of its points were seen, and its median taken over the
frames whose predicted spread of that segment is at most the median spread (the more confident half). Units: body
scales (mid-hip to mid-shoulder plus the leg; `solver.proportions.body_scale_of`).
"""

from __future__ import annotations

import numpy as np

from capture import Camera, Track2D

from .proportions import LIMBS, point_lengths

MIN_FRAMES = 3  # a segment seen confidently in fewer frames is left out (the caller keeps the built-in one)


def _segment_points(name: str) -> list[str]:
    if name in LIMBS:
        a, b = LIMBS[name]
        return [f"{s}_{p}" for s in ("left", "right") for p in (a, b)]
    return {"hips": ["left_hip", "right_hip"], "shoulders": ["left_shoulder", "right_shoulder"],
            "spine": ["left_shoulder", "right_shoulder", "left_hip", "right_hip"],
            "neck": ["nose", "left_shoulder", "right_shoulder"]}[name]  # fmt: skip


def prior_lengths(track: Track2D, camera: Camera, min_score: float = 0.3) -> dict[str, float]:
    """Segment lengths in body scales (module docstring) from ``track``'s keypoints seen through ``camera``'s
    intrinsics; empty when the layout lacks COCO-17's body points. SolverError when the prior's weights are
    missing or corrupt."""
    from .prior import lift
    from .prior.features import KEYPOINTS, coco17_from

    coco = coco17_from(track.layout)
    if np.any(coco[5:] < 0):
        return {}
    at = np.maximum(coco, 0)
    xy = track.xy[:, at]
    score = np.nan_to_num(track.score[:, at])
    seen = (coco >= 0)[None, :] & (score >= min_score) & np.all(np.isfinite(xy), axis=-1)
    lifted = lift(np.nan_to_num(xy), seen, camera.fx, camera.fy, camera.cx, camera.cy)
    index = {k: i for i, k in enumerate(KEYPOINTS)}
    per_frame = point_lengths({k: lifted.points[:, i] for k, i in index.items()}, reduce="none")
    out = {}
    for name, values in per_frame.items():
        keys = [index[k] for k in _segment_points(name)]
        ok = np.all(seen[:, keys], axis=1) & np.isfinite(values)
        spread = np.sqrt(np.sum(lifted.sigma[:, keys] ** 2, axis=1))
        if ok.sum() < MIN_FRAMES:
            continue
        sure = ok & (spread <= np.median(spread[ok]))
        out[name] = float(np.median(values[sure]))
    return out
