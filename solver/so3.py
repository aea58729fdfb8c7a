"""SO(3) helpers of the per-frame objective's closed-form derivatives (`solver.objective`): the Jacobians of the
exponential map. Axis-angle vectors in radians."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp

from bvh.rotations import skew


def _so3_jacobian(phi: Any, left: bool = False) -> Any:
    """The right (or left) Jacobian of SO(3)'s exponential at ``phi [..., 3]``: ``d Exp(phi) = Exp(phi)
    [J_r dphi]x = [J_l dphi]x Exp(phi)``; ``J = I -+ a [phi]x + b [phi]x^2`` with ``a = (1 - cos t) / t^2``,
    ``b = (t - sin t) / t^3`` (Taylor series near 0)."""
    t2 = jnp.sum(phi * phi, axis=-1)
    small = t2 < 1e-6
    safe = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(safe)
    a = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / safe)
    b = jnp.where(small, 1.0 / 6.0 - t2 / 120.0, (t - jnp.sin(t)) / (safe * t))
    k = skew(phi)
    k2 = phi[..., :, None] * phi[..., None, :] - t2[..., None, None] * jnp.eye(3, dtype=phi.dtype)  # [phi]x^2
    sign = 1.0 if left else -1.0
    return jnp.eye(3, dtype=phi.dtype) + sign * a[..., None, None] * k + b[..., None, None] * k2
