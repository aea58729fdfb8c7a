"""Levenberg-Marquardt for the per-frame solves: optimistix's trust-region Gauss-Newton with a descent that knows
the residuals' structure.

The step is optimistix's damped Newton step, ``dx = -(J^T J + lambda I)^-1 J^T r`` with ``lambda = 1 / step_size``
(`optimistix.DampedNewtonDescent`), and optimistix's `ClassicalTrustRegion` adapts ``step_size`` and decides
acceptance and termination, as in `optimistix.LevenbergMarquardt`. What differs is how the step is computed: the
generic descent materialises the damped ``[J; sqrt(lambda) I]`` at every step and multiplies it out in full, while
most of a frame's residual rows (the pose prior and the pull toward a target) depend on a single unknown each, so
their share of ``J^T J`` is a diagonal. `NormalEquationsDescent` forms ``J^T J`` once per linearisation from the
dense rows and the diagonal of the rest, and solves each damped system by Cholesky (positive definite for any
``lambda > 0``). On a frame (48 unknowns, 171 residuals of which 81 are dense) a step costs about 1.5x less.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx


class _State(eqx.Module):
    normal: Any  # J^T J [dim, dim]
    gradient: Any  # J^T r [dim]


class NormalEquationsDescent(optx.AbstractDescent):
    """Damped Gauss-Newton steps for residual vectors whose rows from ``dense_rows`` on each depend on one unknown.

    ``dense_rows``: how many leading rows may depend on any unknowns; every later row must depend on at most one
    (checked by a test against the generic descent, not at run time). Unknowns and residuals are flat vectors.
    ``jacobian(y, args) -> [m, dim]``: the residuals' Jacobian at ``y`` (``args``: the residual function's); None
    materialises optimistix's linearisation instead.
    """

    dense_rows: int = eqx.field(static=True)
    jacobian: Callable[[Any, Any], Any] | None = eqx.field(static=True, default=None)
    args: Any = None

    def init(self, y: Any, f_info_struct: optx.FunctionInfo.ResidualJac) -> _State:
        n = y.shape[0]
        return _State(jnp.zeros((n, n), y.dtype), jnp.zeros(n, y.dtype))

    def query(self, y: Any, f_info: optx.FunctionInfo.ResidualJac, state: _State) -> _State:
        del state
        # [m, dim]: in closed form when given (materialising the linearisation pushes dim tangents through it)
        jac = f_info.jac.as_matrix() if self.jacobian is None else self.jacobian(y, self.args)
        dense, single = jac[: self.dense_rows], jac[self.dense_rows :]
        normal = dense.T @ dense + jnp.diag(jnp.sum(single * single, axis=0))
        return _State(normal, jac.T @ f_info.residual)

    def step(self, step_size: Any, state: _State) -> tuple[Any, optx.RESULTS]:
        # as optimistix.DampedNewtonDescent: lambda = 1 / step_size, the largest float for a vanishing step size
        pred = step_size > jnp.finfo(step_size.dtype).eps
        lam = jnp.where(pred, 1.0 / jnp.where(pred, step_size, 1.0), jnp.finfo(step_size.dtype).max)
        n = state.gradient.shape[0]
        factor = jax.scipy.linalg.cho_factor(state.normal + lam * jnp.eye(n, dtype=state.normal.dtype), lower=True)
        dx = -jax.scipy.linalg.cho_solve(factor, state.gradient)
        ok = jnp.all(jnp.isfinite(dx))
        return jnp.where(ok, dx, 0.0), optx.RESULTS.where(
            ok, optx.RESULTS.successful, optx.RESULTS.nonlinear_divergence
        )


class DampedTrustRegion(optx.ClassicalTrustRegion):
    """`optimistix.ClassicalTrustRegion` whose first step size is ``1 / initial_damping`` instead of 1.

    The step size is the inverse of Levenberg-Marquardt's damping. Starting at 1 means nearly undamped Gauss-Newton
    steps on this problem (``J^T J`` has entries of 1e3 to 1e6: pixels per radian or per metre, squared), which
    leave the start at once. For a start that carries a hypothesis (a facing of the multi-start, the tracking
    prediction) a damped first step keeps the solve in that hypothesis' basin (`FitConfig.start_damping`).
    Measured (round trip, 90 cases, MPJPE clean / realistic / hard; the real 100-frame clip's reprojection RMSE):
    all solves starting at 1: 35.3 / 51.4 / 75.1 mm, 9.0 px; all at 1e4: 28.7 / 49.0 / 73.3 mm, 13.0 px; multi-start
    and tracking at 1e4, the rest at 1: 30.4 / 50.0 / 74.3 mm, 7.3 px.
    """

    initial_damping: float = 1.0

    def init(self, y: Any, f_info_struct: Any) -> Any:
        state = super().init(y, f_info_struct)
        return eqx.tree_at(lambda s: s.step_size, state, jnp.asarray(1.0 / self.initial_damping, state.step_size.dtype))


def _quiet(**kwargs: Any) -> None:
    del kwargs


class LevenbergMarquardt(optx.AbstractGaussNewton):
    """`optimistix.LevenbergMarquardt` with `NormalEquationsDescent` as its descent and `DampedTrustRegion` as its
    search (``initial_damping=1`` takes exactly optimistix's steps); ``jacobian`` and ``args``: the descent's
    closed-form Jacobian (the same ``args`` as the residual function's)."""

    rtol: float
    atol: float
    norm: Callable[[Any], Any]
    descent: NormalEquationsDescent
    search: DampedTrustRegion
    verbose: Callable[..., None]

    def __init__(
        self,
        rtol: float,
        atol: float,
        dense_rows: int,
        initial_damping: float = 1.0,
        norm: Callable[[Any], Any] = optx.max_norm,
        jacobian: Callable[[Any, Any], Any] | None = None,
        args: Any = None,
    ):
        self.rtol = rtol
        self.atol = atol
        self.norm = norm
        self.descent = NormalEquationsDescent(dense_rows, jacobian, args)
        self.search = DampedTrustRegion(initial_damping=initial_damping)
        self.verbose = _quiet
