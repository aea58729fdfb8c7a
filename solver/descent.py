"""Levenberg-Marquardt for the per-frame solves: optimistix's trust region, with steps and a Jacobian that know
the residuals' structure.

The iterates are those of `optimistix.LevenbergMarquardt` (tested to 1e-7 in float64): the damped Newton step
``dx = -(J^T J + lambda I)^-1 J^T r`` with ``lambda = 1 / step_size`` (`optimistix.DampedNewtonDescent`), the step
size adapted and steps accepted by optimistix's `ClassicalTrustRegion`, Cauchy termination. Two things differ:

- the step (`NormalEquationsDescent`): the generic descent materialises the damped ``[J; sqrt(lambda) I]`` at every
  step and multiplies it out in full, while most of a frame's residual rows (the pose prior and the pull toward a
  target) depend on a single unknown each, so their share of ``J^T J`` is a diagonal; it forms ``J^T J`` once per
  accepted point from the dense rows and the diagonal of the rest and solves each damped system by Cholesky
  (`spd_solve`; positive definite for any ``lambda > 0``): on a frame (48 unknowns, 171 residuals of which 81 are
  dense) a step costs about 1.5x less;
- the Jacobian (`LevenbergMarquardt`): optimistix's Gauss-Newton linearises the residual function at every trial
  point (``jax.linearize``) and pushes the trial step through the linearisation for the trust region's predicted
  reduction; here the residuals are evaluated at the trial point and the Jacobian, in closed form
  (`solver.objective.Objective.jacobian`), only where a step is accepted, and the predicted reduction multiplies
  by that matrix. Measured on this 2-core machine, same hour: the real clip's tracking (single-frame solves)
  0.25 -> 0.19 s, the solver benchmark 138 -> 169 frames/s, its cold compile 22.8 -> 17.2 s (the linearisation
  and its derivative rules are no longer compiled); batched solves unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx


class _State(eqx.Module):
    normal: Any  # J^T J [dim, dim]
    gradient: Any  # J^T r [dim]


def structured_normal(jac: Any, dense_rows: int) -> Any:
    """``J^T J [dim, dim]`` of ``J [m, dim]`` whose rows from ``dense_rows`` on each depend on one unknown: the dense
    rows' product plus the diagonal of the rest."""
    dense, single = jac[:dense_rows], jac[dense_rows:]
    return dense.T @ dense + jnp.diag(jnp.sum(single * single, axis=0))


class NormalEquationsDescent(optx.AbstractDescent):
    """Damped Gauss-Newton steps for residual vectors whose rows from ``dense_rows`` on each depend on one unknown.

    ``dense_rows``: how many leading rows may depend on any unknowns; every later row must depend on at most one
    (checked by a test against the generic descent, not at run time). Unknowns and residuals are flat vectors; the
    Jacobian is materialised from ``f_info.jac`` (a matrix operator in `LevenbergMarquardt`: free).
    """

    dense_rows: int = eqx.field(static=True)

    def init(self, y: Any, f_info_struct: optx.FunctionInfo.ResidualJac) -> _State:
        n = y.shape[0]
        return _State(jnp.zeros((n, n), y.dtype), jnp.zeros(n, y.dtype))

    def query(self, y: Any, f_info: optx.FunctionInfo.ResidualJac, state: _State) -> _State:
        del state, y
        jac = f_info.jac.as_matrix()  # [m, dim]
        return _State(structured_normal(jac, self.dense_rows), jac.T @ f_info.residual)

    def step(self, step_size: Any, state: _State) -> tuple[Any, optx.RESULTS]:
        # as optimistix.DampedNewtonDescent: lambda = 1 / step_size, the largest float for a vanishing step size
        pred = step_size > jnp.finfo(step_size.dtype).eps
        lam = jnp.where(pred, 1.0 / jnp.where(pred, step_size, 1.0), jnp.finfo(step_size.dtype).max)
        n = state.gradient.shape[0]
        dx = -spd_solve(state.normal + lam * jnp.eye(n, dtype=state.normal.dtype), state.gradient)
        ok = jnp.all(jnp.isfinite(dx))
        return jnp.where(ok, dx, 0.0), optx.RESULTS.where(
            ok, optx.RESULTS.successful, optx.RESULTS.nonlinear_divergence
        )


def _spd_solve_one(a: Any, b: Any) -> Any:
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a, lower=True), b)


@jax.custom_batching.custom_vmap
def spd_solve(a: Any, b: Any) -> Any:
    """``a^-1 b`` for a symmetric positive definite ``a [n, n]`` and ``b [n]``, by Cholesky. Batched (under
    `jax.vmap`) on CPU it factorises one matrix after another (`jax.lax.map`) instead of calling LAPACK's batched
    kernel, which spreads the batch over XLA's thread pool and deadlocks when two devices run it at once (see
    `solver.devices`); elsewhere it is the plain batched solve."""
    return _spd_solve_one(a, b)


