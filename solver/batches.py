"""Running the compiled per-frame programs over a whole sequence: fixed-size batches of frames, the last padded.

Every compiled program of `solver.solve` is vmapped over a batch of a fixed size (one compilation per size); these
helpers cut a sequence's per-frame arrays (or `solver.objective_inputs.Observed` pytrees) into such batches, call the
program, and put the outputs back together as float64 numpy arrays ``[frames, ...]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bvh.rotations import axis_angle_to_matrix

from .objective_inputs import Observed


def observed(
    xy: np.ndarray, w: np.ndarray, bones: int, dirs: np.ndarray | None = None, dir_w: np.ndarray | None = None
) -> Observed:
    """`Observed` of every frame: keypoints ``xy [frames, n, 2]``, weights ``w [frames, n]`` and the prior's
    directions ``dirs [frames, bones, 3]`` with weights ``dir_w [frames, bones]`` (None: no pull)."""
    if dirs is None or dir_w is None:
        dirs, dir_w = np.zeros((xy.shape[0], bones, 3)), np.zeros((xy.shape[0], bones))
    return Observed(xy, w, dirs, dir_w)


def f32(tree: Any) -> Any:
    """Every array of ``tree`` (an array or a pytree of arrays) as a float32 JAX array."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), tree)


def _frames(a: Any) -> int:
    return int(a.xy.shape[0]) if isinstance(a, Observed) else int(a.shape[0])


def in_batches(fn: Any, per_frame: list[Any], batch: int) -> list[np.ndarray]:
    """Call a vmapped ``fn(*arrays)`` over batches of ``batch`` frames (the last padded with its last frame);
    ``per_frame``: arrays or `Observed` with a leading axis of frames. Returns every output for every frame."""
    n = _frames(per_frame[0])
    outs: list[np.ndarray] = []
    for s in range(0, n, batch):
        idx = np.arange(s, min(s + batch, n))
        sel = np.concatenate([idx, np.full(batch - idx.size, idx[-1])])
        res = fn(*[f32(a[sel]) for a in per_frame])
        res = res if isinstance(res, tuple) else (res,)
        if not outs:
            outs = [np.zeros((n, *np.shape(r)[1:])) for r in res]
        for o, r in zip(outs, res, strict=True):
            o[idx] = np.asarray(r)[: idx.size]
    return outs


def solve_frames(
    fn: Any, x0: np.ndarray, anchors: np.ndarray, obs: Observed, batch: int
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Per-frame solves ``fn(x0, anchors, obs) -> (x, ...)`` in batches from ``x0 [frames, dim]`` with root
    increments on ``anchors [frames, 3, 3]``: ``(x, R_world_root [frames, 3, 3], [fn's other outputs])``, the
    increment folded into the rotation (``x[:, 3:6]`` zero)."""
    x, *rest = in_batches(fn, [x0, anchors, obs], batch)
    r = np.einsum("fij,fjk->fik", axis_angle_to_matrix(x[:, 3:6]), anchors)
    x[:, 3:6] = 0.0
    return x, r, rest


def independent_frames(
    solves: Any, x0: np.ndarray, anchors: np.ndarray, obs: Observed, cam: Any, pull: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`Solves.independent` for every frame (one camera, undamped first step; no pull, or ``pull [dim]`` toward
    ``x0``): ``(x, R_world_root, cost [frames], converged [frames] bool)``."""
    import jax.numpy as jnp

    from .objective_inputs import tile_camera
    from .solve import REFINE_BATCH

    pull = jnp.asarray(np.zeros(x0.shape[1]) if pull is None else pull, jnp.float32)
    cams = tile_camera(cam, REFINE_BATCH)
    free = jnp.asarray(1.0, jnp.float32)
    x, r, (cost, ok) = solve_frames(
        lambda a, b, c: solves.independent(a, b, c, pull, cams, free), x0, anchors, obs, REFINE_BATCH
    )
    return x, r, cost, ok > 0.5


def frame_costs(solves: Any, x: np.ndarray, r: np.ndarray, obs: Observed, cam: Any) -> np.ndarray:
    """Each frame's data cost (`Objective.data_cost`) of ``x [frames, dim]`` on anchors ``r [frames, 3, 3]``:
    ``[frames]``."""
    from .solve import REFINE_BATCH

    return in_batches(lambda a, b, c: solves.costs(a, b, c, cam), [x, r, obs], REFINE_BATCH)[0]
