"""Pack a BVH motion for the browser viewer: a small JSON header and two little-endian float32 blobs.

Conventions of the packed data (the *scene*):
- lengths in **metres** (file units times ``bvh.guess_units(motion).metres_per_unit``; 1.0 when the unit is
  unknown, and the header says so);
- **Y up**: the file's guessed up axis is rotated onto +Y by a proper rotation (`UP_ROTATIONS`), so Z-up files stand
  upright; the other axes follow the right-handed rotation, nothing is mirrored;
- points are the joints in file order followed by the End Sites in file order.

Blobs (float32, C order, little-endian, no padding):
- positions ``[frames, points, 3]`` scene coordinates;
- values ``[frames, channels]`` the file's own channel values (degrees and file units), in file channel order.

Forward kinematics is `bvh`'s; the page only draws.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import bvh

# R_scene_file for each up axis: scene = R @ file, with the file's up axis landing on scene +Y.
UP_ROTATIONS: dict[str, np.ndarray] = {
    "+Y": np.eye(3),
    "-Y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),  # 180 degrees about X
    "+Z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),  # -90 degrees about X
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +90 degrees about X
    "+X": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),  # +90 degrees about Z
    "-X": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),  # -90 degrees about Z
}

_CHUNK = 4096  # frames per forward-kinematics batch (bounds memory for 100,000-frame files)


@dataclass(frozen=True)
class PackedMotion:
    """One file, ready to serve.

    Attributes:
        header: JSON-ready description (names, parents, channels, frame time, units, up axis; see `pack_motion`).
        positions: float32 bytes ``[frames, points, 3]``, metres, Y up.
        values: float32 bytes ``[frames, channels]``, the file's channel values.
    """

    header: dict[str, Any]
    positions: bytes
    values: bytes


def scene_transform(motion: bvh.Motion) -> tuple[np.ndarray, float, bvh.UnitGuess]:
    """``(R_scene_file [3, 3], metres per file unit, the unit guess)`` used to place a file in the scene."""
    guess = bvh.guess_units(motion)
    scale = guess.metres_per_unit if math.isfinite(guess.metres_per_unit) else 1.0
    return UP_ROTATIONS.get(guess.up_axis, np.eye(3)), float(scale), guess


def scene_positions(motion: bvh.Motion, progress: Callable[[int], None] | None = None) -> np.ndarray:
    """Joint then End Site positions in scene coordinates ``[frames, joints + end_sites, 3]`` float32."""
    sk = motion.skeleton
    rot, scale, _ = scene_transform(motion)
    m = (rot * scale).T
    sites = sk.end_sites
    out = np.empty((motion.num_frames, sk.num_joints + len(sites), 3), dtype=np.float32)
    for start in range(0, motion.num_frames, _CHUNK):
        part = motion.slice(start, start + _CHUNK)
        pos, rots = part.world_transforms()
        if sites:
            local = np.stack([s.offset for s in sites])
            ends = bvh.transform_points(pos, rots, [s.parent for s in sites], local)
            pos = np.concatenate([pos, ends], axis=1)
        out[start : start + part.num_frames] = pos @ m
        if progress is not None:
            progress(part.num_frames)
    return out


def _unit_note(guess: bvh.UnitGuess, scale: float) -> str:
    if not math.isfinite(guess.metres_per_unit):
        return f"unit unknown (figure {guess.height:.3g} units tall): shown as if metres"
    if scale == 1.0:
        return "metres"
    return f"{guess.unit} -> m (x{scale:g})"


def rate_text(frame_time: float) -> str:
    """A frame rate for people: four significant digits at most, no trailing zeros (``30 fps`` for a frame time of
    0.033333 s, ``29.97 fps``, ``23.98 fps``, ``120 fps``), as `monocap info` prints it."""
    if not (math.isfinite(frame_time) and frame_time > 0):
        return "unknown rate"
    return f"{1.0 / frame_time:.4g} fps"


def pack_motion(
    path: str | os.PathLike[str], motion: bvh.Motion, progress: Callable[[int], None] | None = None
) -> PackedMotion:
    """Pack one motion: header, positions ``[frames, points, 3]`` and values ``[frames, channels]`` as float32.

    Header keys: ``name`` (file name), ``path``, ``frames``, ``frame_time`` (s), ``names`` and ``parents`` of the
    points (joints, then End Sites named ``"<parent> End Site"``), ``num_joints``, ``channels`` (per joint, file
    order), ``channel_start`` (per joint), ``num_channels``, ``up_axis``, ``unit``, ``metres_per_unit`` (the scale
    applied), ``unit_note`` (what the page says about the scaling), ``height_m``, ``rate_note`` (the frame rate as
    the page shows it: `rate_text`).
    """
    sk = motion.skeleton
    _, scale, guess = scene_transform(motion)
    names = list(sk.names) + [s.name or f"{sk.names[s.parent]} End Site" for s in sk.end_sites]
    parents = list(sk.parents) + [s.parent for s in sk.end_sites]
    header: dict[str, Any] = {
        "name": os.path.basename(os.fspath(path)),
        "path": os.fspath(path),
        "frames": motion.num_frames,
        "frame_time": motion.frame_time,
        "names": names,
        "parents": parents,
        "num_joints": sk.num_joints,
        "channels": [list(c) for c in sk.channels],
        "channel_start": list(sk.channel_start),
        "num_channels": sk.num_channels,
        "up_axis": guess.up_axis,
        "unit": guess.unit,
        "metres_per_unit": scale,
        "unit_note": _unit_note(guess, scale),
        "height_m": guess.height * scale,
        "rate_note": rate_text(motion.frame_time),
    }
    positions = scene_positions(motion, progress)
    values = np.ascontiguousarray(motion.values, dtype="<f4")
    return PackedMotion(header, positions.astype("<f4", copy=False).tobytes(), values.tobytes())


def unpack_positions(packed: PackedMotion) -> np.ndarray:
    """Decode the positions blob back to ``[frames, points, 3]`` float32 (the inverse of `pack_motion`)."""
    h = packed.header
    return np.frombuffer(packed.positions, dtype="<f4").reshape(h["frames"], len(h["names"]), 3)


def unpack_values(packed: PackedMotion) -> np.ndarray:
    """Decode the values blob back to ``[frames, channels]`` float32."""
    h = packed.header
    return np.frombuffer(packed.values, dtype="<f4").reshape(h["frames"], h["num_channels"])
