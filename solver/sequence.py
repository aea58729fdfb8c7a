"""The whole-sequence solve: every frame's objective plus an acceleration penalty, solved together.

Minimises ``sum_t |r_t(x_t)|^2 + sum_t sum_d rho(z_td)`` over all frames at once, with ``z_t = S (x_{t+1} - 2 x_t +
x_{t-1})`` the weighted acceleration, where ``r_t`` is the per-frame residual vector of `solver.objective` (robust
reprojection, pose prior, hinges and limits; no pull) and ``S`` is diagonal: ``sqrt(accel_weight)`` per radian for
rotations, the same per ``bone_scale`` for the root translation, so that an acceleration of `FitConfig.accel_scale`
rad/s^2 (or bone lengths/s^2) weighs as much as a 1-pixel reprojection error at any frame rate. ``rho`` is the square
(``robust = 0``) or Cauchy's loss ``c^2 log(1 + z^2 / c^2)`` of scale ``c = robust``: the same as the square for
small accelerations (the noise), growing only logarithmically for large ones, so that a sudden move (a kick, a
dance hit, a golf downswing) is not spread over its neighbours. The root rotation is ``Exp(omega_t) @ anchor_t``
with low-passed anchors, so ``omega`` is a small increment; the anchors' own acceleration is passed as ``offset``
(to first order the root's is ``omega``'s plus the anchors'), so that the penalty smooths the root's rotation, not
the increment (a smooth increment on anchors that keep noise below the low-pass's cutoff kept that noise: heavier
smoothing then made the output jitter more).

Optionally, held points (`ContactTerm`, the feet of `solver.contacts`) add ``sum rho_c(s |p(x_{t+1}) - p(x_t)|)``
over the held frame pairs (Cauchy's loss on the norm): their Gauss-Newton blocks couple neighbouring frames only,
within the band.

Levenberg-Marquardt on the whole trajectory: each iteration linearises every frame (per frame, ``J^T J`` and ``J^T
r`` of the residuals, formed in the jitted, vmapped solve code), adds the acceleration term (robust: reweighted at
the current trajectory, IRLS), and solves the
block-banded normal equations exactly with a banded Cholesky (`scipy.linalg.solveh_banded`: half bandwidth ``2 *
dim``; cost linear in the frame count). Long sequences are solved in overlapping windows of `WINDOW` frames, each
keeping its interior.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.linalg import LinAlgError, solveh_banded
from scipy.ndimage import uniform_filter1d

WINDOW = 600  # frames per banded solve (memory: about 2 * dim^2 * 8 bytes per frame)
OVERLAP = 40  # frames of context on each side of a window's kept part
ITERATIONS = 8


def _second_difference_gram(row_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonals 0, 1 and 2 ``[n, dim]``, ``[n - 1, dim]``, ``[n - 2, dim]`` of ``D^T W D`` per unknown, for the
    second-difference operator ``D [(n - 2), n]`` and row weights ``W [(n - 2), dim]``."""
    m, dim = row_weights.shape
    n = m + 2
    d0, d1, d2 = np.zeros((n, dim)), np.zeros((n - 1, dim)), np.zeros((m, dim))
    c = (1.0, -2.0, 1.0)  # row t of D: (1, -2, 1) on columns t, t+1, t+2
    for a in range(3):
        d0[a : a + m] += c[a] * c[a] * row_weights
    d1[:m] += c[0] * c[1] * row_weights
    d1[1 : m + 1] += c[1] * c[2] * row_weights
    d2 += c[0] * c[2] * row_weights
    return d0, d1, d2


