"""Guesses about what a file does not say: its length unit and its up axis.

BVH has no field for either. A human standing is about 1.5-1.9 m tall; the head-to-foot distance of the first frame
(or of the rest pose) tells the unit and the axis along which it points tells up. These are guesses, reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Motion

# Height of a standing adult in each unit, for the guess (metres-equivalent 1.0 to 2.2).
# (unit, metres per unit, plausible standing-height range in that unit)
_UNITS: tuple[tuple[str, float, float, float], ...] = (
    ("m", 1.0, 0.9, 2.3),
    ("dm", 0.1, 9.0, 23.0),
    ("cmu", 0.0254 / 0.45, 23.0, 40.0),  # CMU ASF length unit: 1/0.45 inch
    ("in", 0.0254, 40.0, 90.0),
    ("cm", 0.01, 90.0, 230.0),
    ("mm", 0.001, 900.0, 2300.0),
)
_AXES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")


@dataclass(frozen=True)
class UnitGuess:
    """A guess of a file's conventions.

    Attributes:
        up_axis: ``"+Y"``, ``"+Z"``, ... the axis from feet to head in the first frame.
        unit: ``"m"``, ``"dm"``, ``"cmu"`` (CMU ASF unit, 1/0.45 inch), ``"in"``, ``"cm"``, ``"mm"`` or
            ``"unknown"``.
        height: the figure's extent along the up axis, in file units.
        metres_per_unit: scale to metres for the guessed unit (NaN when unknown).
    """

    up_axis: str
    unit: str
    height: float
    metres_per_unit: float


def guess_units(motion: Motion) -> UnitGuess:
    """Guess the up axis and the length unit from the first frame (the rest pose when there are no frames)."""
    if motion.num_frames:
        points = np.concatenate([motion.slice(0, 1).world_positions()[0], motion.slice(0, 1).end_site_positions()[0]])
    else:
        points = motion.skeleton.rest_positions()
    root = points[0]
    names = [n.lower() for n in motion.skeleton.names]
    head = next((i for key in ("head", "neck", "skull") for i, n in enumerate(names) if key in n), None)
    if head is not None and np.linalg.norm(points[head] - root) > 0:
        up = points[head] - root
        axis = int(np.argmax(np.abs(up)))
        sign = 1.0 if up[axis] > 0 else -1.0
    else:  # no head: the longest extent, pointing from the lowest points to the root's side
        extent = points.max(axis=0) - points.min(axis=0)
        axis = int(np.argmax(extent))
        sign = 1.0 if root[axis] >= points[:, axis].mean() else -1.0
    lo = points[:, axis].min() if sign > 0 else -points[:, axis].max()
    hi = points[:, axis].max() if sign > 0 else -points[:, axis].min()
    height = float(hi - lo)
    unit, scale = "unknown", float("nan")
    for name, metres, low, high in _UNITS:
        if low <= height < high:
            unit, scale = name, metres
            break
    return UnitGuess(up_axis=_AXES[2 * axis + (0 if sign > 0 else 1)], unit=unit, height=height, metres_per_unit=scale)
