"""The per-frame objective's derivatives: its gradient, the closed-form keypoint Jacobian and the full residual
Jacobian (forward mode through the analytic rules, and the closed form the solves use) against central differences,
in float64, on the built-in walk's skeleton (one frame of a synthetic capture, camera known).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import walk_capture

import bvh
import solver
import synthetic


@pytest.fixture(scope="module")
def capture() -> synthetic.SyntheticCapture:
    return walk_capture()


# --- gradients --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def objective_parts(capture: synthetic.SyntheticCapture):
    """A float64 objective of frame 10, its frame data, and the true pose there as unknowns ``[dim]``."""
    import jax
    import jax.numpy as jnp

    from bvh.rotations import matrix_to_axis_angle
    from solver.objective import Objective, camera_arrays

    with jax.enable_x64(True):
        skeleton = capture.motion.skeleton
        model = solver.build_model(skeleton, capture.layout)
        obj = Objective(model, solver.FitConfig(), dtype=jnp.float64)
        frame = capture.motion.slice(10, 11)
        pos, rot = frame.world_transforms()
        local = frame.local_rotations()[0]
        x_true = np.zeros(obj.dim)
        x_true[:3] = pos[0, model.root]
        x_true[6:] = matrix_to_axis_angle(local[model.free]).reshape(-1)
        rng = np.random.default_rng(3)
        data = _frame_data(obj, rng, capture.clean.xy[10, model.kp_index], 3.0, rot[0, model.root], x_true)
        cam = camera_arrays(capture.camera, dtype=np.float64)

        def cost(x):
            r = obj.residuals(x, (data, cam))
            return jnp.sum(r * r)

        return jax.jit(cost), jax.jit(jax.grad(cost)), x_true


def _frame_data(obj, rng: np.random.Generator, xy: np.ndarray, noise_px: float, anchor: np.ndarray, x: np.ndarray):
    """One frame's `FrameData` for ``obj``: the keypoints ``xy [n, 2]`` with ``noise_px`` of noise, random weights,
    prior directions and pulls, the ``anchor`` rotation and a target near the unknowns ``x``."""
    import jax.numpy as jnp

    from solver.objective import FrameData, Observed

    n = xy.shape[0]
    return FrameData(
        obs=Observed(
            xy=jnp.asarray(xy + rng.normal(0.0, noise_px, (n, 2))),
            w=jnp.asarray(rng.uniform(0.4, 1.0, n)),
            dirs=jnp.asarray(_unit_rows(rng, obj.num_bones)),
            dir_w=jnp.asarray(rng.uniform(5.0, 50.0, obj.num_bones)),
        ),
        anchor=jnp.asarray(anchor),
        target=jnp.asarray(x + rng.normal(0.0, 0.05, obj.dim)),
        pull=jnp.asarray(rng.uniform(0.5, 2.0, obj.dim)),
    )


def _unit_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random unit vectors ``[n, 3]``."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _central_differences(cost, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    out = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        out[i] = (float(cost(x + e)) - float(cost(x - e))) / (2 * h)
    return out


@pytest.mark.parametrize("where", ["rest", "near_rest", "random"])
def test_objective_gradient_matches_finite_differences(objective_parts, where: str) -> None:
    import jax

    cost, grad, x_true = objective_parts
    rng = np.random.default_rng({"rest": 0, "near_rest": 1, "random": 2}[where])
    x = x_true.copy()
    if where == "rest":
        x[3:] = 0.0  # every rotation exactly zero: the axis-angle map's singular point
    elif where == "near_rest":
        x[3:] = rng.normal(0.0, 1e-5, x.size - 3)
    else:
        x[:3] += rng.normal(0.0, 0.05, 3)
        x[3:] = rng.normal(0.0, 0.4, x.size - 3)
    with jax.enable_x64(True):
        g = np.asarray(grad(x))
        fd = _central_differences(cost, x)
    assert np.all(np.isfinite(g))
    scale = max(np.abs(fd).max(), 1.0)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-5 * scale)


def test_closed_form_keypoint_jacobian_matches_central_differences(capture: synthetic.SyntheticCapture) -> None:
    """`Objective.keypoints_world_jacobian` (what the foot contacts differentiate: the ankles' world positions) at a
    random pose, against central differences of the keypoints' world positions."""
    import jax
    import jax.numpy as jnp

    from solver.objective import Objective

    with jax.enable_x64(True):
        model = solver.build_model(capture.motion.skeleton, capture.layout)
        obj = Objective(model, solver.FitConfig(), dtype=jnp.float64)
        rng = np.random.default_rng(4)
        x = np.r_[0.1, 0.9, 3.0, rng.normal(0.0, 0.4, obj.dim - 3)]
        anchor = jnp.asarray(bvh.rotations.axis_angle_to_matrix(np.array([0.2, -1.1, 0.3])))
        index = np.array([15, 16, 0, 9])  # the ankles, the nose, a wrist
        p, jac = (np.asarray(a) for a in obj.keypoints_world_jacobian(jnp.asarray(x), anchor, index))
        np.testing.assert_allclose(p, np.asarray(obj.keypoints_world(jnp.asarray(x), anchor))[index], atol=1e-12)
        h = 1e-6
        fd = np.zeros_like(jac)
        for i in range(x.size):
            e = np.zeros_like(x)
            e[i] = h
            plus, minus = (np.asarray(obj.keypoints_world(jnp.asarray(x + s * e), anchor))[index] for s in (1, -1))
            fd[..., i] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=1e-7)