class _Banded:
    """Index arrays that scatter per-frame ``[dim, dim]`` blocks into LAPACK lower banded storage."""

    def __init__(self, n: int, dim: int):
        self.n, self.dim, self.bw = n, dim, 2 * dim
        a, b = np.tril_indices(dim)
        t = np.arange(n)[:, None]
        self.rows = np.broadcast_to(a - b, (n, a.size))
        self.cols = t * dim + b
        self.a, self.b = a, b

    def assemble(self, h_data: np.ndarray, gram: tuple, h_next: np.ndarray | None = None) -> np.ndarray:
        """The undamped banded normal matrix: the frames' ``J^T J [n, dim, dim]`` plus the acceleration term's
        ``D^T W D`` (`_second_difference_gram`), plus (optional) the blocks that couple frame t + 1 (rows) with
        frame t (columns), ``h_next [n - 1, dim, dim]`` (the contact term's)."""
        n, dim = self.n, self.dim
        ab = np.zeros((self.bw + 1, n * dim))
        ab[self.rows, self.cols] = h_data[:, self.a, self.b]
        if h_next is not None:  # entry (i, j) = ((t + 1) dim + a, t dim + b) sits at ab[i - j, j]: row dim + a - b
            a, b = np.meshgrid(np.arange(dim), np.arange(dim), indexing="ij")
            t = np.arange(n - 1)[:, None, None]
            ab[dim + a - b + 0 * t, t * dim + b] += h_next  # one entry per (t, a, b): no index repeats
        d0, d1, d2 = gram
        ab[0] += d0.reshape(-1)
        ab[dim, : (n - 1) * dim] += d1.reshape(-1)
        ab[2 * dim, : (n - 2) * dim] += d2.reshape(-1)
        return ab


def _accel(x: np.ndarray) -> np.ndarray:
    return x[2:] - 2.0 * x[1:-1] + x[:-2]


def _robust_sum(z2: np.ndarray, robust: float) -> float:
    """A robust term of squared weighted residuals ``z2`` (accelerations, held feet's steps): their sum, or
    Cauchy's ``c^2 log(1 + z^2 / c^2)`` summed with ``c = robust`` (> 0)."""
    return float(np.sum(z2 if robust <= 0 else robust**2 * np.log1p(z2 / robust**2)))


def local_acceleration_cost(
    x: np.ndarray,
    start: int,
    stop: int,
    weights: np.ndarray,
    robust: float = 0.0,
    offset: np.ndarray | None = None,
) -> float:
    """The acceleration rows of `solve_sequence`'s objective that frames ``[start, stop)`` of ``x [frames, dim]``
    enter (rows ``start - 2`` to ``stop - 1``): two trajectories that differ only in those frames differ in the
    objective by as much as in this plus those frames' data costs. ``weights``, ``robust`` and ``offset`` as
    `solve_sequence`'s."""
    lo, hi = max(start - 2, 0), min(stop, x.shape[0] - 2)
    acc = _accel(x[lo : hi + 2]) + (0.0 if offset is None else offset[lo:hi])
    w = weights if weights.ndim == 1 else weights[lo:hi]
    return _robust_sum((acc * w) ** 2, robust)


