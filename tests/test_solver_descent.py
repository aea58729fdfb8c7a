"""`solver.descent`: the structured Levenberg-Marquardt step against optimistix's own, and the row structure it
relies on (`Objective.dense_rows`), on one frame of a synthetic walk in float64."""

from __future__ import annotations

import numpy as np
import pytest

import solver
import synthetic


@pytest.fixture(scope="module")
def frame_problem():
    """A float64 objective, the data of frame 12 (noisy keypoints, so the robust loss is active) and a start ``x0``
    away from the truth, with the residual function."""
    import jax
    import jax.numpy as jnp

    from solver.objective import FrameData, Objective, Observed, camera_arrays

    motion = synthetic.builtin_motion("walk", duration=0.5, fps=30.0)
    capture = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=30.0), noise=synthetic.NoiseConfig(occlusion=False)
    )
    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        model = solver.build_model(motion.skeleton, capture.layout)
        obj = Objective(model, solver.FitConfig(), dtype=jnp.float64)
        n = model.kp_index.size
        pos, rot = motion.slice(12, 13).world_transforms()
        x0 = np.concatenate([pos[0, model.root], rng.normal(0.0, 0.05, 3), rng.normal(0.0, 0.3, obj.dim - 6)])
        dirs = rng.normal(size=(obj.num_bones, 3))
        data = FrameData(
            obs=Observed(
                xy=jnp.asarray(capture.clean.xy[12, model.kp_index] + rng.normal(0.0, 15.0, (n, 2))),
                w=jnp.asarray(rng.uniform(0.4, 1.0, n)),
                dirs=jnp.asarray(dirs / np.linalg.norm(dirs, axis=1, keepdims=True)),
                dir_w=jnp.asarray(rng.uniform(0.5, 2.0, obj.num_bones)),
            ),
            anchor=jnp.asarray(rot[0, model.root]),
            target=jnp.asarray(x0),
            pull=jnp.asarray(np.full(obj.dim, 0.3)),
        )
        cam = camera_arrays(capture.camera, dtype=np.float64)
    return obj, data, cam, x0


def test_rows_after_dense_rows_each_depend_on_one_unknown(frame_problem) -> None:
    import jax

    obj, data, cam, x0 = frame_problem
    with jax.enable_x64(True):
        jac = np.asarray(jax.jacfwd(lambda v: obj.residuals(v, (data, cam)))(x0))
    assert 0 < obj.dense_rows < jac.shape[0]
    per_row = np.sum(jac != 0.0, axis=1)
    assert np.all(per_row[obj.dense_rows :] <= 1), np.nonzero(per_row[obj.dense_rows :] > 1)
    assert per_row[: obj.dense_rows].max() > 1  # the reprojection rows are dense (the test would see a mix-up)


@pytest.mark.parametrize("steps", [10, 40, 150])
def test_solver_takes_the_steps_of_optimistix_levenberg_marquardt(frame_problem, steps: int) -> None:
    """Same trust-region decisions, same iterates: after 10 and 40 steps and when converged (about 100 steps from
    this start; the first few are rejected while the trust region shrinks) ours (structured normal equations, the
    Jacobian in closed form at accepted points, `Objective.jacobian`) and optimistix's (the linearisation at every
    trial point, the generic normal-equations solve) agree."""
    import jax
    import lineax as lx
    import optimistix as optx

    from solver.descent import LevenbergMarquardt

    obj, data, cam, x0 = frame_problem
    generic = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5, linear_solver=lx.Normal(lx.Cholesky()))
    ours = LevenbergMarquardt(rtol=1e-5, atol=1e-5, dense_rows=obj.dense_rows, jacobian=obj.jacobian)
    out = []
    with jax.enable_x64(True):
        for lm in (generic, ours):
            sol = optx.least_squares(
                obj.residuals, lm, jax.numpy.asarray(x0), args=(data, cam), max_steps=steps, throw=False
            )
            out.append((np.asarray(sol.value), int(sol.stats["num_steps"]), sol.result == optx.RESULTS.successful))
    (x_g, n_g, ok_g), (x_o, n_o, ok_o) = out
    assert n_g == n_o and bool(ok_g) == bool(ok_o)
    assert np.abs(x_o - x0).max() > 1e-3  # it moved
    np.testing.assert_allclose(x_o, x_g, rtol=0, atol=1e-7)
    if steps == 150:
        assert bool(ok_o) and n_o < 150


def test_first_step_is_damped_by_the_initial_damping(frame_problem) -> None:
    """With ``initial_damping = D`` the first step from ``x0`` is ``-(J^T J + D I)^-1 J^T r`` (computed here with
    numpy from the full Jacobian); two solver steps = the initial evaluation plus that step, accepted."""
    import jax
    import optimistix as optx

    from solver.descent import LevenbergMarquardt

    obj, data, cam, x0 = frame_problem
    damping = 1e4
    with jax.enable_x64(True):

        def residuals(v):
            return obj.residuals(v, (data, cam))

        jac = np.asarray(jax.jacfwd(residuals)(x0))
        r = np.asarray(residuals(x0))
        lm = LevenbergMarquardt(
            rtol=1e-5, atol=1e-5, dense_rows=obj.dense_rows, jacobian=obj.jacobian, initial_damping=damping
        )
        sol = optx.least_squares(obj.residuals, lm, jax.numpy.asarray(x0), args=(data, cam), max_steps=2, throw=False)
        x1 = np.asarray(sol.value)
        expected = x0 - np.linalg.solve(jac.T @ jac + damping * np.eye(x0.size), jac.T @ r)
        assert np.sum(np.asarray(residuals(expected)) ** 2) < np.sum(r**2)  # a descent step, so it is accepted
    np.testing.assert_allclose(x1, expected, rtol=0, atol=1e-9)
