"""Focal length from the track itself, when no camera is given.

With the skeleton's bone lengths known, the image size of the body fixes depth only together with the focal length;
what separates them is perspective: the relative depth of body parts changes their relative image scale. So the
focal length is chosen for the whole sequence (never per frame), by the summed cost of fits of up to `SAMPLES`
frames spread over the sequence:

1. the facing: the sample frames solved from the eight facings of the multi-start at the middle field of view
   (`MIDDLE_FOV_DEG`); the best start of each frame is kept;
2. a coarse grid of `CANDIDATES` horizontal fields of view (25 to 110 degrees, log-spaced): every sample frame solved
   again for every candidate from its kept solution, moved along its viewing ray so that it keeps its image size
   (root position scaled by f / f_middle, the camera sitting at the origin), all (candidate, frame) pairs in one
   batch with a camera per frame;
3. a fine grid of `CANDIDATES` fields of view between the coarse grid's neighbours of its best one, solved the same
   way; a least-squares parabola (in log field of view) through the fine costs gives the estimate.

Two solves per sample frame and candidate grid instead of eight starts per candidate: this costs about a quarter
of a grid search with the full multi-start at every candidate. The fine grid's solutions at the candidate nearest
the estimate (moved along the viewing rays to the estimated focal length) come back with it: the fit takes them as
its keyframes where the keyframes are sample frames, instead of solving those frames from eight facings again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from bvh.rotations import axis_angle_to_matrix
from capture import Camera

SAMPLES = 16  # = fit.KEY_BATCH: the facing search is one batch
CANDIDATES = 8  # SAMPLES * CANDIDATES = solve.REFINE_BATCH: one batched solve per grid
FOV_RANGE_DEG = (25.0, 110.0)
MIDDLE_FOV_DEG = float(np.sqrt(FOV_RANGE_DEG[0] * FOV_RANGE_DEG[1]))


@dataclass(frozen=True)
class FocalEstimate:
    """The camera with the estimated focal length, and the sample frames' solutions at it: ``frames [samples]``
    (indices into the track; a short track repeats its last frame), ``x [samples, dim]`` (zero root increment) and
    ``r_root [samples, 3, 3]``, as `solver.fit.best_of_starts` returns them."""

    camera: Camera
    frames: np.ndarray
    x: np.ndarray
    r_root: np.ndarray


def _focal_for_fov(width: int, fov_deg: np.ndarray | float) -> np.ndarray:
    """Focal length in px for a horizontal field of view in degrees."""
    return 0.5 * width / np.tan(np.radians(fov_deg) / 2)


def _grid_solves(
    solves: Any,
    camera: Camera,
    focals: np.ndarray,
    x: np.ndarray,
    r: np.ndarray,
    xy: np.ndarray,
    w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Every sample frame solved at every candidate focal length (one batched solve): the summed cost over the
    sample frames per candidate ``[CANDIDATES]`` and the solutions ``[CANDIDATES, SAMPLES, dim]`` (root increments
    on ``r``)."""
    import jax.numpy as jnp

    from .objective import camera_arrays, stack_cameras

    f0 = camera.fx
    x0 = np.repeat(x[None], focals.size, axis=0)  # [candidates, samples, dim]
    x0[..., :3] *= (focals / f0)[:, None, None]  # along the viewing rays: the same image size at focal f
    cams = stack_cameras([camera_arrays(replace(camera, fx=f, fy=f)) for f in focals for _ in range(SAMPLES)])
    n = focals.size * SAMPLES
    xs, costs = solves.independent(
        jnp.asarray(x0.reshape(n, -1), jnp.float32),
        jnp.asarray(np.tile(r, (focals.size, 1, 1)), jnp.float32),
        jnp.asarray(np.tile(xy, (focals.size, 1, 1)), jnp.float32),
        jnp.asarray(np.tile(w, (focals.size, 1)), jnp.float32),
        jnp.zeros(x.shape[1], jnp.float32),
        cams,
    )
    costs = np.asarray(costs, dtype=np.float64).reshape(focals.size, SAMPLES).sum(axis=1)
    return costs, np.asarray(xs, dtype=np.float64).reshape(focals.size, SAMPLES, -1)


def estimate_focal(
    solves: Any,
    model: Any,
    camera: Camera,
    xy: np.ndarray,
    w: np.ndarray,
    torso_xy: np.ndarray,
    torso_ok: np.ndarray,
    dim: int,
) -> FocalEstimate:
    """The camera with its focal length (fx = fy) estimated (principal point at the image centre), and the sample
    frames' solutions at it.

    Args: ``xy [frames, n, 2]`` and ``w [frames, n]`` the mapped keypoints; ``torso_xy [frames, 4, 2]`` the
    shoulders and hips; ``torso_ok [frames]`` frames usable for it. The camera must sit at the world origin
    (the fit's provisional extrinsics).
    """
    candidates = np.nonzero(torso_ok)[0]
    frames = candidates[np.linspace(0, candidates.size - 1, min(SAMPLES, candidates.size)).round().astype(int)]
    frames = np.concatenate([frames, np.full(SAMPLES - frames.size, frames[-1])])  # short tracks: the last repeated
    sample_xy, sample_w = xy[frames], w[frames]
    middle = replace(camera, fx=float(_focal_for_fov(camera.width, MIDDLE_FOV_DEG)))
    middle = replace(middle, fy=middle.fx)
    from .fit import best_of_starts

    x, r = best_of_starts(solves, model, middle, sample_xy, sample_w, torso_xy[frames], dim)

    log_range = np.log(FOV_RANGE_DEG)
    coarse = np.linspace(log_range[0], log_range[1], CANDIDATES)  # log horizontal fov
    costs, _ = _grid_solves(solves, middle, _focal_for_fov(camera.width, np.exp(coarse)), x, r, sample_xy, sample_w)
    k = int(np.argmin(costs))
    step = coarse[1] - coarse[0]
    lo, hi = max(coarse[k] - step, log_range[0]), min(coarse[k] + step, log_range[1])
    fine = np.linspace(lo, hi, CANDIDATES)
    fine_focals = _focal_for_fov(camera.width, np.exp(fine))
    fine_costs, fine_x = _grid_solves(solves, middle, fine_focals, x, r, sample_xy, sample_w)
    best = float(fine[int(np.argmin(fine_costs))])
    a, b, _ = np.polyfit(fine, fine_costs, 2)
    if a > 0 and lo <= -b / (2 * a) <= hi:
        best = float(-b / (2 * a))
    f = float(_focal_for_fov(camera.width, np.exp(best)))
    near = int(np.argmin(np.abs(fine - best)))
    x_at = fine_x[near].copy()
    x_at[:, :3] *= f / fine_focals[near]  # along the viewing rays to the estimated focal length
    r_at = np.einsum("fij,fjk->fik", axis_angle_to_matrix(x_at[:, 3:6]), r)
    x_at[:, 3:6] = 0.0
    return FocalEstimate(replace(camera, fx=f, fy=f), frames, x_at, r_at)
