"""Per-frame solutions over the whole sequence: every frame solved on its own, then tracked from the keyframes.

First every usable frame is solved independently from the keyframes' root pose interpolated to it and the neutral
pose, its limbs swung onto the learned prior's directions (`solve_each_frame`, `solver.prior_start`). Then the
tracking (`track`): frame to frame from the first keyframe (forward, then back to frame 0) and from the last one
(backward, then on to the end), each frame warm-started from a constant-velocity prediction of the two before it and
pulled toward it (`FitConfig.velocity_weight`: the momentum carries each limb through the moments where its depth
side is undecided); the two passes run side by side, one per CPU device (`solver.devices`).
Per frame the cheapest of the independent solve and the tracked passes is kept.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import devices
from .batches import f32, frame_costs, independent_frames
from .prior_start import limbs_from_prior
from .problem import Problem
from .smoothing import interpolate_rotations

Progress = Callable[[int], None]


def solve_each_frame(
    problem: Problem, keys: np.ndarray, x_keys: np.ndarray, r_keys: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every frame solved alone from the keyframes' root (position and rotation interpolated) and the neutral
    pose with the limbs on the prior's directions: ``(x [frames, dim], R_world_root [frames, 3, 3], cost [frames],
    converged [frames])``."""
    n, dim = problem.frames, problem.dim
    frames = np.arange(n)
    r0 = interpolate_rotations(keys, r_keys, frames)
    x0 = np.zeros((n, dim))
    x0[:, :3] = np.stack([np.interp(frames, keys, x_keys[:, i]) for i in range(3)], axis=1)
    x0[:, 6:] = problem.model.prior_mean.reshape(-1)
    obs = problem.obs  # the limbs on the prior's directions (`solver.prior_start`)
    x0 = limbs_from_prior(problem.model, problem.solves.obj.bone_names, x0, r0, np.asarray(obs.dirs),
                          np.asarray(obs.dir_w))  # fmt: skip
    return independent_frames(problem.solves, x0, r0, problem.obs, problem.cam)


def track(
    problem: Problem,
    keys: np.ndarray,
    x_keys: np.ndarray,
    r_keys: np.ndarray,
    start: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    progress: Progress | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tracked passes from the keyframes (``keys``, solved ``x_keys``, ``r_keys``), each frame's cheapest of
    them and of ``start`` (`solve_each_frame`'s output) kept: ``(x, R_world_root, converged)`` per frame.
    ``progress`` is called with the frames done (one count per frame, over both passes)."""
    import jax.numpy as jnp

    solves, config, n, dim = problem.solves, problem.config, problem.frames, problem.dim
    x_all, r_all, best, ok_all = (a.copy() for a in start)
    vel = jnp.full(dim, np.sqrt(config.velocity_weight * problem.gain), jnp.float32)
    passes = [0, -1] if config.bidirectional and keys.size > 1 else [0]
    lanes = devices.count()  # legs tracked side by side, one per device
    outputs, legs = [], []
    for key_i in passes:
        k = int(keys[key_i])
        out = (np.zeros((n, dim)), np.zeros((n, 3, 3)), np.zeros(n, bool))
        outputs.append(out)
        away, back = (
            (np.arange(k, n), np.arange(k - 1, -1, -1)) if key_i == 0 else (np.arange(k, -1, -1), np.arange(k + 1, n))
        )
        legs += [(away, key_i, out), (back, key_i, out)]  # both ways from the keyframe, each from it
    legs = sorted((leg for leg in legs if leg[0].size), key=lambda leg: -leg[0].size)  # long ones side by side
    done = [0, 0]  # frames tracked, frames reported

    def run(group: list) -> None:
        group = group + [(np.zeros(0, int), group[0][1], group[0][2])] * (lanes - len(group))
        carry = tuple(
            jnp.asarray(np.stack(c), jnp.float32)
            for c in zip(*[(x_keys[k], x_keys[k], r_keys[k]) for _, k, _ in group], strict=True)
        )
        chunk = config.chunk
        for s in range(0, max(order.size for order, _, _ in group), chunk):
            sel, active = np.zeros((lanes, chunk), int), np.zeros((lanes, chunk), bool)
            for p, (order, _, _) in enumerate(group):
                idx = order[s : s + chunk]
                if idx.size:
                    sel[p], active[p, : idx.size] = np.concatenate([idx, np.full(chunk - idx.size, idx[-1])]), True
            carry, (xc, rc, okc, _) = solves.track(carry, f32(problem.obs[sel]), jnp.asarray(active), problem.cam, vel)
            xc, rc, okc = np.asarray(xc), np.asarray(rc), np.asarray(okc)
            for p, (order, _, (x_out, r_out, ok_out)) in enumerate(group):
                idx = order[s : s + chunk]
                x_out[idx], r_out[idx], ok_out[idx] = xc[p, : idx.size], rc[p, : idx.size], okc[p, : idx.size]
                done[0] += idx.size
            if progress:
                due = done[0] // len(passes) - done[1]
                done[1] += due
                progress(int(due))

    if config.tracking:
        for g in range(0, len(legs), lanes):
            run(legs[g : g + lanes])
        for x_p, r_p, ok_p in outputs:
            x_p[:, 3:6] = 0.0
            c_p = frame_costs(solves, x_p, r_p, problem.obs, problem.cam)
            take = c_p < best
            x_all[take], r_all[take], best[take], ok_all[take] = x_p[take], r_p[take], c_p[take], ok_p[take]
    if progress and n > done[1]:
        progress(n - done[1])
    return x_all, r_all, ok_all