@dataclass(frozen=True)
class ContactTerm:
    """Points held still between frames (`solver.contacts`): the residual ``weight * (p_{t+1} - p_t)`` per held
    pair, robust (Cauchy's loss of scale ``robust`` on its norm; 0: quadratic).

    Attributes:
        points: ``points(x [k, dim], frames [k]) -> (p [k, m, 3], J [k, m, 3, dim])``: the points' world
            positions and their Jacobians at ``x`` (numpy arrays).
        held: ``[frames - 1, m]``, True where point i is held from frame t to t + 1.
        weight: the residual's weight per unit of displacement.
        robust: the Cauchy scale of the weighted displacement's norm (0: quadratic).
    """

    points: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    held: np.ndarray
    weight: float
    robust: float = 0.0

    def window(self, start: int, stop: int) -> ContactTerm:
        """The term for frames ``[start, stop)`` (frame indices passed to ``points`` stay the sequence's)."""
        return replace(self, held=self.held[start : stop - 1])

    def cost(self, p: np.ndarray, first: int = 0) -> float:
        """The term's cost over the held pairs among frames ``first`` to ``first + k - 1``, at the points' positions
        ``p [k, m, 3]`` there."""
        z2 = np.sum((self.weight * (p[1:] - p[:-1])) ** 2, axis=-1)
        return _robust_sum(z2[self.held[first : first + p.shape[0] - 1]], self.robust)

    def terms(self, p: np.ndarray, jac: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """At positions ``p [n, m, 3]`` with Jacobians ``jac [n, m, 3, dim]``: the cost, and the halved gradient
        ``[n, dim]``, the frames' Gauss-Newton blocks ``[n, dim, dim]`` and the blocks coupling frame t + 1 (rows)
        with frame t ``[n - 1, dim, dim]`` (robust: reweighted at ``p``, as the acceleration term)."""
        step = self.weight * (p[1:] - p[:-1])  # [n - 1, m, 3]
        z2 = np.sum(step**2, axis=-1)
        held = self.held.astype(np.float64)
        cost = self.cost(p)
        w = held / (1.0 + z2 / self.robust**2) if self.robust > 0 else held
        w2 = w * self.weight**2  # [n - 1, m]
        e = w[..., None] * self.weight * step  # d(cost / 2) / d(p_{t+1}) per pair
        grad = np.zeros((p.shape[0], jac.shape[-1]))
        grad[1:] += np.einsum("tmcd,tmc->td", jac[1:], e)
        grad[:-1] -= np.einsum("tmcd,tmc->td", jac[:-1], e)
        blocks = np.zeros((p.shape[0], jac.shape[-1], jac.shape[-1]))
        blocks[1:] += np.einsum("tm,tmcd,tmce->tde", w2, jac[1:], jac[1:])
        blocks[:-1] += np.einsum("tm,tmcd,tmce->tde", w2, jac[:-1], jac[:-1])
        coupling = -np.einsum("tm,tmcd,tmce->tde", w2, jac[1:], jac[:-1])
        return cost, grad, blocks, coupling


# `adapted_weights`: how much lighter / heavier an unknown's weight may become (the round trip, against (1/4, 16):
# realistic 40.0 -> 39.0 mm, hard 52.6 -> 52.4, clean the same; 1/64 traded hard for realistic)
ADAPT_RANGE = (1.0 / 16.0, 16.0)
# iterations of the second solve, with the adapted weights, from the first one's trajectory (the round trip gave
# the same as 8 within 0.3 mm clean and realistic, 1.2 mm better hard; the first solve runs `ITERATIONS`)
ADAPT_ITERATIONS = 3
# seconds of the moving window over which `adapted_weights` measures each unknown's motion in a fit
ADAPT_WINDOW_S = 2.0


def adapted_weights(
    x: np.ndarray,
    weights: np.ndarray,
    spread: float,
    offset: np.ndarray | None = None,
    window: int | None = None,
) -> np.ndarray:
    """Per-unknown acceleration weights from a solved trajectory's own accelerations (empirical Bayes: each
    unknown's prior scale follows how much it moves).

    With ``a_d`` the RMS of unknown ``d``'s weighted acceleration ``S_d (D x + offset)`` and ``m`` the median of
    ``a`` over the unknowns, the weight becomes ``S_d * k_d`` with ``k_d^2 = (spread * m / a_d)^2`` clipped to
    `ADAPT_RANGE`: an unknown that barely moves (a standing leg, the trunk during arm raises: its accelerations are
    the noise the first solve left) is smoothed up to 16 times harder, one that moves far more than the rest (a
    walker's knees) up to 16 times lighter. The RMS is over the whole trajectory (weights ``[dim]``) or, with
    ``window`` (frames), over a centred moving window (row weights ``[frames - 2, dim]``, for `solve_sequence`):
    a clip that stands still, then walks, smooths each part by its own motion. ``x [frames, dim]``, ``offset
    [frames - 2, dim]``, ``weights [dim]``.
    """
    acc = _accel(x) + (0.0 if offset is None else offset)
    z2 = (acc * weights) ** 2
    if window is None:
        level = np.sqrt(np.mean(z2, axis=0))
        median = np.median(level)
    else:
        level = np.sqrt(uniform_filter1d(z2, max(1, int(window)), axis=0, mode="nearest"))
        median = np.median(level, axis=1, keepdims=True)
    ratio = spread * median / np.maximum(level, 1e-300)
    return weights * np.sqrt(np.clip(ratio**2, *ADAPT_RANGE))


def solve_sequence(
    linearize: Any,
    x0: np.ndarray,
    weights: np.ndarray,
    iterations: int = ITERATIONS,
    tol: float = 1e-5,
    robust: float = 0.0,
    offset: np.ndarray | None = None,
    contact: ContactTerm | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """Levenberg-Marquardt over a whole trajectory.

    Args:
        linearize: ``linearize(x [k, dim], frames [k]) -> (cost [k], JtJ [k, dim, dim], Jtr [k, dim])``: per frame
            (indices into the sequence) at ``x``, the summed squared residuals and the normal equations' pieces of
            their linearisation (numpy arrays; `normal_equations` makes them from residuals and Jacobians).
        x0: the starting trajectory ``[frames, dim]``.
        weights: ``S`` of the acceleration term per unknown ``[dim]`` (already including the frame rate), or per
            acceleration row and unknown ``[frames - 2, dim]`` (`adapted_weights` with a window).
        robust: the Cauchy scale ``c`` of the weighted acceleration (0: a quadratic penalty).
        offset: a known part of every acceleration ``[frames - 2, dim]``, added to ``D x`` before weighting (for
            unknowns that are increments on a moving anchor: the anchor's own acceleration); None: zero.
        contact: points held still between frames (`ContactTerm`; its ``held`` is ``[frames - 1, m]``); None:
            none.
        iterations: at most this many accepted steps per window.
        tol: stop when an accepted step lowers the cost by less than this share of it.

    Returns the trajectory and a summary (``cost0``, ``cost``, ``iterations``, ``evaluations``: trial steps).
    """
    n = x0.shape[0]
    if n < 3:
        return x0, {"cost0": float("nan"), "cost": float("nan"), "iterations": 0, "evaluations": 0}
    out = x0.copy()
    offset = np.zeros((n - 2, x0.shape[1])) if offset is None else np.asarray(offset, dtype=np.float64)
    if offset.shape != (n - 2, x0.shape[1]):
        raise ValueError(f"offset has shape {offset.shape}; expected {(n - 2, x0.shape[1])}")
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape not in ((x0.shape[1],), (n - 2, x0.shape[1])):
        raise ValueError(f"weights have shape {weights.shape}; expected {(x0.shape[1],)} or {(n - 2, x0.shape[1])}")
    if contact is not None and (contact.held.ndim != 2 or contact.held.shape[0] != n - 1):
        raise ValueError(f"contact.held has shape {contact.held.shape}; expected ({n - 1}, points)")

    def rows(w: np.ndarray, start: int, stop: int) -> np.ndarray:
        """The weights of the window ``[start, stop)``: per unknown as they are, or its acceleration rows."""
        return w if w.ndim == 1 else w[start : stop - 2]

    info = {"cost0": 0.0, "cost": 0.0, "iterations": 0, "evaluations": 0}
    kept = 0
    while kept < n:
        s = max(kept - OVERLAP, 0)
        e = min(kept + WINDOW, n)
        e_ctx = min(e + OVERLAP, n) if e < n else n
        xw, part = _solve_window(
            linearize,
            out[s:e_ctx],
            np.arange(s, e_ctx),
            rows(weights, s, e_ctx),
            iterations,
            tol,
            robust,
            offset[s : e_ctx - 2],
            None if contact is None else contact.window(s, e_ctx),
        )
        out[kept:e] = xw[kept - s : e - s]
        for k in info:
            info[k] += part[k]
        kept = e
    return out, info


def normal_equations(r: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What `solve_sequence`'s ``linearize`` returns, from residuals ``r [k, m]`` and Jacobians ``J [k, m, dim]``:
    ``(sum r^2 [k], J^T J [k, dim, dim], J^T r [k, dim])``."""
    return np.sum(r**2, axis=1), np.matmul(jac.transpose(0, 2, 1), jac), np.einsum("fmi,fm->fi", jac, r)


def _solve_window(
    linearize: Any,
    x0: np.ndarray,
    frames: np.ndarray,
    weights: np.ndarray,
    iterations: int,
    tol: float,
    robust: float,
    offset: np.ndarray,
    contact: ContactTerm | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """Levenberg-Marquardt with Nielsen's damping update (H. B. Nielsen, "Damping parameter in Marquardt's
    method", IMM-REP-1999-05): after an accepted step of gain ratio ``rho`` (actual over predicted decrease) the
    damping is scaled by ``max(1/3, 1 - (2 rho - 1)^3)``, after a rejected one by ``nu`` (doubling each time)."""
    n, dim = x0.shape
    smooth = weights**2
    band = _Banded(n, dim)

    def accel(x: np.ndarray) -> np.ndarray:
        return _accel(x) + offset

    def accel_cost(x: np.ndarray) -> float:
        return _robust_sum((accel(x) * weights) ** 2, robust)

    def row_weights(x: np.ndarray) -> np.ndarray:
        """``[n - 2, dim]``: ``S^2``, times the Cauchy loss's weight ``1 / (1 + z^2 / c^2)`` at the current
        accelerations ``z`` when robust (iteratively reweighted: the Gauss-Newton model of the Cauchy term, whose
        gradient it gives exactly)."""
        if robust <= 0:
            return np.broadcast_to(smooth, (n - 2, dim))
        return smooth / (1.0 + (accel(x) * weights) ** 2 / robust**2)

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
        """The cost at ``x`` without the acceleration term, ``J^T J`` and ``J^T r`` of the frames (the contact
        term's blocks added) and the contact term's coupling blocks (None without it)."""
        data, h, g = linearize(x, frames)
        if contact is None:
            return float(np.sum(data)), h, g, None
        c_cost, c_grad, c_blocks, coupling = contact.terms(*contact.points(x, frames))
        return float(np.sum(data)) + c_cost, h + c_blocks, g + c_grad, coupling

    def total(x: np.ndarray, data: float) -> float:
        return float(data) + accel_cost(x)

    x = x0.copy()
    data, h, g, coupling = evaluate(x)
    cost = cost0 = total(x, data)
    mu, nu = 1e-3, 2.0
    done = evaluations = 0
    for _ in range(iterations):
        rw = row_weights(x)
        acc = accel(x) * rw
        g_s = np.zeros_like(x)  # D^T (W D x): the acceleration term's gradient (halved)
        g_s[:-2] += acc
        g_s[1:-1] -= 2.0 * acc
        g_s[2:] += acc
        grad = (g + g_s).reshape(-1)
        diag_h = np.einsum("fii->fi", h).reshape(-1) + 1e-6
        ab = band.assemble(h, _second_difference_gram(rw), coupling)
        undamped = ab[0].copy()
        improved = False
        for _try in range(6):
            ab[0] = undamped + mu * diag_h
            try:
                step = solveh_banded(ab, -grad, lower=True, check_finite=False)
            except (LinAlgError, ValueError):
                mu, nu = mu * nu, 2.0 * nu
                continue
            x_new = x + step.reshape(n, dim)
            evaluations += 1
            data_new, h_new, g_new, coupling_new = evaluate(x_new)
            c_new = total(x_new, data_new)
            # predicted decrease of the quadratic model |r + J dx|^2 + |S D (x + dx)|^2: -g.dx + mu dx.diag.dx
            predicted = float(-grad @ step + mu * np.sum(diag_h * step**2))
            if np.isfinite(c_new) and c_new < cost:
                x, h, g, coupling = x_new, h_new, g_new, coupling_new
                rel = (cost - c_new) / max(cost, 1e-12)
                rho = (cost - c_new) / max(predicted, 1e-300)
                cost = c_new
                mu, nu = max(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-7), 2.0
                improved = True
                done += 1
                break
            mu, nu = mu * nu, 2.0 * nu
        if not improved or rel < tol:
            break
    return x, {"cost0": cost0, "cost": cost, "iterations": float(done), "evaluations": float(evaluations)}
