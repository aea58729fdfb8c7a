"""Evaluation metrics of a fitted motion against ground truth (comparing two BVH motions with them:
`synthetic.motion_comparison`).

Conventions:

- Point arrays are ``[frames, points, 3]`` in one length unit (whatever the inputs are in; `compare_motions`
  reports millimetres when the files' units can be guessed). NaN marks a missing point: every metric ignores the
  (frame, point) pairs where either side is NaN, and a metric with nothing left to average is NaN.
- MPJPE: mean Euclidean distance per joint and frame, no alignment. PA-MPJPE: the same after aligning each frame of
  the prediction to the truth by a similarity transform (rotation, translation, uniform scale; Umeyama 1991,
  reflections excluded).
- Acceleration: the second difference ``x[t+1] - 2 x[t] + x[t-1]``, in units per frame^2 (multiplied by ``fps^2``,
  units per s^2, when ``fps`` is given). The acceleration error is the mean norm of the difference between the
  prediction's and the truth's accelerations; `mean_acceleration` is one motion's own mean acceleration norm (its
  jitter).
- Reprojection RMSE: root mean square of the 2D distance in pixels between projected points and keypoints.
- As WHAM and GVHMR report them (so figures compare with theirs): jitter, the mean norm of the third difference
  ``x[t+2] - 3 x[t+1] + 3 x[t] - x[t-1]`` times ``fps^3``, in units of 10 m/s^3 (`jitter`, points in metres);
  foot sliding, the mean displacement per frame of the feet on the frame pairs where the truth's feet move less
  than `SLIDE_STILL_M` (1 cm), in millimetres (`foot_sliding`, points in millimetres).
- Clip-aligned MPJPE (`clip_aligned_mpjpe`): the MPJPE after ONE similarity transform for the whole clip, which
  (unlike the per-frame alignment of PA-MPJPE) also scores the root's path, drift in depth and a body that leans
  or turns over time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from capture import Camera

from .errors import SyntheticError

SLIDE_STILL_M = 0.01  # WHAM's and GVHMR's foot sliding: on frame pairs where the truth's foot moves less than this


# --- point metrics ----------------------------------------------------------------------------------------------
def _pair(pred: Any, truth: Any) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    if p.shape != t.shape or p.ndim != 3 or p.shape[-1] != 3:
        raise SyntheticError(f"points have shapes {p.shape} and {t.shape}; expected two equal [frames, points, 3]")
    return p, t


def _nanmean(x: np.ndarray, axis: int | tuple[int, ...] | None = None) -> Any:
    """Mean over finite entries (NaN where there are none), without numpy's empty-slice warning."""
    ok = np.isfinite(x)
    total = np.where(ok, x, 0.0).sum(axis=axis)
    count = ok.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return float(out) if np.ndim(out) == 0 else out


def joint_errors(pred: Any, truth: Any) -> np.ndarray:
    """Euclidean distance per frame and point ``[frames, points]`` (NaN where either side is missing)."""
    p, t = _pair(pred, truth)
    return np.linalg.norm(p - t, axis=-1)


def mpjpe(pred: Any, truth: Any) -> float:
    """Mean per-joint position error of ``pred [F, N, 3]`` against ``truth [F, N, 3]``, in their units."""
    return _nanmean(joint_errors(pred, truth))


def mpjpe_per_joint(pred: Any, truth: Any) -> np.ndarray:
    """Mean position error of each point over the frames ``[N]``."""
    return _nanmean(joint_errors(pred, truth), axis=0)


def mpjpe_per_frame(pred: Any, truth: Any) -> np.ndarray:
    """Mean position error of each frame over the points ``[F]``."""
    return _nanmean(joint_errors(pred, truth), axis=1)


def procrustes_align(pred: Any, truth: Any) -> np.ndarray:
    """``pred`` aligned to ``truth`` frame by frame by the best similarity transform ``[F, N, 3]``.

    Per frame, ``s R p + t`` minimising the squared distance to the truth over the points present in both
    (Umeyama's closed form, ``det R = +1``). Frames with fewer than three such points, or all of them at one place,
    come back as NaN; frames where the points already coincide are returned unchanged (exact zero error).
    """
    p, t = _pair(pred, truth)
    w = (np.all(np.isfinite(p), axis=-1) & np.all(np.isfinite(t), axis=-1)).astype(np.float64)  # [F, N]
    n = w.sum(axis=1)  # [F]
    p0, t0 = np.where(w[..., None] > 0, p, 0.0), np.where(w[..., None] > 0, t, 0.0)
    denom = np.maximum(n, 1.0)[:, None]
    mu_p = (w[..., None] * p0).sum(axis=1) / denom  # [F, 3]
    mu_t = (w[..., None] * t0).sum(axis=1) / denom
    dp = (p0 - mu_p[:, None]) * w[..., None]
    dt = (t0 - mu_t[:, None]) * w[..., None]
    cov = np.einsum("fni,fnj->fij", dt, dp) / denom[..., None]  # [F, 3, 3] truth x pred
    var_p = (dp**2).sum(axis=(1, 2)) / denom[:, 0]
    u, sing, vt = np.linalg.svd(cov)
    d = np.ones((p.shape[0], 3))
    d[:, 2] = np.sign(np.linalg.det(u) * np.linalg.det(vt))
    d[d == 0] = 1.0
    rot = np.einsum("fij,fj,fjk->fik", u, d, vt)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = (sing * d).sum(axis=1) / var_p
    bad = (n < 3) | ~(var_p > 1e-18)
    trans = mu_t - scale[:, None] * np.einsum("fij,fj->fi", rot, mu_p)
    out = scale[:, None, None] * np.einsum("fij,fnj->fni", rot, p) + trans[:, None]
    same = np.all((w[..., None] == 0) | (p == t), axis=(1, 2))  # already aligned: exactly the identity
    out[same] = p[same]
    out[bad] = np.nan
    return out


