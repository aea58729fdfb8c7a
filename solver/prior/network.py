"""The lifter's network: a temporal convolution over a window of 2D keypoint features (VideoPose3D's design).

``levels`` levels of kernel 3 and stride 3 (the "optimised" form of VideoPose3D's dilated convolutions, exact for
one output frame): a window of ``3^levels`` frames is folded three frames at a time into ``channels`` features,
each level with a residual block (a 3-frame convolution then a 1-frame one, layer norm, ReLU, the middle frame's
features added back), down to one frame, then a linear head giving, per COCO-17 keypoint, its 3D position (3) and
the log of its error's standard deviation (1), as `solver.prior.features` defines them.

Parameters are float32. Dropout is applied in training only (``key`` given).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .features import FEATURES, K

OUTPUTS = 4 * K


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes: ``levels`` (window ``3^levels`` frames), ``channels`` per level, ``dropout`` in training."""

    levels: int = 3
    channels: int = 256
    dropout: float = 0.1

    @property
    def frames(self) -> int:
        return 3**self.levels


class _Block(eqx.Module):
    fold: eqx.nn.Linear
    mix: eqx.nn.Linear
    norm1: eqx.nn.LayerNorm
    norm2: eqx.nn.LayerNorm

    def __init__(self, channels: int, key: Any):
        k1, k2 = jax.random.split(key)
        self.fold = eqx.nn.Linear(3 * channels, channels, key=k1)
        self.mix = eqx.nn.Linear(channels, channels, key=k2)
        self.norm1 = eqx.nn.LayerNorm(channels)
        self.norm2 = eqx.nn.LayerNorm(channels)

    def __call__(self, h: Any, drop: Any) -> Any:
        """``h [3m, C]`` -> ``[m, C]``."""
        m = h.shape[0] // 3
        res = h[1::3]
        y = jax.vmap(self.fold)(h.reshape(m, -1))
        y = drop(jax.nn.relu(jax.vmap(self.norm1)(y)))
        y = jax.vmap(self.mix)(y)
        y = drop(jax.nn.relu(jax.vmap(self.norm2)(y)))
        return res + y


class Lifter(eqx.Module):
    """The network: ``__call__(x [frames, FEATURES], key=None) -> [OUTPUTS]`` for one window."""

    expand: eqx.nn.Linear
    norm: eqx.nn.LayerNorm
    blocks: tuple[_Block, ...]
    head: eqx.nn.Linear
    dropout: float = eqx.field(static=True)

    def __init__(self, config: NetworkConfig, key: Any):
        keys = jax.random.split(key, config.levels + 1)
        c = config.channels
        self.expand = eqx.nn.Linear(3 * FEATURES, c, key=keys[0])
        self.norm = eqx.nn.LayerNorm(c)
        self.blocks = tuple(_Block(c, k) for k in keys[1:-1])
        head = eqx.nn.Linear(c, OUTPUTS, key=keys[-1])
        # start from small outputs: positions near the mid-hip, log sigma near 0
        self.head = eqx.tree_at(lambda lin: lin.weight, head, head.weight * 0.1)
        self.dropout = float(config.dropout)

    def __call__(self, x: Any, key: Any | None = None) -> Any:
        if key is None:

            def drop(v: Any) -> Any:
                return v

        else:
            keys = iter(jax.random.split(key, 2 * len(self.blocks) + 1))
            p = self.dropout

            def drop(v: Any) -> Any:
                keep = jax.random.bernoulli(next(keys), 1.0 - p, v.shape)
                return jnp.where(keep, v / (1.0 - p), 0.0)

        m = x.shape[0] // 3
        h = jax.vmap(self.expand)(x.reshape(m, -1))
        h = drop(jax.nn.relu(jax.vmap(self.norm)(h)))
        for block in self.blocks:
            h = block(h, drop)
        return self.head(h[0])


def split_output(out: Any) -> tuple[Any, Any]:
    """Positions ``[..., 17, 3]`` and log standard deviations ``[..., 17]`` from outputs ``[..., OUTPUTS]``."""
    pos = out[..., : 3 * K].reshape(*out.shape[:-1], K, 3)
    return pos, out[..., 3 * K :]
