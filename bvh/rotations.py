"""Rotations: Euler angles (six orders) <-> rotation matrices <-> quaternions <-> axis-angle.

Conventions (the ones every major BVH reader uses):

- Matrices act on column vectors: ``x_parent = R @ x_child``.
- An Euler order is the order of the rotation channels as listed in CHANNELS, applied *intrinsically*:
  for ``order="ZXY"`` and angles ``(z, x, y)``, ``R = Rz(z) @ Rx(x) @ Ry(y)``. Angles are given in the same order
  as the letters of ``order`` (the first angle belongs to the first letter).
- Angles are in **radians** here; `Motion` converts from the degrees stored in files.
- Quaternions are ``(w, x, y, z)``, unit length, ``w >= 0`` where a sign is chosen.
- Axis-angle is a 3-vector: direction = axis, norm = angle in radians.

Functions marked "numpy or jax" accept either and return the same kind, so the solver can differentiate through
them; the others are numpy-only (decompositions used when writing files).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._xp import namespace

ORDERS: tuple[str, ...] = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_GIMBAL_EPS = 1e-12  # cos(middle angle) below which the first angle is a free choice
_NEAR_LOCK = 1e-4  # cos(middle angle) below which the third angle is taken from the rest


def check_order(order: str) -> tuple[int, int, int]:
    """Axis indices of an Euler order such as ``"ZXY"``; raises ValueError listing the valid orders."""
    if order not in ORDERS:
        raise ValueError(f"unknown rotation order {order!r}; valid orders: {', '.join(ORDERS)}")
    return _AXIS[order[0]], _AXIS[order[1]], _AXIS[order[2]]


def axis_rotation(axis: int, angle: Any) -> Any:
    """Rotation by ``angle [...]`` (radians) about coordinate axis 0, 1 or 2: ``[..., 3, 3]``. numpy or jax."""
    xp = namespace(angle)
    c, s = xp.cos(angle), xp.sin(angle)
    one, zero = xp.ones_like(c), xp.zeros_like(c)
    if axis == 0:
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == 1:
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def euler_to_matrix(angles: Any, order: str) -> Any:
    """Intrinsic Euler angles ``[..., 3]`` (radians, in the letters' order) to matrices ``[..., 3, 3]``.

    numpy or jax. ``R = R_order[0](angles[..., 0]) @ R_order[1](angles[..., 1]) @ R_order[2](angles[..., 2])``.
    """
    i, j, k = check_order(order)
    xp = namespace(angles)
    return xp.matmul(
        xp.matmul(axis_rotation(i, angles[..., 0]), axis_rotation(j, angles[..., 1])),
        axis_rotation(k, angles[..., 2]),
    )


def _parity(i: int, j: int, k: int) -> float:
    return 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0


def matrix_to_euler(matrix: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to intrinsic Euler angles ``[..., 3]`` (radians), canonical branch.

    The middle angle lies in [-pi/2, pi/2], the others in (-pi, pi]. At gimbal lock (middle angle +-pi/2) the
    first angle is set to 0. numpy only; see `matrix_to_euler_continuous` for curves without jumps.
    """
    i, j, k = check_order(order)
    m = np.asarray(matrix, dtype=np.float64)
    s = _parity(i, j, k)
    cos_b = np.hypot(m[..., j, k], m[..., k, k])
    b = np.arctan2(s * m[..., i, k], cos_b)  # not arcsin: accurate near +-pi/2 too
    a = np.arctan2(-s * m[..., j, k], m[..., k, k])
    c = np.arctan2(-s * m[..., i, j], m[..., i, i])
    locked = cos_b < _GIMBAL_EPS
    a = np.where(locked, 0.0, a)
    near = cos_b < _NEAR_LOCK
    if np.any(near):
        # near gimbal lock a and c are each ill-conditioned; take c from what a and b leave, so a, b, c
        # reproduce the matrix to rounding error.
        c = np.where(near, _third_angle(m, a, b, order), c)
    return np.stack([a, b, c], axis=-1)


def _third_angle(m: np.ndarray, a: np.ndarray, b: np.ndarray, order: str) -> np.ndarray:
    """Given the first two angles, the third angle that best explains ``m`` (used at gimbal lock)."""
    i, j, k = check_order(order)
    rest = np.swapaxes(axis_rotation(j, b), -1, -2) @ np.swapaxes(axis_rotation(i, a), -1, -2) @ m
    k1, k2 = (k + 1) % 3, (k + 2) % 3
    return np.arctan2(rest[..., k2, k1], rest[..., k1, k1])


def _nearest_turn(angle: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``angle + 2 pi n`` nearest to ``reference`` (elementwise)."""
    return angle + 2.0 * np.pi * np.round((reference - angle) / (2.0 * np.pi))


def matrix_to_euler_continuous(matrices: np.ndarray, order: str, reference: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrices ``[frames, ..., 3, 3]`` to Euler angles ``[frames, ..., 3]`` (radians) without jumps.

    Frame by frame, among all equivalent angle triples (the two branches of the decomposition, plus any multiple
    of 2 pi on each angle) the one nearest to the previous frame's angles is chosen; the first frame is chosen
    nearest to ``reference [..., 3]`` (zeros by default). At gimbal lock the first angle keeps its previous value
    and the third takes up the rest, so curves stay smooth through the singularity. numpy only.
    """
    m = np.asarray(matrices, dtype=np.float64)
    frames = m.shape[0]
    canonical = matrix_to_euler(m, order)
    a, b, c = canonical[..., 0], canonical[..., 1], canonical[..., 2]
    alt = np.stack([a + np.pi, np.pi - b, c + np.pi], axis=-1)
    _, j, k = check_order(order)
    locked_all = np.hypot(m[..., j, k], m[..., k, k]) < _GIMBAL_EPS
    out = np.empty_like(canonical)
    prev = np.zeros(canonical.shape[1:]) if reference is None else np.broadcast_to(reference, canonical.shape[1:])
    for t in range(frames):
        c1 = _nearest_turn(canonical[t], prev)
        c2 = _nearest_turn(alt[t], prev)
        d1 = np.sum((c1 - prev) ** 2, axis=-1, keepdims=True)
        d2 = np.sum((c2 - prev) ** 2, axis=-1, keepdims=True)
        best = np.where(d2 < d1, c2, c1)
        locked = locked_all[t]
        if np.any(locked):
            a0 = prev[..., 0]
            b0 = _nearest_turn(canonical[t][..., 1], prev[..., 1])
            c0 = _nearest_turn(_third_angle(m[t], a0, b0, order), prev[..., 2])
            best = np.where(locked[..., None], np.stack([a0, b0, c0], axis=-1), best)
        out[t] = best
        prev = best
    return out


def quaternion_to_matrix(quaternion: Any) -> Any:
    """Quaternions ``[..., 4]`` as ``(w, x, y, z)`` to matrices ``[..., 3, 3]`` (normalised first). numpy or jax."""
    xp = namespace(quaternion)
    q = quaternion / xp.linalg.norm(quaternion, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quaternion(matrix: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to unit quaternions ``[..., 4]`` ``(w, x, y, z)`` with ``w >= 0``.

    numpy only (Shepperd's method: the largest diagonal term is used, so it is stable for every rotation).
    """
    m = np.asarray(matrix, dtype=np.float64)
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    diag = np.stack([trace, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    pick = np.argmax(diag, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    cases = {
        0: lambda r: (
            1 + r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2],
            r[..., 2, 1] - r[..., 1, 2],
            r[..., 0, 2] - r[..., 2, 0],
            r[..., 1, 0] - r[..., 0, 1],
        ),
        1: lambda r: (
            r[..., 2, 1] - r[..., 1, 2],
            1 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2],
            r[..., 0, 1] + r[..., 1, 0],
            r[..., 0, 2] + r[..., 2, 0],
        ),
        2: lambda r: (
            r[..., 0, 2] - r[..., 2, 0],
            r[..., 0, 1] + r[..., 1, 0],
            1 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2],
            r[..., 1, 2] + r[..., 2, 1],
        ),
        3: lambda r: (
            r[..., 1, 0] - r[..., 0, 1],
            r[..., 0, 2] + r[..., 2, 0],
            r[..., 1, 2] + r[..., 2, 1],
            1 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2],
        ),
    }
    for case, terms in cases.items():
        sel = pick == case
        if np.any(sel):
            q[sel] = np.stack(terms(m[sel]), axis=-1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def skew(v: Any) -> Any:
    """Cross-product matrices ``[..., 3, 3]`` of vectors ``[..., 3]`` (``skew(a) @ b == cross(a, b)``). numpy or jax."""
    xp = namespace(v)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = xp.zeros_like(x)
    return xp.stack([xp.stack([zero, -z, y], -1), xp.stack([z, zero, -x], -1), xp.stack([-y, x, zero], -1)], axis=-2)


def axis_angle_to_matrix(rotvec: Any) -> Any:
    """Axis-angle vectors ``[..., 3]`` (radians) to matrices ``[..., 3, 3]``. numpy or jax.

    Rodrigues' formula with a Taylor expansion near zero, so values *and gradients* are finite at the rest pose
    (``jnp.linalg.norm`` alone has a NaN gradient at zero).
    """
    xp = namespace(rotvec)
    theta2 = xp.sum(rotvec * rotvec, axis=-1)
    small = theta2 < 1e-8
    safe2 = xp.where(small, 1.0, theta2)
    theta = xp.sqrt(safe2)
    sin_t = xp.where(small, 1.0 - theta2 / 6.0, xp.sin(theta) / theta)
    cos_t = xp.where(small, 0.5 - theta2 / 24.0, (1.0 - xp.cos(theta)) / safe2)
    k = skew(rotvec)
    eye = xp.eye(3, dtype=k.dtype)
    return eye + sin_t[..., None, None] * k + cos_t[..., None, None] * xp.matmul(k, k)


def matrix_to_axis_angle(matrix: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to axis-angle ``[..., 3]`` with angle in [0, pi]. numpy only."""
    q = matrix_to_quaternion(matrix)
    w = np.clip(q[..., 0], -1.0, 1.0)
    vec = q[..., 1:]
    sin_half = np.linalg.norm(vec, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, w)
    scale = np.where(sin_half < 1e-12, 2.0, angle / np.where(sin_half < 1e-12, 1.0, sin_half))
    return vec * scale[..., None]
