"""The whole-sequence solve: `solver.sequence.solve_sequence` on problems whose minimiser is known independently (a
linear least-squares problem solved densely with numpy; a nonlinear one against scipy's `least_squares` on the
stacked residuals), its robust and adapted acceleration weights, windows, and held contact points (the reference
pose: test_solver_reference.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from solver import sequence


def _linear_problem(seed: int, n: int, m: int, dim: int):
    """Per frame ``m`` linear residuals ``a_t x_t - b_t`` of ``dim`` unknowns: ``(a, b, linearize)``."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, m, dim))
    b = rng.normal(size=(n, m))

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return sequence.normal_equations(np.einsum("fmi,fi->fm", a[frames], x) - b[frames], a[frames])

    return a, b, linearize


def _dense_solution(a: np.ndarray, b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The same problem stacked densely and solved by numpy: block-diagonal data rows and the second-difference rows,
    weighted per unknown ``[dim]`` or per row and unknown ``[n - 2, dim]``."""
    n, m, dim = a.shape
    rows = np.broadcast_to(weights, (n - 2, dim))
    big = np.zeros((n * m, n * dim))
    for t in range(n):
        big[t * m : (t + 1) * m, t * dim : (t + 1) * dim] = a[t]
    d = np.zeros(((n - 2) * dim, n * dim))
    for t in range(n - 2):
        for k in range(dim):
            for j, c in enumerate((1.0, -2.0, 1.0)):
                d[t * dim + k, (t + j) * dim + k] = c * rows[t, k]
    rhs = np.concatenate([b.reshape(-1), np.zeros((n - 2) * dim)])
    return np.linalg.lstsq(np.vstack([big, d]), rhs, rcond=None)[0].reshape(n, dim)


def test_linear_problem_matches_the_dense_least_squares_solution() -> None:
    n, m, dim = 23, 7, 4
    a, b, linearize = _linear_problem(0, n, m, dim)
    weights = np.random.default_rng(0).uniform(0.5, 3.0, dim)
    x, info = sequence.solve_sequence(linearize, np.zeros((n, dim)), weights, iterations=50, tol=1e-14)
    np.testing.assert_allclose(x, _dense_solution(a, b, weights), atol=1e-6)
    assert info["cost"] < info["cost0"]


def test_windows_of_a_long_sequence_agree_with_one_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    n, m, dim = 90, 5, 3
    a = rng.normal(size=(n, m, dim))
    b = np.cumsum(rng.normal(size=(n, m)), axis=0)

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return sequence.normal_equations(np.einsum("fmi,fi->fm", a[frames], x) - b[frames], a[frames])

    weights = np.full(dim, 2.0)
    whole, _ = sequence.solve_sequence(linearize, np.zeros((n, dim)), weights, iterations=50, tol=1e-14)
    monkeypatch.setattr(sequence, "WINDOW", 30)
    monkeypatch.setattr(sequence, "OVERLAP", 15)
    windowed, _ = sequence.solve_sequence(linearize, np.zeros((n, dim)), weights, iterations=50, tol=1e-14)
    # the banded solve's influence decays fast along time: 15 frames of context leave a tiny difference
    assert np.max(np.abs(windowed - whole)) < 1e-3 * np.max(np.abs(whole))


def test_nonlinear_problem_reaches_scipy_least_squares_minimum() -> None:
    rng = np.random.default_rng(2)
    n, dim = 15, 2
    target = rng.normal(size=(n, 2))
    weights = np.array([1.5, 0.7])

    def residual(x: np.ndarray) -> np.ndarray:  # [n, 3] per frame: a smooth nonlinear map of x_t
        return np.stack([np.sin(x[:, 0]) + x[:, 1] - target[:, 0], x[:, 0] * x[:, 1] - target[:, 1], 0.3 * x[:, 0]], 1)

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert frames.size == n  # one window
        jac = np.zeros((n, 3, dim))
        jac[:, 0, 0], jac[:, 0, 1] = np.cos(x[:, 0]), 1.0
        jac[:, 1, 0], jac[:, 1, 1] = x[:, 1], x[:, 0]
        jac[:, 2, 0] = 0.3
        return sequence.normal_equations(residual(x), jac)

    x0 = np.full((n, dim), 0.3)
    x, _ = sequence.solve_sequence(linearize, x0, weights, iterations=100, tol=1e-14)

    def stacked(v: np.ndarray) -> np.ndarray:
        v = v.reshape(n, dim)
        acc = (v[2:] - 2 * v[1:-1] + v[:-2]) * weights
        return np.concatenate([residual(v).reshape(-1), acc.reshape(-1)])

    ref = least_squares(stacked, x0.reshape(-1), xtol=1e-12, ftol=1e-12, gtol=1e-12)
    assert np.sum(stacked(x.reshape(-1)) ** 2) <= np.sum(ref.fun**2) * (1 + 1e-6) + 1e-9
    np.testing.assert_allclose(x.reshape(-1), ref.x, atol=1e-4)


def _observed_directly(target: np.ndarray):
    """``linearize`` for residuals ``x_t - target_t`` (each frame observes its unknowns, Jacobian the identity)."""
    dim = target.shape[1]

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return sequence.normal_equations(x - target[frames], np.broadcast_to(np.eye(dim), (frames.size, dim, dim)))

    return linearize


def _step_with_noise(n: int, dim: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``[n, dim]`` twice: slow ramps with a sudden jump of 4 in the middle, and the same with noise of 0.05."""
    t = np.arange(n)[:, None]
    clean = 0.02 * t * np.arange(1, dim + 1) + 4.0 * (t >= n // 2)
    return clean, clean + 0.05 * np.random.default_rng(seed).normal(size=(n, dim))


def test_robust_acceleration_reaches_the_minimum_of_the_cauchy_objective() -> None:
    """With ``robust`` the acceleration term is Cauchy's ``c^2 log(1 + z^2 / c^2)`` of the weighted acceleration
    ``z``: the iteratively reweighted solve reaches the minimum that a general minimiser (scipy's BFGS on the same
    cost, written out here) finds from the same start."""
    from scipy.optimize import minimize

    n, dim, c = 24, 2, 0.5
    _, target = _step_with_noise(n, dim, seed=4)
    weights = np.array([3.0, 1.5])

    def cost(v: np.ndarray) -> float:
        x = v.reshape(n, dim)
        z = (x[2:] - 2 * x[1:-1] + x[:-2]) * weights
        return float(np.sum((x - target) ** 2) + np.sum(c**2 * np.log1p(z**2 / c**2)))

    x, info = sequence.solve_sequence(_observed_directly(target), target, weights, iterations=200, tol=1e-15, robust=c)
    ref = minimize(cost, target.reshape(-1), method="BFGS", options={"gtol": 1e-10, "maxiter": 10_000})
    assert info["cost"] == pytest.approx(cost(x.reshape(-1)), rel=1e-12)
    assert cost(x.reshape(-1)) <= ref.fun * (1 + 1e-7)
    np.testing.assert_allclose(x.reshape(-1), ref.x, atol=1e-4)


def test_robust_acceleration_keeps_a_sudden_move_that_the_quadratic_one_smears() -> None:
    """A jump between two frames is a large acceleration: the quadratic penalty spreads it over its neighbours,
    the Cauchy one (same weight for small accelerations) lets it through and still smooths the noise around it."""
    n, dim = 60, 1
    clean, target = _step_with_noise(n, dim, seed=5)
    weights = np.array([6.0])
    linearize = _observed_directly(target)
    quad, _ = sequence.solve_sequence(linearize, target, weights, iterations=100, tol=1e-14)
    robust, _ = sequence.solve_sequence(linearize, target, weights, iterations=100, tol=1e-14, robust=1.0)
    near = slice(n // 2 - 3, n // 2 + 3)
    assert np.max(np.abs(robust[near] - clean[near])) < 0.25 * np.max(np.abs(quad[near] - clean[near]))
    far = np.r_[5 : n // 2 - 5, n // 2 + 5 : n - 5]
    assert np.sqrt(np.mean((robust[far] - clean[far]) ** 2)) < np.sqrt(np.mean((target[far] - clean[far]) ** 2))


def test_increments_on_a_moving_anchor_are_smoothed_as_the_whole_values() -> None:
    """``offset`` is the anchor's own acceleration: unknowns ``x = u - anchor`` solved with it reach exactly the
    smooth ``u`` of the problem posed on ``u`` itself (robust or not), while without it the result keeps the
    anchor's wiggles (the penalty then smooths the increment, not the value: what the root rotation's anchors did)."""
    n, dim = 40, 2
    _, target = _step_with_noise(n, dim, seed=6)
    anchor = 0.3 * np.sin(np.arange(n)[:, None] * np.array([2.1, 2.9]))  # fast wiggles, nowhere in the target
    weights = np.array([5.0, 2.0])
    offset = anchor[2:] - 2.0 * anchor[1:-1] + anchor[:-2]
    for robust in (0.0, 1.0):
        direct, _ = sequence.solve_sequence(
            _observed_directly(target), target, weights, iterations=200, tol=1e-15, robust=robust
        )
        anchored, _ = sequence.solve_sequence(
            _observed_directly(target - anchor),
            target - anchor,
            weights,
            iterations=200,
            tol=1e-15,
            robust=robust,
            offset=offset,
        )
        np.testing.assert_allclose(anchored + anchor, direct, atol=1e-7)
        ignored, _ = sequence.solve_sequence(
            _observed_directly(target - anchor), target - anchor, weights, iterations=200, tol=1e-15, robust=robust
        )
        assert np.sqrt(np.mean((ignored + anchor - direct) ** 2)) > 0.05
    with pytest.raises(ValueError, match="offset has shape"):
        sequence.solve_sequence(_observed_directly(target), target, weights, offset=offset[1:])


def test_adapted_weights_follow_each_unknowns_own_acceleration() -> None:
    """`adapted_weights` scales each unknown by ``spread * median / own`` RMS weighted acceleration, within
    `ADAPT_RANGE` (computed here from its definition); a second solve with them comes closer to the truth for a
    still unknown, a slowly drifting one and a fast one alike, where one weight for all smoothed the fast one
    flat and the others too little."""
    n = 90
    t = np.arange(n)
    truth = np.stack([np.full(n, 0.3), np.sin(2 * np.pi * t / 12.0), 0.01 * t], axis=1)
    target = truth + 0.1 * np.random.default_rng(7).normal(size=truth.shape)
    linearize = _observed_directly(target)
    weights = np.full(3, 4.0)
    once, _ = sequence.solve_sequence(linearize, target, weights, iterations=100, tol=1e-14)
    adapted = sequence.adapted_weights(once, weights, 2.0)
    acc = once[2:] - 2 * once[1:-1] + once[:-2]
    level = np.sqrt(np.mean((acc * weights) ** 2, axis=0))
    lo, hi = sequence.ADAPT_RANGE
    expected = weights * np.sqrt(np.clip((2.0 * np.median(level) / level) ** 2, lo, hi))
    np.testing.assert_allclose(adapted, expected, rtol=1e-12)
    assert np.argmin(adapted) == 1 and adapted[1] == pytest.approx(weights[1] * np.sqrt(lo))  # the sine: lightest
    twice, _ = sequence.solve_sequence(linearize, once, adapted, iterations=100, tol=1e-14)
    error = lambda x: np.sqrt(np.mean((x - truth) ** 2, axis=0))  # noqa: E731
    assert np.all(error(twice) < 0.9 * error(once))
    # an offset counts as part of the acceleration (the root's anchors), here exactly cancelling the wiggle
    wiggle = 0.2 * np.sin(t[:, None] * np.array([1.3, 2.2, 0.7]))
    shifted = sequence.adapted_weights(once - wiggle, weights, 2.0, wiggle[2:] - 2 * wiggle[1:-1] + wiggle[:-2])
    np.testing.assert_allclose(shifted, adapted, rtol=1e-9)


def test_row_weights_match_the_dense_least_squares_solution_and_windows(monkeypatch: pytest.MonkeyPatch) -> None:
    """Weights per acceleration row and unknown ``[frames - 2, dim]``: the banded solve equals the dense one with
    those weights on the second-difference rows, and long sequences solved in windows agree with it."""
    n, m, dim = 40, 5, 3
    a, b, linearize = _linear_problem(8, n, m, dim)
    rows = np.random.default_rng(8).uniform(0.3, 4.0, (n - 2, dim))
    x, _ = sequence.solve_sequence(linearize, np.zeros((n, dim)), rows, iterations=50, tol=1e-14)
    np.testing.assert_allclose(x, _dense_solution(a, b, rows), atol=1e-6)
    monkeypatch.setattr(sequence, "WINDOW", 14)
    monkeypatch.setattr(sequence, "OVERLAP", 12)
    windowed, _ = sequence.solve_sequence(linearize, np.zeros((n, dim)), rows, iterations=50, tol=1e-14)
    assert np.max(np.abs(windowed - x)) < 1e-3 * np.max(np.abs(x))  # each window took its own rows
    with pytest.raises(ValueError, match="weights have shape"):
        sequence.solve_sequence(linearize, np.zeros((n, dim)), rows[1:])


def test_windowed_adapted_weights_smooth_each_part_of_a_clip_by_its_own_motion() -> None:
    """One unknown still for 60 frames, then swinging; another still throughout. Over the whole clip the first gets
    one light weight; with a 15-frame window it is weighed as the still one where it is still and lighter where it
    swings; each row's weights follow the definition (the moving RMS of the weighted acceleration, against the
    median over the unknowns of that row)."""
    from scipy.ndimage import uniform_filter1d

    n = 120
    t = np.arange(n)
    swing = np.where(t >= 60, np.sin(2 * np.pi * (t - 60) / 12.0), 0.0)
    noise = 0.01 * np.random.default_rng(9).normal(size=(n, 3))
    x = np.stack([swing, np.zeros(n), 0.01 * t], axis=1) + noise
    weights = np.array([2.0, 2.0, 3.0])
    whole = sequence.adapted_weights(x, weights, 2.0)
    rows = sequence.adapted_weights(x, weights, 2.0, window=15)
    assert whole.shape == (3,) and rows.shape == (n - 2, 3)
    acc = x[2:] - 2 * x[1:-1] + x[:-2]
    level = np.sqrt(uniform_filter1d((acc * weights) ** 2, 15, axis=0, mode="nearest"))
    lo, hi = sequence.ADAPT_RANGE
    expected = weights * np.sqrt(np.clip((2.0 * np.median(level, axis=1, keepdims=True) / level) ** 2, lo, hi))
    np.testing.assert_allclose(rows, expected, rtol=1e-12)
    still, moving = slice(5, 45), slice(70, n - 7)
    assert rows[still, 0].mean() > 4 * rows[moving, 0].mean()
    assert rows[still, 0].mean() > 4 * whole[0]  # the whole clip's level is the swing's
    assert np.all(rows[moving, 0] < weights[0]) and np.all(rows[still, 1] > weights[1])  # lighter / heavier


def _contact_problem(seed: int, n: int, dim: int):
    """Nonlinear points ``p(x_t) [2, 3]`` of every frame and a random set of held pairs: ``(points, held)``, with
    ``points(x, frames) -> (p [k, 2, 3], J [k, 2, 3, dim])`` in closed form."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(2, 3, dim))

    def points(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lin = np.einsum("mcd,kd->kmc", a, x)
        p = lin + 0.3 * np.sin(lin)
        jac = (1.0 + 0.3 * np.cos(lin))[..., None] * a[None]  # [k, 2, 3, dim]
        return p, jac

    held = rng.uniform(size=(n - 1, 2)) < 0.6
    return points, held


@pytest.mark.parametrize("robust", [0.0, 1.0])
def test_held_points_reach_the_minimum_of_the_stacked_objective(robust: float) -> None:
    """The contact term (`sequence.ContactTerm`: ``s (p_{t+1} - p_t)`` per held pair, its gradient, its frames'
    blocks and the blocks coupling neighbouring frames in the banded matrix) on a nonlinear problem: the solve ends
    at a minimum of the whole objective written out here (quadratic, or Cauchy's loss of the pair's norm): its
    finite-difference gradient vanishes and scipy's BFGS, started there, finds nothing lower (the problem has
    several local minima, so BFGS from the start may end in another one)."""
    from scipy.optimize import approx_fprime, minimize

    n, dim, s = 14, 3, 1.5
    _, target = _step_with_noise(n, dim, seed=5)
    weights = np.array([1.2, 0.8, 0.5])
    points, held = _contact_problem(6, n, dim)
    contact = sequence.ContactTerm(points, held, s, robust)

    def cost(v: np.ndarray) -> float:
        x = v.reshape(n, dim)
        z = (x[2:] - 2 * x[1:-1] + x[:-2]) * weights
        step2 = np.sum((s * np.diff(points(x, np.arange(n))[0], axis=0)) ** 2, axis=-1)
        held_cost = step2 if robust <= 0 else robust**2 * np.log1p(step2 / robust**2)
        return float(np.sum((x - target) ** 2) + np.sum(z**2) + np.sum(held_cost[held]))

    x, info = sequence.solve_sequence(
        _observed_directly(target), target, weights, iterations=300, tol=1e-15, contact=contact
    )
    assert info["cost"] == pytest.approx(cost(x.reshape(-1)), rel=1e-10)
    assert info["cost"] < 0.5 * info["cost0"]
    gradient = approx_fprime(x.reshape(-1), cost, 1e-7)
    assert np.linalg.norm(gradient) < 1e-3
    ref = minimize(cost, x.reshape(-1), method="BFGS", options={"gtol": 1e-10, "maxiter": 20_000})
    assert cost(x.reshape(-1)) <= ref.fun * (1 + 1e-9)
    # and the held points did move less than without the term
    free, _ = sequence.solve_sequence(_observed_directly(target), target, weights, iterations=300, tol=1e-15)
    moved = [np.linalg.norm(np.diff(points(v, np.arange(n))[0], axis=0), axis=-1)[held].sum() for v in (x, free)]
    assert moved[0] < 0.8 * moved[1]


def test_contact_term_of_windows_agrees_with_one_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    n, dim = 80, 3
    rng = np.random.default_rng(7)
    target = np.cumsum(rng.normal(scale=0.1, size=(n, dim)), axis=0)
    points, held = _contact_problem(8, n, dim)
    contact = sequence.ContactTerm(points, held, 2.0)
    weights = np.full(dim, 1.5)
    whole, _ = sequence.solve_sequence(
        _observed_directly(target), target, weights, iterations=100, tol=1e-14, contact=contact
    )
    monkeypatch.setattr(sequence, "WINDOW", 30)
    monkeypatch.setattr(sequence, "OVERLAP", 20)  # held pairs chain frames: the edge's influence decays slower
    windowed, _ = sequence.solve_sequence(
        _observed_directly(target), target, weights, iterations=100, tol=1e-14, contact=contact
    )
    assert np.max(np.abs(windowed - whole)) < 1e-3 * np.max(np.abs(whole))
    with pytest.raises(ValueError, match=r"contact\.held has shape"):
        sequence.solve_sequence(_observed_directly(target), target, weights, contact=contact.window(0, 40))
