"""Euler angles (six orders), quaternions and axis-angle, checked against scipy and against themselves.

scipy's ``Rotation.from_euler`` with UPPERCASE letters is intrinsic, the BVH convention; it is used here only.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bvh import rotations as rot

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _random_angles(n: int, seed: int) -> np.ndarray:
    """Random angles [n, 3] in radians, with some middle angles exactly at, and very near, gimbal lock."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    angles[:, 1] = rng.uniform(-np.pi / 2, np.pi / 2, n)
    angles[:10, 1] = np.pi / 2
    angles[10:20, 1] = -np.pi / 2
    angles[20:25, 1] = np.pi / 2 - 10.0 ** -rng.uniform(4, 12, 5)
    angles[25:30, 1] = -np.pi / 2 + 10.0 ** -rng.uniform(4, 12, 5)
    angles[30:35] = 0.0
    angles[35:40, 0] = np.pi
    return angles


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_matrix_matches_scipy_intrinsic(order):
    angles = _random_angles(300, 1)
    want = Rotation.from_euler(order, angles).as_matrix()
    np.testing.assert_allclose(rot.euler_to_matrix(angles, order), want, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_matrix_euler_matrix_roundtrip_including_gimbal_lock(order):
    angles = np.concatenate([_random_angles(400, 2), np.random.default_rng(3).uniform(-4 * np.pi, 4 * np.pi, (100, 3))])
    m = rot.euler_to_matrix(angles, order)
    back = rot.matrix_to_euler(m, order)
    np.testing.assert_allclose(rot.euler_to_matrix(back, order), m, atol=1e-12)
    assert np.all(np.abs(back[:, 1]) <= np.pi / 2 + 1e-12)
    assert np.all(np.abs(back[:, [0, 2]]) <= np.pi + 1e-12)
    free = np.abs(np.abs(angles[:400, 1]) - np.pi / 2) > 1e-3  # away from lock the canonical angles are unique
    np.testing.assert_allclose(rot.euler_to_matrix(back[:400][free], order), m[:400][free], atol=1e-13)
    # and scipy agrees that the recovered angles describe the same rotation
    np.testing.assert_allclose(Rotation.from_euler(order, back).as_matrix(), m, atol=1e-12)


def _max_step(curve: np.ndarray) -> float:
    return float(np.abs(np.diff(curve, axis=0)).max())


@pytest.mark.parametrize("order", ORDERS)
def test_continuous_decomposition_through_gimbal_lock_and_180(order):
    """A smooth Euler path whose middle angle crosses +90 exactly at a frame and whose others cross +-180."""
    t = np.linspace(0.0, 1.0, 201)
    a = np.deg2rad(150 + 80 * t)  # 150 -> 230 degrees: through 180
    b = np.deg2rad(60 + 60 * t)  # 60 -> 120: exactly 90 at t = 0.5 (frame 100)
    c = np.deg2rad(-120 - 100 * np.sin(np.pi * t))  # down through -180 and back
    path = np.stack([a, b, c], axis=-1)
    assert abs(path[100, 1] - np.pi / 2) < 1e-15
    m = rot.euler_to_matrix(path, order)
    out = rot.matrix_to_euler_continuous(m, order, reference=path[0])
    np.testing.assert_allclose(rot.euler_to_matrix(out, order), m, atol=1e-12)
    assert _max_step(out) <= 3 * _max_step(path) + 1e-9
    # away from the lock the continuous curve is the path itself
    np.testing.assert_allclose(out[:90], path[:90], atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_continuous_decomposition_of_a_rotation_passing_180_degrees(order):
    """A rotation about a fixed axis from 120 to 300 degrees (the quaternion sign flips at 180)."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    angle = np.deg2rad(np.linspace(120, 300, 361))
    m = Rotation.from_rotvec(angle[:, None] * axis).as_matrix()
    out = rot.matrix_to_euler_continuous(m, order)
    np.testing.assert_allclose(rot.euler_to_matrix(out, order), m, atol=1e-12)
    assert _max_step(out) < np.deg2rad(5.0)  # 0.5 degree of rotation per frame


def test_continuous_keeps_extra_batch_dimensions_and_stays_at_lock():
    rng = np.random.default_rng(4)
    angles = rng.uniform(-1, 1, (50, 4, 3))
    angles[20:30, 2, 1] = np.pi / 2  # joint 2 sits at gimbal lock for ten frames
    angles[20:30, 2, 0] = 0.4
    m = rot.euler_to_matrix(angles, "ZXY")
    out = rot.matrix_to_euler_continuous(m, "ZXY")
    assert out.shape == (50, 4, 3)
    np.testing.assert_allclose(rot.euler_to_matrix(out, "ZXY"), m, atol=1e-12)
    steps = np.abs(np.diff(out, axis=0)).max()
    assert steps < 3 * np.abs(np.diff(angles, axis=0)).max() + 1e-9


def test_quaternions_against_scipy():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(500, 4))
    q[:5] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 1, 1, 0]]  # 180-degree cases too
    want = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy is scalar-last
    np.testing.assert_allclose(rot.quaternion_to_matrix(q), want, atol=1e-12)
    back = rot.matrix_to_quaternion(want)
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(back, axis=-1), 1.0, atol=1e-12)
    qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.abs(np.sum(back * qn, axis=-1)), 1.0, atol=1e-12)  # same up to sign
    np.testing.assert_allclose(rot.quaternion_to_matrix(back), want, atol=1e-12)


def test_axis_angle_against_scipy():
    rng = np.random.default_rng(6)
    v = rng.normal(size=(500, 3)) * rng.uniform(0, 3.1, (500, 1))
    v[:3] = [[0, 0, 0], [1e-9, 0, 0], [0, -3e-5, 2e-5]]
    want = Rotation.from_rotvec(v).as_matrix()
    np.testing.assert_allclose(rot.axis_angle_to_matrix(v), want, atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_axis_angle(want), Rotation.from_matrix(want).as_rotvec(), atol=1e-9)


@pytest.mark.parametrize("batch", [(), (1,), (3, 1, 2)])
def test_batch_shapes(batch):
    rng = np.random.default_rng(7)
    angles = rng.uniform(-1, 1, (*batch, 3))
    for order in ORDERS:
        m = rot.euler_to_matrix(angles, order)
        assert m.shape == (*batch, 3, 3)
        assert rot.matrix_to_euler(m, order).shape == (*batch, 3)
        np.testing.assert_allclose(rot.euler_to_matrix(rot.matrix_to_euler(m, order), order), m, atol=1e-12)
    m = rot.euler_to_matrix(angles, "XYZ")
    assert rot.matrix_to_quaternion(m).shape == (*batch, 4)
    assert rot.quaternion_to_matrix(rot.matrix_to_quaternion(m)).shape == (*batch, 3, 3)
    assert rot.matrix_to_axis_angle(m).shape == (*batch, 3)
    assert rot.axis_angle_to_matrix(angles).shape == (*batch, 3, 3)


def test_unknown_order_is_a_clear_error():
    with pytest.raises(ValueError, match="valid orders"):
        rot.euler_to_matrix(np.zeros(3), "XXY")


def test_axis_angle_gradient_under_jax_is_finite_at_zero_and_matches_finite_differences():
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    with jax.enable_x64(True):
        jac = jax.jit(jax.jacfwd(rot.axis_angle_to_matrix))
        grad_at_zero = np.asarray(jac(jnp.zeros(3)))
        assert np.all(np.isfinite(grad_at_zero))
        # at zero, dR/dv_k is the cross-product generator of axis k
        generators = np.zeros((3, 3, 3))  # [row, column, k]: the skew matrix [v]x = [[0,-z,y],[z,0,-x],[-y,x,0]]
        generators[2, 1, 0], generators[1, 2, 0] = 1.0, -1.0
        generators[0, 2, 1], generators[2, 0, 1] = 1.0, -1.0
        generators[1, 0, 2], generators[0, 1, 2] = 1.0, -1.0
        np.testing.assert_allclose(grad_at_zero, generators, atol=1e-12)
        grad_sum = jax.jit(jax.grad(lambda v: jnp.sum(rot.axis_angle_to_matrix(v) * jnp.arange(9.0).reshape(3, 3))))
        assert np.all(np.isfinite(np.asarray(grad_sum(jnp.zeros(3)))))
        rng = np.random.default_rng(8)
        for scale in (1e-6, 1e-4, 1e-2, 1.0):
            v = rng.normal(size=3) * scale
            h = 1e-6
            fd = np.stack(
                [
                    (Rotation.from_rotvec(v + h * e).as_matrix() - Rotation.from_rotvec(v - h * e).as_matrix())
                    / (2 * h)
                    for e in np.eye(3)
                ],
                axis=-1,
            )
            np.testing.assert_allclose(np.asarray(jac(jnp.asarray(v))), fd, atol=1e-7)