@spd_solve.def_vmap
def _spd_solve_vmap(axis_size: int, in_batched: Any, a: Any, b: Any) -> tuple[Any, bool]:
    a = a if in_batched[0] else jnp.broadcast_to(a, (axis_size, *a.shape))
    b = b if in_batched[1] else jnp.broadcast_to(b, (axis_size, *b.shape))
    if jax.default_backend() == "cpu":
        return jax.lax.map(lambda ab: _spd_solve_one(*ab), (a, b)), True
    return jax.vmap(_spd_solve_one)(a, b), True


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


class _SolverState(eqx.Module):
    first_step: Any  # bool []
    y_eval: Any  # the point being tried [dim]
    search_state: Any
    residual: Any  # at the last accepted point [m]
    jac: Any  # at the last accepted point [m, dim]
    aux: Any
    descent_state: _State
    terminate: Any
    result: optx.RESULTS


class LevenbergMarquardt(optx.AbstractLeastSquaresSolver):
    """`optimistix.LevenbergMarquardt`'s iterates (see the module docstring) for flat residuals ``fn(y, args)
    [m]`` of flat unknowns ``y [dim]`` with a closed-form ``jacobian(y, args) -> [m, dim]``, evaluated where a step
    is accepted. ``initial_damping``: the damping of the first step (`DampedTrustRegion`; a traced scalar is fine;
    1 takes optimistix's own steps); ``dense_rows``: `NormalEquationsDescent`'s."""

    rtol: float
    atol: float
    dense_rows: int = eqx.field(static=True)
    jacobian: Callable[[Any, Any], Any] = eqx.field(static=True)
    initial_damping: Any = 1.0
    norm: Callable[[Any], Any] = eqx.field(static=True, default=optx.max_norm)

    @property
    def _descent(self) -> NormalEquationsDescent:
        return NormalEquationsDescent(self.dense_rows)

    @property
    def _search(self) -> DampedTrustRegion:
        return DampedTrustRegion(initial_damping=self.initial_damping)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags) -> _SolverState:
        del fn, args, options, tags
        m, n = f_struct.shape[0], y.shape[0]
        info = optx.FunctionInfo.ResidualJac(
            jnp.zeros(f_struct.shape, f_struct.dtype), lx.MatrixLinearOperator(jnp.zeros((m, n), y.dtype))
        )
        return _SolverState(
            first_step=jnp.array(True),
            y_eval=y,
            search_state=self._search.init(y, info),
            residual=info.residual,
            jac=info.jac.as_matrix(),
            aux=jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), aux_struct),
            descent_state=self._descent.init(y, info),
            terminate=jnp.array(False),
            result=optx.RESULTS.successful,
        )

    def step(self, fn, y, args, options, state: _SolverState, tags):
        del options, tags
        residual, aux = fn(state.y_eval, args)
        last = optx.FunctionInfo.ResidualJac(state.residual, lx.MatrixLinearOperator(state.jac))
        trial = optx.FunctionInfo.ResidualJac(residual, last.jac)  # the search reads the trial's residuals only
        step_size, accept, search_result, search_state = self._search.step(
            state.first_step, y, state.y_eval, last, trial, state.search_state
        )

        def accepted(descent_state: _State) -> tuple[Any, ...]:
            jac = self.jacobian(state.y_eval, args)
            info = optx.FunctionInfo.ResidualJac(residual, lx.MatrixLinearOperator(jac))
            descent_state = self._descent.query(state.y_eval, info, descent_state)
            done = _small(self.rtol, self.atol, self.norm, state.y_eval, state.y_eval - y) & _small(
                self.rtol, self.atol, self.norm, residual, residual - state.residual
            )
            return state.y_eval, residual, jac, aux, descent_state, done

        def rejected(descent_state: _State) -> tuple[Any, ...]:
            return y, state.residual, state.jac, state.aux, descent_state, jnp.array(False)

        y, residual, jac, aux, descent_state, terminate = jax.lax.cond(accept, accepted, rejected, state.descent_state)
        y_descent, descent_result = self._descent.step(step_size, descent_state)
        result = optx.RESULTS.where(search_result == optx.RESULTS.successful, descent_result, search_result)
        new = _SolverState(
            first_step=jnp.array(False),
            y_eval=y + y_descent,
            search_state=search_state,
            residual=residual,
            jac=jac,
            aux=aux,
            descent_state=descent_state,
            terminate=terminate,
            result=result,
        )
        return y, new, jax.tree.map(lambda a, b: jnp.where(state.first_step, a, b), aux, state.aux)

    def terminate(self, fn, y, args, options, state: _SolverState, tags):
        return state.terminate, state.result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


def _small(rtol: float, atol: float, norm: Callable[[Any], Any], value: Any, diff: Any) -> Any:
    """Cauchy's criterion: ``|diff| < atol + rtol |value|`` in ``norm`` (optimistix's termination test)."""
    return norm(jnp.abs(diff) / (atol + rtol * jnp.abs(value))) < 1
