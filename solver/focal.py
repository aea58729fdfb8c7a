"""Focal length from the track itself, when no camera is given.

With the skeleton's bone lengths known, the image size of the body fixes depth only together with the focal length;
what separates them is perspective: the relative depth of body parts changes their relative image scale. So the
focal length is chosen for the whole sequence (never per frame): candidate focal lengths (a log-spaced grid of
horizontal fields of view from 25 to 110 degrees), each scored by the summed cost of independent fits of up to
`SAMPLES` frames spread over the sequence, then a parabola through the best three refines it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from capture import Camera

SAMPLES = 16
FOV_GRID_DEG = np.geomspace(25.0, 110.0, 11)


def _cost_for(
    solves: Any,
    model: Any,
    camera: Camera,
    xy: np.ndarray,
    w: np.ndarray,
    torso_xy: np.ndarray,
    frames: np.ndarray,
    dim: int,
) -> float:
    """Summed best-start cost of the sample ``frames`` (one batched solve of `SAMPLES` frames)."""
    import jax.numpy as jnp

    from .fit import _starts
    from .objective import camera_arrays

    sel = np.concatenate([frames, np.full(SAMPLES - frames.size, frames[-1])])
    starts = [_starts(model, torso_xy[t], camera, dim) for t in sel]
    _, costs = solves.multistart_batch(
        jnp.asarray(np.stack([s[0] for s in starts]), jnp.float32),
        jnp.asarray(np.stack([s[1] for s in starts]), jnp.float32),
        jnp.asarray(xy[sel], jnp.float32),
        jnp.asarray(w[sel], jnp.float32),
        camera_arrays(camera),
    )
    return float(np.sum(np.min(np.asarray(costs), axis=1)[: frames.size]))


def estimate_focal(
    solves: Any,
    model: Any,
    camera: Camera,
    xy: np.ndarray,
    w: np.ndarray,
    torso_xy: np.ndarray,
    torso_ok: np.ndarray,
    dim: int,
) -> Camera:
    """The camera with its focal length (fx = fy) estimated; principal point at the image centre.

    Args: ``xy [frames, n, 2]`` and ``w [frames, n]`` the mapped keypoints; ``torso_xy [frames, 4, 2]`` the
    shoulders and hips; ``torso_ok [frames]`` frames usable for it.
    """
    candidates = np.nonzero(torso_ok)[0]
    frames = candidates[np.linspace(0, candidates.size - 1, min(SAMPLES, candidates.size)).round().astype(int)]
    width = camera.width

    def with_fov(fov: float) -> Camera:
        f = 0.5 * width / np.tan(np.radians(fov) / 2)
        return replace(camera, fx=f, fy=f)

    costs = np.array([_cost_for(solves, model, with_fov(fov), xy, w, torso_xy, frames, dim) for fov in FOV_GRID_DEG])
    k = int(np.argmin(costs))
    best = np.log(FOV_GRID_DEG[k])
    if 0 < k < len(costs) - 1:
        x = np.log(FOV_GRID_DEG[k - 1 : k + 2])
        y = costs[k - 1 : k + 2]
        a, b, _ = np.polyfit(x, y, 2)
        if a > 0:
            best = float(np.clip(-b / (2 * a), x[0], x[2]))
    return with_fov(float(np.exp(best)))
