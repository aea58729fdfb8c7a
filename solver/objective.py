"""The per-frame objective as a residual vector (jax), for Levenberg-Marquardt.

Unknowns of one frame, one flat vector ``x [6 + 3 * free]``: root position ``t`` (skeleton units, world frame),
root rotation increment ``omega`` (axis-angle, radians; ``R_world_root = Exp(omega) @ anchor``, so it stays small
and free of wrap-around while the body turns), and the free joints' rotations ``delta [free, 3]`` (axis-angle from
the model's reference pose, ``R_parent_joint = R_ref @ Exp(delta)``; the reference is the rest pose for most
skeletons). Joints that are not free keep their reference rotation. Camera: OpenCV axes,
``x_cam = R @ x_world + t``; pixels.

Two derivatives, the same matrix: the solves take the Jacobian in closed form (`Objective.jacobian`,
`solver.objective_jacobian`: about 20 us
per frame in a batch of 128, against about 40 us for materialising a linearisation, whose cost is pushing ``dim``
tangents through it; `solver.descent` never linearises); the residuals themselves carry an analytic derivative
(``jax.custom_jvp`` rules on the forward kinematics and the image terms, about half the cost of forward mode
through every joint's 3x3 products) for JAX's own differentiation of them: ``jax.jacfwd``, optimistix's generic
solvers (the tests compare ours against them). Small stacked matrix products are written as broadcast products
(`_mul`): XLA on CPU runs a batched ``dot`` of 3x3 blocks about 5x slower.

Residual blocks, in this order (weights in `FitConfig`): robust reprojection, depth guard, hinge and flexion limits,
the arm's range (an upper arm may not point straight backward; `limit_weight`), then the rows that depend on one
unknown each (`Objective.dense_rows` counts the others, for `solver.descent`): pose prior and a pull toward a target
vector (the tracking prediction or the smoothed trajectory), last.

The inputs (`Observed`, `FrameData`, `CameraArrays`, `camera_arrays`, `tile_camera`) live in
`solver.objective_inputs` and the SO(3) Jacobians in `solver.so3`; the inputs are re-exported here.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bvh import forward_kinematics, transform_points
from bvh.rotations import axis_angle_to_matrix
from capture.camera import project_points

from .config import FitConfig
from .model import REACH_BACK_DEG, BodyModel
from .objective_inputs import CameraArrays as CameraArrays
from .objective_inputs import FrameData as FrameData
from .objective_inputs import Lengths as Lengths
from .objective_inputs import Observed as Observed
from .objective_inputs import camera_arrays as camera_arrays
from .objective_inputs import model_lengths as model_lengths
from .objective_inputs import tile_camera as tile_camera
from .objective_jacobian import _mul, jacobian, keypoints_world_jacobian
from .prior.bones import bone_matrices
from .so3 import _so3_jacobian


class Objective:
    """Residual functions for one `BodyModel` and `FitConfig` (static: they shape the compiled code)."""

    def __init__(self, model: BodyModel, config: FitConfig, dtype: Any = jnp.float32):
        self.model = model
        self.config = config
        self.dtype = dtype
        self.dim = 6 + 3 * model.num_free
        self._lengths = model_lengths(model, dtype)
        self._swapped = threading.local()  # the lengths `using` puts in place, per thread (a trace is one thread's)
        self.reference = jnp.asarray(model.reference, dtype)
        self.has_reference = not np.allclose(model.reference, np.eye(3))
        self.prior = jnp.asarray(model.prior_scale.reshape(-1) * np.sqrt(config.prior_weight), dtype)
        self.prior_mean = jnp.asarray(model.prior_mean.reshape(-1), dtype)
        hinge_free = np.nonzero(model.hinge_slot >= 0)[0]
        self.hinge_free = hinge_free
        self.hinge_axis = jnp.asarray(model.hinge_axis[model.hinge_slot[hinge_free]], dtype).reshape(-1, 3)
        self.limit_free = model.limit_free
        self.limit_axis = jnp.asarray(model.limit_axis, dtype)
        self.limit_lo = jnp.asarray(model.limit_lo, dtype)
        self.limit_hi = jnp.asarray(model.limit_hi, dtype)
        self.reach_forward = jnp.asarray(model.reach_forward, dtype)
        self.reach_cos = float(np.cos(np.radians(REACH_BACK_DEG)))
        # movers (the root, then the free joints) above each keypoint's joint and each arm-range parent (self included)
        movers = [model.root, *(int(j) for j in model.free)]
        self._movers = np.asarray(movers, dtype=np.int64)

        def under(joint: int) -> np.ndarray:
            chain = set()
            while joint >= 0:
                chain.add(joint)
                joint = model.parents[joint]
            return np.array([mv in chain for mv in movers], dtype=np.float64)

        self._kp_under = jnp.asarray(np.stack([under(int(j)) for j in model.kp_joint]), dtype)
        self._reach_under = jnp.asarray(
            np.stack([under(int(j)) for j in model.reach_parent]).reshape(-1, len(movers)), dtype
        )
        n_kp = len(model.kp_joint)
        # the learned prior's directions (`solver.prior.bones`): combinations of the mapped keypoints
        bones, _, self.bone_names = bone_matrices(list(model.joint_map.as_dict()))
        self.bones = jnp.asarray(bones, dtype)
        self.num_bones = bones.shape[0]
        # rows of `residuals` that may depend on several unknowns; the rest (prior, pull) depend on one each
        self.dense_rows = (
            3 * n_kp + 3 * hinge_free.size + 2 * self.limit_free.size + model.reach_kp.shape[0] + 3 * self.num_bones
        )
        # the Jacobian's rows that do not depend on x: hinges, the limits' (where active) and the prior
        dim = self.dim
        hinge = np.zeros((3 * hinge_free.size, dim))
        for h, j in enumerate(hinge_free):
            a = np.asarray(self.hinge_axis[h], dtype=np.float64)
            hinge[3 * h : 3 * h + 3, 6 + 3 * int(j) : 9 + 3 * int(j)] = np.sqrt(config.hinge_weight) * (
                np.eye(3) - np.outer(a, a)
            )
        limit = np.zeros((self.limit_free.size, dim))
        if self.limit_free.size:
            cols = 6 + 3 * np.asarray(self.limit_free, dtype=np.int64)[:, None] + np.arange(3)[None]
            limit[np.arange(self.limit_free.size)[:, None], cols] = np.sqrt(config.limit_weight) * np.asarray(
                model.limit_axis
            )
        prior = np.zeros((3 * model.num_free, dim))
        prior[:, 6:] = np.diag(np.asarray(self.prior, dtype=np.float64))
        self._hinge_rows = jnp.asarray(hinge, dtype)
        self._limit_rows = jnp.asarray(limit, dtype)
        self._prior_rows = jnp.asarray(prior, dtype)
        self._points = jax.custom_jvp(self._points_primal)
        self._points.defjvp(self._points_jvp)
        self._image = jax.custom_jvp(self._image_primal)
        self._image.defjvp(self._image_jvp)

    @property
    def lengths(self) -> Lengths:
        """The skeleton's lengths the residuals read: the model's, or within `using` (in that thread) the ones given."""
        return getattr(self._swapped, "lengths", None) or self._lengths

    @contextmanager
    def using(self, lengths: Lengths) -> Iterator[None]:
        """Within the block, every residual and Jacobian this thread evaluates reads ``lengths`` (traced arrays while
        a compiled solve is traced: the program then takes the lengths as an argument instead of holding this
        skeleton's); other threads (a warm-up compiling in the background) keep reading the model's."""
        saved = getattr(self._swapped, "lengths", None)
        self._swapped.lengths = lengths
        try:
            yield
        finally:
            self._swapped.lengths = saved

    # --- kinematics ---------------------------------------------------------------------------------------------
    def pose(self, x: Any, anchor: Any, offsets: Any = None) -> tuple[Any, Any]:
        """World joint positions ``[joints, 3]`` and rotations ``[joints, 3, 3]`` of unknowns ``x`` (``offsets``:
        the skeleton's, `Lengths.offsets`; None: the current `lengths`)."""
        m = self.model
        t, omega = x[:3], x[3:6]
        delta = x[6:].reshape(-1, 3)
        r_free = axis_angle_to_matrix(delta)
        if self.has_reference:
            r_free = self.reference[m.free] @ r_free
        r_root = axis_angle_to_matrix(omega) @ anchor
        eye = jnp.eye(3, dtype=self.dtype)
        slot = {int(j): n for n, j in enumerate(m.free)}
        rest = [self.reference[j] if self.has_reference else eye for j in range(len(m.parents))]
        local = [r_root if j == m.root else (r_free[slot[j]] if j in slot else rest[j]) for j in range(len(m.parents))]
        trans = (self.lengths.offsets if offsets is None else offsets).at[m.root].set(t)
        return forward_kinematics(m.parents, jnp.stack(local), trans)

    def keypoints_world(self, x: Any, anchor: Any) -> Any:
        """World positions of the mapped keypoints ``[n, 3]``."""
        pos, rot = self.pose(x, anchor)
        return transform_points(pos, rot, self.model.kp_joint, self.lengths.kp_offset)

    def project(self, x: Any, anchor: Any, cam: CameraArrays) -> tuple[Any, Any]:
        """Pixels ``[n, 2]`` and camera depth ``[n]`` of the mapped keypoints."""
        return self._project(self.keypoints_world(x, anchor), cam)

    def _project(self, kp_world: Any, cam: CameraArrays) -> tuple[Any, Any]:
        p_cam = kp_world @ cam.R.T + cam.t
        uv = project_points(p_cam, cam.f[0], cam.f[1], cam.c[0], cam.c[1], cam.dist)
        return uv, p_cam[:, 2]

    def reach(self, kp_world: Any, forward: Any) -> Any:
        """Arm range residuals ``[arms]``: how far (in cosine) each upper arm points backward beyond the allowed
        range, 0 inside it; ``forward [arms, 3]``: the body's forward direction in the world, as the joint above
        each shoulder turns it (`BodyModel.reach_forward` in that joint's frame)."""
        m = self.model
        return jax.vmap(self._arm)(kp_world[m.reach_kp[:, 0]], kp_world[m.reach_kp[:, 1]], forward)

    def _directions(self, kp_world: Any) -> tuple[Any, Any]:
        """The prior bones' unit directions ``[bones, 3]`` and lengths ``[bones]`` at keypoints ``[n, 3]``."""
        d = self.bones @ kp_world
        length = jnp.sqrt(jnp.sum(d * d, axis=-1) + 1e-12)
        return d / length[:, None], length

    def _arm(self, shoulder: Any, elbow: Any, forward: Any) -> Any:
        """One arm's range residual: the upper arm ``elbow - shoulder`` against the world ``forward`` ``[3]``."""
        u = elbow - shoulder
        u = u / jnp.sqrt(jnp.sum(u * u) + 1e-12)
        return jax.nn.relu(-jnp.sum(u * forward) - self.reach_cos)

    # --- the forward kinematics the residuals see, with an analytic derivative -------------------------------------
    def _forward(self, rot: Any) -> Any:
        """The arm range's forward directions in the world ``[arms, 3]`` from world rotations ``[joints, 3, 3]``."""
        return jnp.sum(rot[self.model.reach_parent] * self.reach_forward[:, None, :], axis=-1)

    def _mover_jacobians(self, x: Any, rot: Any) -> Any:
        """Per mover (the root, then each free joint) the matrix ``[1 + free, 3, 3]`` turning its three unknowns'
        increments into its subtree's world angular increment (`_points_jvp`)."""
        delta = x[6:].reshape(-1, 3)
        free = _mul(rot[self.model.free], _so3_jacobian(delta))
        return jnp.concatenate([_so3_jacobian(x[3:6], left=True)[None], free])

    def _points_primal(self, x: Any, anchor: Any, lengths: Lengths) -> tuple[Any, Any]:
        """World keypoints ``[n, 3]`` and the arm range's forward directions in the world ``[arms, 3]``. The lengths
        are an argument, not read from ``self``: a custom derivative's traced function is kept between traces."""
        pos, rot = self.pose(x, anchor, lengths.offsets)
        forward = self._forward(rot)
        return transform_points(pos, rot, self.model.kp_joint, lengths.kp_offset), forward

    def _points_jvp(self, primals: tuple[Any, Any], tangents: tuple[Any, Any]) -> tuple[Any, Any]:
        """Derivative of `_points_primal` along ``dx`` (the anchor is held fixed: the solves never differentiate it).

        Every mover ``m`` (the root, then each free joint) turns its subtree by a world angular increment ``v_m``:
        the root ``J_l(omega) domega`` (``R_root = Exp(omega) @ anchor``), a free joint ``W_f J_r(delta_f) ddelta_f``
        (``R_local = R_ref Exp(delta)``); a point ``p`` below a set of movers moves by ``dt + sum_m v_m x (p - p_m)``
        and a world direction ``d`` below them by ``(sum_m v_m) x d``. Computed from the primal once and applied to
        each tangent; forward mode through the chain of 3x3 products per tangent cost 2-3x more per LM step.
        """
        x, anchor, lengths = primals
        dx = tangents[0]
        m = self.model
        pos, rot = self.pose(x, anchor, lengths.offsets)
        kp = transform_points(pos, rot, m.kp_joint, lengths.kp_offset)
        forward = self._forward(rot)
        movers = self._mover_jacobians(x, rot)
        dphi = jnp.concatenate([dx[3:6][None], dx[6:].reshape(-1, 3)])
        v = jnp.sum(movers * dphi[:, None, :], axis=-1)  # [1+F, 3] world angular increments
        p_movers = pos[self._movers]
        spin = self._kp_under @ v  # [n, 3]
        dkp = self._kp_under[:, :1] * dx[:3] + jnp.cross(spin, kp) - self._kp_under @ jnp.cross(v, p_movers)
        dforward = jnp.cross(self._reach_under @ v, forward)
        return (kp, forward), (dkp, dforward)

    # --- the image terms, per keypoint, with a derivative built from per-keypoint Jacobians ------------------------
    def _keypoint_terms(self, kp: Any, xy: Any, w: Any, cam: CameraArrays, bone_scale: Any) -> Any:
        """One keypoint's robust reprojection residuals and depth guard ``[3]`` from its world position ``[3]``
        (``bone_scale``: `Lengths.bone_scale`)."""
        cfg = self.config
        uv, depth = self._project(kp[None], cam)
        err = uv[0] - xy
        s = jnp.sum(err * err)
        c2 = cfg.robust_scale_px**2
        safe = jnp.where(s > 1e-12, s, 1.0)
        scale = jnp.where(s > 1e-12, jnp.sqrt(c2 * jnp.log1p(safe / c2) / safe), 1.0)
        guard = 100.0 * jax.nn.relu(0.2 * bone_scale - depth)
        return jnp.concatenate([err * (scale * jnp.sqrt(w)), guard])

    def _image_primal(
        self, kp: Any, forward: Any, xy: Any, w: Any, cam: CameraArrays, bone_scale: Any
    ) -> tuple[Any, Any]:
        """Per keypoint ``[n, 3]`` (reprojection u, v and depth guard) and the arm range ``[arms]``."""
        per_kp = jax.vmap(self._keypoint_terms, in_axes=(0, 0, 0, None, None))(kp, xy, w, cam, bone_scale)
        return per_kp, self.reach(kp, forward)

    def _image_jvp(self, primals: tuple[Any, ...], tangents: tuple[Any, ...]) -> tuple[Any, Any]:
        """Derivative of `_image_primal` along the keypoints and rotations (observations and camera held fixed).

        Each keypoint's terms depend on that keypoint alone, so their Jacobians ``[n, 3, 3]`` (and the arm range's,
        on two keypoints and a direction each) are taken once per primal with 3 tangents each, then applied to every
        tangent: forward mode through the projection and the robust loss per tangent cost several times more.
        """
        kp, forward, xy, w, cam, bone_scale = primals
        dkp, dforward = tangents[0], tangents[1]
        out = self._image_primal(kp, forward, xy, w, cam, bone_scale)
        jk = jax.vmap(jax.jacfwd(self._keypoint_terms), in_axes=(0, 0, 0, None, None))(kp, xy, w, cam, bone_scale)
        d_kp = jnp.sum(jk * dkp[:, None, :], axis=-1)
        m = self.model
        if not m.reach_kp.shape[0]:
            return out, (d_kp, jnp.zeros_like(out[1]))
        i0, i1 = m.reach_kp[:, 0], m.reach_kp[:, 1]
        j0, j1, jf = jax.vmap(jax.jacfwd(self._arm, argnums=(0, 1, 2)))(kp[i0], kp[i1], forward)
        d_reach = jnp.sum(j0 * dkp[i0] + j1 * dkp[i1] + jf * dforward, axis=-1)
        return out, (d_kp, d_reach)

    # --- residuals ----------------------------------------------------------------------------------------------
    def _args(self, args: tuple) -> tuple[FrameData, CameraArrays, Lengths]:
        """``(data, cam)`` or ``(data, cam, lengths)`` (the compiled solves pass the lengths as data, so that no
        traced function closes over them: optimistix keeps its traced programs between traces) as all three."""
        if len(args) == 3:
            return args[0], args[1], args[2]
        return args[0], args[1], self.lengths

    def residuals(self, x: Any, args: tuple) -> Any:
        """Every residual ``[rows]`` of unknowns ``x [dim]``; ``args``: ``(FrameData, CameraArrays[, Lengths])``."""
        data, cam, lengths = self._args(args)
        cfg = self.config
        lengths = jax.lax.stop_gradient(lengths)
        kp_world, forward = self._points(x, jax.lax.stop_gradient(data.anchor), lengths)
        fixed = jax.lax.stop_gradient((data.xy, data.w, cam, lengths.bone_scale))
        per_kp, reach = self._image(kp_world, forward, *fixed)
        reproj = per_kp[:, :2].reshape(-1)
        delta = x[6:]
        parts = [reproj, per_kp[:, 2]]  # reprojection, depth guard
        if self.hinge_free.size:
            d = delta.reshape(-1, 3)[self.hinge_free]
            flex = jnp.sum(d * self.hinge_axis, axis=-1)
            off_axis = d - flex[:, None] * self.hinge_axis
            parts.append(np.sqrt(cfg.hinge_weight) * off_axis.reshape(-1))
        if self.limit_free.size:
            angle = jnp.sum(delta.reshape(-1, 3)[self.limit_free] * self.limit_axis, axis=-1)
            lim = np.sqrt(cfg.limit_weight)
            parts += [lim * jax.nn.relu(self.limit_lo - angle), lim * jax.nn.relu(angle - self.limit_hi)]
        if self.model.reach_kp.shape[0]:
            parts.append(np.sqrt(cfg.limit_weight) * reach)
        if self.num_bones:
            u, _ = self._directions(kp_world)
            parts.append((jnp.sqrt(data.obs.dir_w)[:, None] * (u - data.obs.dirs)).reshape(-1))
        # from here on every row depends on one unknown (`dense_rows`, solver.descent)
        parts.append(self.prior * (delta - self.prior_mean))
        diff = x - data.target
        diff = diff.at[:3].multiply(1.0 / lengths.bone_scale)
        parts.append(data.pull * diff)
        return jnp.concatenate(parts)

    def keypoints_world_jacobian(self, x: Any, anchor: Any, index: np.ndarray) -> tuple[Any, Any]:
        """World positions ``[k, 3]`` of the mapped keypoints ``index [k]`` and their Jacobian ``[k, 3, dim]`` with
        respect to ``x`` (`solver.objective_jacobian.keypoints_world_jacobian`)."""
        return keypoints_world_jacobian(self, x, anchor, index)

    def jacobian(self, x: Any, args: tuple) -> Any:
        """The Jacobian of `residuals` ``[rows, dim]`` in closed form (`solver.objective_jacobian.jacobian`)."""
        return jacobian(self, x, args)

    def data_cost(self, x: Any, data: FrameData, cam: CameraArrays) -> Any:
        """Sum of squared robust reprojection residuals plus priors and limits (the pull excluded)."""
        r = self.residuals(x, (data, cam))
        return jnp.sum(r[: r.shape[0] - self.dim] ** 2)