def similarity_align(pred: Any, truth: Any) -> np.ndarray:
    """``pred [F, N, 3]`` aligned to ``truth`` by ONE similarity transform (rotation, translation, uniform scale)
    for all frames together: Umeyama over every (frame, point) pair present on both sides (``det R = +1``); NaN
    everywhere when fewer than three pairs are."""
    p, t = _pair(pred, truth)
    flat_p, flat_t = p.reshape(1, -1, 3), t.reshape(1, -1, 3)
    return procrustes_align(flat_p, flat_t).reshape(p.shape)


def clip_aligned_mpjpe(pred: Any, truth: Any) -> float:
    """MPJPE after `similarity_align` (one similarity for the whole clip)."""
    _, t = _pair(pred, truth)
    return mpjpe(similarity_align(pred, truth), t)


def jitter(points_m: Any, fps: float) -> float:
    """Mean jerk norm of points ``[F, N, 3]`` in metres at ``fps``, in 10 m/s^3 (WHAM's and GVHMR's jitter); NaN
    with fewer than four frames."""
    a = np.asarray(points_m, dtype=np.float64)
    if a.ndim != 3 or a.shape[-1] != 3:
        raise SyntheticError(f"points have shape {a.shape}; expected [frames, points, 3]")
    if a.shape[0] < 4:
        return float("nan")
    jerk = a[3:] - 3.0 * a[2:-1] + 3.0 * a[1:-2] - a[:-3]
    return _nanmean(np.linalg.norm(jerk, axis=-1)) * float(fps) ** 3 / 10.0


def foot_sliding(pred_mm: Any, truth_mm: Any) -> float:
    """WHAM's and GVHMR's foot sliding of feet ``[F, N, 3]`` (millimetres): the mean displacement per frame of the
    prediction's feet on the frame pairs where the truth's move less than `SLIDE_STILL_M`, mm (`contact_slide`)."""
    return contact_slide(pred_mm, truth_mm, 1000.0 * SLIDE_STILL_M)


def pa_mpjpe(pred: Any, truth: Any) -> float:
    """MPJPE after per-frame Procrustes alignment (rotation, translation, uniform scale) of ``pred`` to ``truth``."""
    _, t = _pair(pred, truth)
    return mpjpe(procrustes_align(pred, truth), t)


def _second_difference(x: np.ndarray) -> np.ndarray:
    return x[2:] - 2.0 * x[1:-1] + x[:-2]


def acceleration_error(pred: Any, truth: Any, fps: float | None = None) -> float:
    """Mean norm of ``accel(pred) - accel(truth)`` over frames 1..F-2 and points ``[F, N, 3]`` each.

    Units per frame^2, or per s^2 when ``fps`` is given. NaN with fewer than three frames.
    """
    p, t = _pair(pred, truth)
    if p.shape[0] < 3:
        return float("nan")
    diff = np.linalg.norm(_second_difference(p) - _second_difference(t), axis=-1)
    return _nanmean(diff) * (1.0 if fps is None else float(fps) ** 2)


def mean_acceleration(x: Any, fps: float | None = None) -> float:
    """Mean acceleration norm of one motion's points ``[F, N, 3]`` (its jitter); units as `acceleration_error`."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 3 or a.shape[-1] != 3:
        raise SyntheticError(f"points have shape {a.shape}; expected [frames, points, 3]")
    if a.shape[0] < 3:
        return float("nan")
    return _nanmean(np.linalg.norm(_second_difference(a), axis=-1)) * (1.0 if fps is None else float(fps) ** 2)


def contact_slide(pred: Any, truth: Any, still: float) -> float:
    """Mean distance per frame that ``pred``'s points travel where ``truth``'s stay still (foot sliding).

    Over the consecutive frame pairs ``(t, t + 1)`` and points where the truth point moves less than ``still``
    (units per frame), the mean of ``|pred[t + 1] - pred[t]|``; both ``[F, N, 3]``. A planted foot of the truth
    that slides in the prediction scores its speed there (a perfect prediction scores the truth's own small motion).
    NaN where no pair is still.
    """
    p, t = _pair(pred, truth)
    if p.shape[0] < 2:
        return float("nan")
    truth_step = np.linalg.norm(np.diff(t, axis=0), axis=-1)  # [F - 1, N]
    pred_step = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    with np.errstate(invalid="ignore"):
        return _nanmean(np.where(truth_step < still, pred_step, np.nan))


def reprojection_rmse(points_world: Any, camera: Camera, xy: Any, valid: Any = None) -> float:
    """RMSE in pixels between ``camera``'s projection of ``points_world [F, N, 3]`` and keypoints ``xy [F, N, 2]``.

    ``points_world`` must be in the camera's world frame and units. Pairs are used where ``valid [F, N]`` (default:
    all) is true, both sides are finite and the point is in front of the camera. NaN when no pair is left.
    """
    pts = np.asarray(points_world, dtype=np.float64)
    obs = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 3 or obs.shape != pts.shape[:2] + (2,):
        raise SyntheticError(f"points {pts.shape} and keypoints {obs.shape}; expected [F, N, 3] and [F, N, 2]")
    ok = np.all(np.isfinite(pts), axis=-1) & np.all(np.isfinite(obs), axis=-1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    depth = camera.to_camera(np.where(ok[..., None], pts, 0.0))[..., 2]
    ok &= depth > 0
    if not ok.any():
        return float("nan")
    uv = camera.project(pts[ok])
    return float(np.sqrt(np.mean(np.sum((uv - obs[ok]) ** 2, axis=-1))))
