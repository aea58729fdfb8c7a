"""2D keypoint filtering, offline and zero-phase: OneEuro and Butterworth low-pass.

Each keypoint coordinate (x and y of every keypoint) is filtered on its own, along time, in pixels; cut-off
frequencies are in Hz of the track's fps. Both filters run forward and backward, so they do not delay the motion
(zero phase): Butterworth through `scipy.signal.sosfiltfilt` (the amplitude gain is the square of the one-pass
gain: ``1 / (1 + (f / fc) ** (2 * order))`` for the analog prototype), OneEuro by running the adaptive filter on
the track and again on the time-reversed result (as Pose2Sim does offline).

Gaps (NaN): a gap of at most ``max_gap`` frames between two present frames is filled by linear interpolation
(positions and scores) before filtering and kept filled; longer gaps, and gaps at either end, stay missing, and
each present stretch between them is filtered on its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .errors import CaptureError
from .track import Track2D

DEFAULT_MAX_GAP = 10  # frames, as Sports2D's ``interp_gap_smaller_than``


def fill_gaps(values: np.ndarray, max_gap: int) -> np.ndarray:
    """Linearly interpolate interior NaN runs of at most ``max_gap`` samples along axis 0.

    ``values [frames, ...]``; each trailing-axis series is treated on its own. Returns a new array.
    """
    out = np.array(values, dtype=np.float64)
    flat = out.reshape(out.shape[0], int(np.prod(out.shape[1:])))
    t = np.arange(flat.shape[0])
    for c in range(flat.shape[1]):
        series = flat[:, c]
        missing = np.isnan(series)
        if not missing.any() or missing.all():
            continue
        for start, stop in _runs(missing):
            if start > 0 and stop < len(series) and stop - start <= max_gap:
                series[start:stop] = np.interp(t[start:stop], [start - 1, stop], [series[start - 1], series[stop]])
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True in ``mask [n]``."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _segments_apply(values: np.ndarray, fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Apply ``fn`` to every present stretch of every series of ``values [frames, series]``."""
    out = values.copy()
    for c in range(values.shape[1]):
        for start, stop in _runs(~np.isnan(values[:, c])):
            out[start:stop, c] = fn(values[start:stop, c])
    return out


def _check(max_gap: int) -> None:
    if int(max_gap) != max_gap or max_gap < 0:
        raise CaptureError(f"max_gap must be a whole number of frames >= 0, got {max_gap!r}")


def _filtered(track: Track2D, max_gap: int, fn: Callable[[np.ndarray], np.ndarray]) -> Track2D:
    _check(max_gap)
    xy = fill_gaps(track.xy, int(max_gap))
    score = fill_gaps(track.score, int(max_gap))
    flat = xy.reshape(track.num_frames, 2 * track.num_keypoints)
    smooth = _segments_apply(flat, fn).reshape(xy.shape)
    return track.with_values(smooth, score)


# --- Butterworth ------------------------------------------------------------------------------------------------
def butterworth(track: Track2D, cutoff_hz: float = 6.0, order: int = 4, *, max_gap: int = DEFAULT_MAX_GAP) -> Track2D:
    """Zero-phase Butterworth low-pass (``sosfiltfilt``) of every keypoint coordinate; a new `Track2D`.

    ``cutoff_hz`` must be below the Nyquist frequency ``fps / 2``. Stretches too short for the default padding
    are padded less; stretches of fewer than 2 frames are kept as they are.
    """
    from scipy import signal

    nyquist = track.fps / 2.0
    if not (math.isfinite(cutoff_hz) and 0 < cutoff_hz < nyquist):
        raise CaptureError(
            f"Butterworth cut-off must be between 0 and the Nyquist frequency {nyquist:g} Hz (fps {track.fps:g} / 2),"
            f" got {cutoff_hz!r}"
        )
    if int(order) != order or not 1 <= order <= 10:
        raise CaptureError(f"Butterworth order must be a whole number from 1 to 10, got {order!r}")
    sos = signal.butter(int(order), cutoff_hz, btype="low", fs=track.fps, output="sos")
    default_pad = 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))

    def run(series: np.ndarray) -> np.ndarray:
        if len(series) < 2:
            return series
        return signal.sosfiltfilt(sos, series, padlen=min(default_pad, len(series) - 1))

    return _filtered(track, max_gap, run)


# --- OneEuro ----------------------------------------------------------------------------------------------------
def _alpha(cutoff: np.ndarray | float, fps: float) -> np.ndarray | float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau * fps)


def one_euro_pass(values: np.ndarray, fps: float, min_cutoff: float, beta: float, d_cutoff: float) -> np.ndarray:
    """One causal OneEuro pass (Casiez et al. 2012) over ``values [frames, series]`` at ``fps``; NaN stays NaN.

    The cut-off adapts to speed: ``fc = min_cutoff + beta * |dx/dt|`` (Hz), with the speed (units/s) itself
    smoothed at ``d_cutoff`` Hz. With ``beta = 0`` it is the exponential smoother ``y[n] = a x[n] + (1 - a) y[n-1]``,
    ``a = 1 / (1 + fps / (2 pi min_cutoff))``. The state restarts (``y = x``, speed 0) after every NaN.
    """
    x_all = np.asarray(values, dtype=np.float64)
    out = np.full_like(x_all, np.nan)
    if x_all.shape[0] == 0:
        return out
    a_d = _alpha(d_cutoff, fps)
    prev = x_all[0].copy()
    dprev = np.zeros_like(prev)
    out[0] = prev
    had = ~np.isnan(prev)
    for n in range(1, x_all.shape[0]):
        x = x_all[n]
        has = ~np.isnan(x)
        speed = a_d * (x - prev) * fps + (1.0 - a_d) * dprev
        a = _alpha(min_cutoff + beta * np.abs(speed), fps)
        smooth = a * x + (1.0 - a) * prev
        go_on = has & had
        prev = np.where(go_on, smooth, x)
        dprev = np.where(go_on, speed, 0.0)
        out[n] = prev
        had = has
    return out


def one_euro(
    track: Track2D,
    min_cutoff: float = 4.0,
    beta: float = 1.5,
    d_cutoff: float = 1.0,
    *,
    max_gap: int = DEFAULT_MAX_GAP,
) -> Track2D:
    """Zero-phase OneEuro filter (forward, then backward over the result) of every keypoint coordinate.

    Defaults are Sports2D's: minimum cut-off 4 Hz, ``beta`` 1.5 Hz per pixel/s of speed, speed cut-off 1 Hz.
    Returns a new `Track2D`.
    """
    for name, value in (("min_cutoff", min_cutoff), ("d_cutoff", d_cutoff)):
        if not (math.isfinite(value) and value > 0):
            raise CaptureError(f"OneEuro {name} must be a positive frequency in Hz, got {value!r}")
    if not (math.isfinite(beta) and beta >= 0):
        raise CaptureError(f"OneEuro beta must be a number >= 0, got {beta!r}")
    _check(max_gap)
    xy = fill_gaps(track.xy, int(max_gap))
    flat = xy.reshape(track.num_frames, 2 * track.num_keypoints)
    forward = one_euro_pass(flat, track.fps, min_cutoff, beta, d_cutoff)
    both = one_euro_pass(forward[::-1], track.fps, min_cutoff, beta, d_cutoff)[::-1]
    return track.with_values(both.reshape(xy.shape), fill_gaps(track.score, int(max_gap)))
