"""The per-frame objective's inputs as JAX pytrees (`solver.objective`): what a frame's solve fits (`Observed`),
one frame's solve inputs (`FrameData`), the camera as arrays (`CameraArrays`: OpenCV axes,
``x_cam = R @ x_world + t``; pixels) and the skeleton's lengths (`Lengths`), with batch helpers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class Observed:
    """What a frame's solve fits (a pytree of arrays; batch with leading axes; index it like an array to pick
    frames).

    Attributes:
        xy: observed keypoints ``[n, 2]`` px (0 where missing); w: their weights ``[n]`` (0 = ignore).
        dirs: the learned prior's unit direction of each of the model's prior bones, world frame ``[bones, 3]``
            (`Objective.bones`); dir_w: their weights ``[bones]`` (0 = no pull).
    """

    xy: Any
    w: Any
    dirs: Any
    dir_w: Any

    def __getitem__(self, index: Any) -> Observed:
        return Observed(self.xy[index], self.w[index], self.dirs[index], self.dir_w[index])


jax.tree_util.register_dataclass(Observed, data_fields=["xy", "w", "dirs", "dir_w"], meta_fields=[])


@dataclass(frozen=True)
class FrameData:
    """One frame's solve inputs (a pytree of arrays; batch with a leading axis).

    Attributes:
        obs: the observations (`Observed`).
        anchor: ``R_world_root`` the root increment is applied to ``[3, 3]``.
        target: the vector the pull term pulls toward ``[dim]``; pull: its weight per unknown ``[dim]``.
    """

    obs: Observed
    anchor: Any
    target: Any
    pull: Any

    @property
    def xy(self) -> Any:
        return self.obs.xy

    @property
    def w(self) -> Any:
        return self.obs.w


jax.tree_util.register_dataclass(FrameData, data_fields=["obs", "anchor", "target", "pull"], meta_fields=[])


@dataclass(frozen=True)
class CameraArrays:
    """Camera as arrays for jit: ``f [2]`` (fx, fy), ``c [2]``, ``dist [5]``, ``R [3, 3]``, ``t [3]``."""

    f: Any
    c: Any
    dist: Any
    R: Any
    t: Any


jax.tree_util.register_dataclass(CameraArrays, data_fields=["f", "c", "dist", "R", "t"], meta_fields=[])


def camera_arrays(camera: Any, dtype: Any = np.float32) -> CameraArrays:
    """`CameraArrays` from a `capture.Camera`."""
    dist = np.zeros(5) if camera.distortion is None else np.asarray(camera.distortion)
    return CameraArrays(
        f=jnp.asarray([camera.fx, camera.fy], dtype),
        c=jnp.asarray([camera.cx, camera.cy], dtype),
        dist=jnp.asarray(dist, dtype),
        R=jnp.asarray(camera.R_cam_world, dtype),
        t=jnp.asarray(camera.t_cam_world, dtype),
    )


def tile_camera(cam: CameraArrays, n: int) -> CameraArrays:
    """``cam`` repeated for a batch of ``n`` frames (every leaf gets a leading axis ``[n, ...]``)."""
    return jax.tree.map(lambda a: jnp.broadcast_to(a, (n, *a.shape)), cam)


@dataclass(frozen=True)
class Lengths:
    """The skeleton's lengths as the compiled solves take them (an argument, so that skeletons that differ only in
    their lengths, such as a subject's measured proportions or a ``--height``, share one compiled program).

    Attributes:
        offsets: every joint's offset from its parent ``[joints, 3]`` (skeleton units; the root's is replaced by the
            root position); kp_offset: each mapped keypoint's offset in its joint's frame ``[n, 3]``; bone_scale: a
            typical bone length ``[]`` (`BodyModel.bone_scale`).
    """

    offsets: Any
    kp_offset: Any
    bone_scale: Any


jax.tree_util.register_dataclass(Lengths, data_fields=["offsets", "kp_offset", "bone_scale"], meta_fields=[])


def model_lengths(model: Any, dtype: Any = np.float32) -> Lengths:
    """`Lengths` of a `solver.model.BodyModel`."""
    return Lengths(
        offsets=jnp.asarray(model.offsets, dtype),
        kp_offset=jnp.asarray(model.kp_offset, dtype),
        bone_scale=jnp.asarray(model.bone_scale, dtype),
    )