# --- the round trip ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["random", "rest"])
def test_residual_jacobian_matches_finite_differences_with_a_reference_pose(capture, where: str) -> None:
    """The residuals' derivatives on a skeleton whose reference pose is not the rest pose (every joint turned), at
    a random pose (flexion limits and the arm range active) and at every rotation zero (the axis-angle map's
    singular point): the full Jacobian in forward mode through the analytic forward-kinematics rule
    (`Objective._points_jvp`) and the closed-form one the solves use (`Objective.jacobian`), each against central
    differences, in float64."""
    import jax
    import jax.numpy as jnp

    from bvh.rotations import axis_angle_to_matrix
    from solver.objective import Objective, camera_arrays

    rng = np.random.default_rng(8)
    skeleton = capture.motion.skeleton
    reference = axis_angle_to_matrix(rng.normal(0.0, 0.3, (skeleton.num_joints, 3)))
    with jax.enable_x64(True):
        model = solver.build_model(skeleton, capture.layout, reference=reference)
        obj = Objective(model, solver.FitConfig(), dtype=jnp.float64)
        n = model.kp_index.size
        x = np.concatenate([[0.1, 0.9, -0.2], rng.normal(0.0, 0.9, obj.dim - 3)])
        if where == "rest":
            x[3:] = 0.0
        anchor = axis_angle_to_matrix(rng.normal(0.0, 0.5, 3))
        data = _frame_data(obj, rng, capture.clean.xy[5, model.kp_index], 20.0, anchor, x)
        cam = camera_arrays(capture.camera, dtype=np.float64)

        def residuals(v):
            return obj.residuals(v, (data, cam))

        forward_mode = np.asarray(jax.jit(jax.jacfwd(residuals))(x))
        closed_form = np.asarray(jax.jit(obj.jacobian)(x, (data, cam)))
        h = 1e-6
        fd = np.stack(
            [(np.asarray(residuals(x + h * e)) - np.asarray(residuals(x - h * e))) / (2 * h) for e in np.eye(x.size)],
            axis=1,
        )
    n_limits = 2 * obj.limit_free.size
    limit_rows = slice(3 * n + 3 * obj.hinge_free.size, 3 * n + 3 * obj.hinge_free.size + n_limits)
    if where == "random":
        assert np.abs(fd[limit_rows]).max() > 1.0, "some flexion limit is active at this pose"
    for jac in (forward_mode, closed_form):
        assert jac.shape == fd.shape and np.all(np.isfinite(jac))
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
