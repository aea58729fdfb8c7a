"""Trajectories over time: zero-phase low-pass filtering and rotation interpolation.

Rotations are ``[frames, 3, 3]`` matrices; they are filtered and interpolated as unit quaternions ``(w, x, y, z)``
made sign-continuous first. Cut-offs are in Hz of the track's frame rate.
"""

from __future__ import annotations

import numpy as np

from bvh.rotations import matrix_to_quaternion, quaternion_to_matrix


def interpolate_rotations(keys: np.ndarray, r_keys: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Rotations at ``frames`` from rotations at ``keys`` (normalised linear quaternion interpolation)."""
    q = matrix_to_quaternion(r_keys)
    for i in range(1, q.shape[0]):
        if q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    qi = np.stack([np.interp(frames, keys, q[:, c]) for c in range(4)], axis=1)
    return quaternion_to_matrix(qi)


def butter(x: np.ndarray, fps: float, cutoff: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass along axis 0 (filtfilt: 4th order in effect, no lag)."""
    from scipy.signal import butter, filtfilt

    if cutoff <= 0 or cutoff >= 0.45 * fps or x.shape[0] < 10:
        return x
    b, a = butter(2, cutoff / (0.5 * fps))
    return filtfilt(b, a, x, axis=0, padlen=min(x.shape[0] - 1, 3 * max(len(a), len(b))))


def smooth_rotations(r: np.ndarray, fps: float, cutoff: float) -> np.ndarray:
    q = matrix_to_quaternion(r)
    for t in range(1, q.shape[0]):  # sign continuity
        if q[t] @ q[t - 1] < 0:
            q[t] = -q[t]
    q = butter(q, fps, cutoff)
    return quaternion_to_matrix(q)
