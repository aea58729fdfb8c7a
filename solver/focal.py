"""Focal length from the track itself, when no camera is given.

With the skeleton's bone lengths known, the image size of the body fixes depth only together with the focal length;
what separates them is perspective: the relative depth of body parts changes their relative image scale. So the
focal length is chosen for the whole sequence (never per frame), by the summed cost of fits of up to `SAMPLES`
frames spread over the sequence:

1. the facing: the sample frames solved from the eight facings of the multi-start at the middle field of view
   (`MIDDLE_FOV_DEG`); the best start of each frame is kept;
2. a grid of `CANDIDATES` fields of view across the image's long side (`FOV_RANGE_DEG`, log-spaced; a portrait
   video's horizontal field of view is its narrow one, so the range is not horizontal): every sample frame solved
   again for every candidate from its kept solution, moved along its viewing ray so that it keeps its image size
   (root position scaled by f / f_middle, the camera sitting at the origin), all (candidate, frame) pairs in one
   batch with a camera per frame;
3. a parabola (in log field of view) through the cheapest candidate and its two neighbours gives the estimate.
   When the cheapest is one of the range's ends, the keypoints do not fix the focal length and the camera gets
   `TYPICAL_FOV_DEG` instead, flagged (`FocalEstimate.typical`).

Two solves per sample frame instead of eight starts per candidate: about a quarter of a grid search with the full
multi-start at every candidate. The samples are keyframes of the fit (the fit passes its keyframes as
``candidates``), and the fit solves them once more at the estimate from the facing kept in step 1
(`FocalEstimate.x`), one solve each instead of eight.

How well it works depends on the motion: perspective shows in the relative image scale of body parts at different
depths, so motion toward and away from the camera (walking, turning) fixes the focal length, and motion in the
image plane (jumping jacks, arm raises, a golf swing seen from the front) barely does (`benchmarks/accuracy/focal.py`
measures it): pass ``--fov`` or ``--focal`` when the camera is known.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from capture import Camera

SAMPLES = 16  # = fit.KEY_BATCH: the facing search is one batch
CANDIDATES = 8  # SAMPLES * CANDIDATES = solve.REFINE_BATCH: the grid is one batched solve
FOV_RANGE_DEG = (25.0, 110.0)  # degrees across the long side: from a short telephoto to a wide action camera
MIDDLE_FOV_DEG = float(np.sqrt(FOV_RANGE_DEG[0] * FOV_RANGE_DEG[1]))
# degrees across the long side when the keypoints do not fix the focal length: about a phone's main camera filming
# video (26-28 mm equivalent, cropped for stabilisation)
TYPICAL_FOV_DEG = 60.0


@dataclass(frozen=True)
class FocalEstimate:
    """The camera with the estimated focal length; ``typical``: the keypoints did not fix the focal length and the
    camera has `TYPICAL_FOV_DEG`. ``frames [samples]``, ``x [samples, dim]`` and ``r [samples, 3, 3]``: the sample
    frames and their best facing's solution at the middle field of view (focal length ``middle_fx``; root increment
    folded into ``r``), which the fit re-solves at the estimate instead of trying every facing again there."""

    camera: Camera
    typical: bool = False
    frames: np.ndarray | None = None
    x: np.ndarray | None = None
    r: np.ndarray | None = None
    middle_fx: float = 0.0


def _focal_for_fov(span: int, fov_deg: np.ndarray | float) -> np.ndarray:
    """Focal length in px for a field of view in degrees across ``span`` pixels."""
    return 0.5 * span / np.tan(np.radians(fov_deg) / 2)


def _grid_costs(
    solves: Any,
    camera: Camera,
    focals: np.ndarray,
    x: np.ndarray,
    r: np.ndarray,
    obs: Any,
) -> np.ndarray:
    """Every sample frame (observations ``obs``) solved at every candidate focal length (one batched solve): the
    summed cost over the sample frames per candidate ``[CANDIDATES]``."""
    import jax
    import jax.numpy as jnp

    from .objective_inputs import camera_arrays, tile_camera

    f0 = camera.fx
    x0 = np.repeat(x[None], focals.size, axis=0)  # [candidates, samples, dim]
    x0[..., :3] *= (focals / f0)[:, None, None]  # along the viewing rays: the same image size at focal f
    n = focals.size * SAMPLES
    per_lane = np.repeat(focals, SAMPLES).astype(np.float32)  # [n]: the candidate of each (candidate, frame) pair
    cams = replace(tile_camera(camera_arrays(camera), n), f=jnp.asarray(np.stack([per_lane, per_lane], axis=1)))
    lanes = np.tile(np.arange(SAMPLES), focals.size)
    _, costs, _ = solves.independent(
        jnp.asarray(x0.reshape(n, -1), jnp.float32),
        jnp.asarray(np.tile(r, (focals.size, 1, 1)), jnp.float32),
        jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), obs[lanes]),
        jnp.zeros(x.shape[1], jnp.float32),
        cams,
        jnp.asarray(1.0, jnp.float32),
    )
    return np.asarray(costs, dtype=np.float64).reshape(focals.size, SAMPLES).sum(axis=1)


def estimate_focal(
    solves: Any,
    model: Any,
    camera: Camera,
    obs: Any,
    torso_xy: np.ndarray,
    candidates: np.ndarray,
    dim: int,
) -> FocalEstimate:
    """The camera with its focal length (fx = fy) estimated (principal point at the image centre).

    Args: ``obs`` the observations of every frame (`solver.objective_inputs.Observed`); ``torso_xy [frames, 4, 2]`` the
    shoulders and hips; ``candidates``: the frames to sample from (indices, sorted; the fit passes its keyframes, so
    that the samples are keyframes). The camera must sit at the world origin (the fit's provisional extrinsics).
    """
    frames = candidates[np.linspace(0, candidates.size - 1, min(SAMPLES, candidates.size)).round().astype(int)]
    frames = np.concatenate([frames, np.full(SAMPLES - frames.size, frames[-1])])  # short tracks: the last repeated
    sample = obs[frames]
    long_side = max(camera.width, camera.height)
    middle = replace(camera, fx=float(_focal_for_fov(long_side, MIDDLE_FOV_DEG)))
    middle = replace(middle, fy=middle.fx)
    from .keyframes import best_of_starts

    x, r = best_of_starts(solves, model, middle, sample, torso_xy[frames], dim)

    log_range = np.log(FOV_RANGE_DEG)
    grid = np.linspace(log_range[0], log_range[1], CANDIDATES)  # log field of view across the long side
    focals = _focal_for_fov(long_side, np.exp(grid))
    costs = _grid_costs(solves, middle, focals, x, r, sample)
    k = int(np.argmin(costs))
    typical = k in (0, CANDIDATES - 1)
    if typical:
        best = float(np.log(TYPICAL_FOV_DEG))
    else:
        best = float(grid[k])
        a, b, _ = np.polyfit(grid[k - 1 : k + 2], costs[k - 1 : k + 2], 2)  # the cheapest and its neighbours
        if a > 0 and grid[k - 1] <= -b / (2 * a) <= grid[k + 1]:
            best = float(-b / (2 * a))
    f = float(_focal_for_fov(long_side, np.exp(best)))
    return FocalEstimate(replace(camera, fx=f, fy=f), typical, frames, x, r, middle.fx)
