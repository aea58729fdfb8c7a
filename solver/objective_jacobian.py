"""The closed-form Jacobian of `solver.objective.Objective.residuals` (no tangent is pushed through).

Every mover ``m`` (the root, then each free joint) turns its subtree by a world angular increment (see
`Objective._points_jvp`); a keypoint ``p`` below it moves by ``-[p - p_m]x M_m`` per unknown of ``m``, and the image
terms, limits, arm range and learned-prior directions chain those derivatives with their own small Jacobians. Small
stacked matrix products are broadcast products (`_mul`): XLA on CPU runs a batched ``dot`` of 3x3 blocks about 5x
slower. Tested against central differences and ``jax.jacfwd`` of the residuals. ``obj`` is the
`solver.objective.Objective` whose residuals are derived (not imported here: the objective imports this module).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bvh import transform_points


def _turned(q: Any, under: Any, columns: Any) -> Any:
    """``-[q]x M_m`` masked by ``under [k, movers]`` for vectors ``q [k, movers, 3]``, with ``columns [movers, 3
    unknowns, 3]`` each mover's world increment per unknown: ``[k, 3, 3 movers]``."""
    blocks = -jnp.cross(q[:, :, None, :], columns[None]) * under[:, :, None, None]  # [k, movers, unknown, 3]
    return blocks.transpose(0, 3, 1, 2).reshape(q.shape[0], 3, -1)


def _mul(a: Any, b: Any) -> Any:
    """``a @ b`` for stacks of small matrices ``[..., i, j] x [..., j, k]`` as a broadcast product and sum: XLA on
    CPU runs a batched ``dot`` of 3x3 blocks several times slower than the same arithmetic elementwise."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _kp_jacobian(kp: Any, p_movers: Any, columns: Any, under: Any) -> Any:
    """The derivatives ``[k, 3, dim]`` of keypoints ``kp [k, 3]`` below the movers ``under [k, movers]`` marks
    (``p_movers [movers, 3]``, ``columns [movers, 3, 3]``: see `jacobian`)."""
    eye = jnp.broadcast_to(jnp.eye(3, dtype=kp.dtype), (kp.shape[0], 3, 3))
    return jnp.concatenate([eye, _turned(kp[:, None, :] - p_movers[None], under, columns)], axis=-1)


def keypoints_world_jacobian(obj: Any, x: Any, anchor: Any, index: np.ndarray) -> tuple[Any, Any]:
    """World positions ``[k, 3]`` of the mapped keypoints ``index [k]`` and their Jacobian ``[k, 3, dim]`` with
    respect to ``x``, in closed form as in `jacobian` (the anchor held fixed)."""
    m = obj.model
    pos, rot = obj.pose(x, anchor)
    kp = transform_points(pos, rot, m.kp_joint[index], obj.lengths.kp_offset[index])
    columns = jnp.swapaxes(obj._mover_jacobians(x, rot), -1, -2)
    return kp, _kp_jacobian(kp, pos[obj._movers], columns, obj._kp_under[index])


def jacobian(obj: Any, x: Any, args: tuple) -> Any:
    """The Jacobian of `residuals` ``[rows, dim]``, assembled in closed form (no tangent is pushed through).

    The keypoints' derivatives ``[n, 3, dim]``: ``I`` along the root position and, for every mover ``m`` above
    a keypoint ``p`` (see `_points_jvp`), ``-[p - p_m]x M_m`` along its three unknowns (``M_m`` turns them
    into the world angular increment); the arm range's forward directions likewise. The image terms chain
    them with each keypoint's own 3x3 Jacobian; the hinges, limits, prior and pull are linear per unknown (the
    limits' ``relu`` with derivative 0 at 0, as `jax.nn.relu`). Tested against central differences.
    """
    data, cam, lengths = obj._args(args)
    cfg = obj.config
    m = obj.model
    dim = obj.dim
    pos, rot = obj.pose(x, data.anchor, lengths.offsets)
    kp = transform_points(pos, rot, m.kp_joint, lengths.kp_offset)
    delta = x[6:].reshape(-1, 3)
    movers = obj._mover_jacobians(x, rot)
    p_movers = pos[obj._movers]
    columns = jnp.swapaxes(movers, -1, -2)  # [movers, 3 unknowns, 3]: the world increment per unknown

    j_kp = _kp_jacobian(kp, p_movers, columns, obj._kp_under)  # [n, 3, dim]
    xy, w = jax.lax.stop_gradient((data.xy, data.w))
    bone_scale = lengths.bone_scale
    jk = jax.vmap(jax.jacfwd(obj._keypoint_terms), in_axes=(0, 0, 0, None, None))(kp, xy, w, cam, bone_scale)
    j_terms = _mul(jk, j_kp)  # [n, 3 terms, dim]
    rows = [j_terms[:, :2].reshape(-1, dim), j_terms[:, 2], obj._hinge_rows]
    if obj.limit_free.size:
        angle = jnp.sum(delta[obj.limit_free] * obj.limit_axis, axis=-1)
        rows.append(jnp.where((obj.limit_lo - angle > 0)[:, None], -obj._limit_rows, 0.0))
        rows.append(jnp.where((angle - obj.limit_hi > 0)[:, None], obj._limit_rows, 0.0))
    if m.reach_kp.shape[0]:
        forward = obj._forward(rot)
        spun = jnp.broadcast_to(forward[:, None, :], (forward.shape[0], p_movers.shape[0], 3))
        j_fwd = jnp.concatenate(
            [jnp.zeros((forward.shape[0], 3, 3), kp.dtype), _turned(spun, obj._reach_under, columns)], axis=-1
        )
        i0, i1 = m.reach_kp[:, 0], m.reach_kp[:, 1]
        a0, a1, af = jax.vmap(jax.jacfwd(obj._arm, argnums=(0, 1, 2)))(kp[i0], kp[i1], forward)
        reach = jnp.sum(a0[:, :, None] * j_kp[i0] + a1[:, :, None] * j_kp[i1] + af[:, :, None] * j_fwd, axis=1)
        rows.append(np.sqrt(cfg.limit_weight) * reach)
    if obj.num_bones:
        u, length = obj._directions(kp)
        j_d = jnp.einsum("bk,kid->bid", obj.bones, j_kp)  # [bones, 3, dim]
        eye = jnp.eye(3, dtype=kp.dtype)
        proj = (eye - u[:, :, None] * u[:, None, :]) / length[:, None, None]  # d(unit)/d(vector)
        j_u = _mul(proj, j_d) * jnp.sqrt(data.obs.dir_w)[:, None, None]
        rows.append(j_u.reshape(-1, dim))
    pull_scale = jnp.concatenate([jnp.full(3, 1.0 / lengths.bone_scale), jnp.ones(obj.dim - 3, obj.dtype)])
    rows += [obj._prior_rows, jnp.diag(data.pull * pull_scale)]
    return jnp.concatenate(rows)
