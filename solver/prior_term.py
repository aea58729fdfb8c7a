"""The learned prior as the objective's direction targets: per frame and prior bone, a unit direction and a weight.

The prior (`solver.prior.lift`) sees the track's COCO-17 keypoints through the fit's camera and predicts each frame's
3D in the camera's frame with a standard deviation per keypoint; each of the model's prior bones
(`solver.prior.bones`) gets that prediction's direction, turned into the world frame of the fit, and a weight of
`FitConfig.learned_prior_weight` over its predicted angular variance (radians^2, floored at
`MIN_PRIOR_SIGMA_RAD`^2): the objective (`solver.objective`) pulls the fitted direction toward it.
"""

from __future__ import annotations

import numpy as np

from capture import Camera, Track2D

from .config import FitConfig
from .objective import Objective

MIN_PRIOR_SIGMA_RAD = 0.03


def prior_directions(
    obj: Objective, track: Track2D, xy: np.ndarray, weight: np.ndarray, camera: Camera, config: FitConfig
) -> tuple[np.ndarray, np.ndarray]:
    """``(directions [frames, bones, 3] world frame, weights [frames, bones])`` for ``obj``'s prior bones from the
    cleaned track's keypoints ``xy [frames, keypoints, 2]`` (every keypoint of its layout, NaN where missing) and
    weights ``[frames, keypoints]``; all weights 0 without the prior (`FitConfig.learned_prior_weight` 0, or a
    layout without COCO-17's limbs). SolverError when the prior's weights file is missing or corrupt."""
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
    w = config.learned_prior_weight / np.maximum(sigma, MIN_PRIOR_SIGMA_RAD) ** 2
    return unit, np.where(length > 1e-6, w, 0.0)
