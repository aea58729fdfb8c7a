"""The skeleton a fit writes and its `BodyModel`: the given hierarchy, scaled to a stature when one is asked for.

Lengths: the skeleton's units (`bvh.guess_units` tells them; the stature asked for is in metres).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import bvh
from capture import JointMap

from .config import FitConfig
from .errors import SolverError
from .model import BodyModel, build_model


def stature(skeleton: bvh.Skeleton, reference: np.ndarray | None = None) -> tuple[float, float]:
    """``(height in skeleton units, metres per unit)`` of the reference pose (local rotations ``[joints, 3, 3]``;
    None: the rest pose)."""
    if reference is None:
        pose = bvh.Motion(skeleton, 1.0, np.zeros((1, skeleton.num_channels)))
    else:
        roots = skeleton.offsets[list(skeleton.roots)][None]
        pose = bvh.Motion.from_rotations(skeleton, roots, reference[None], 1.0)
    guess = bvh.guess_units(pose)
    return guess.height, guess.metres_per_unit


def scaled_to_height(
    skeleton: bvh.Skeleton, height_m: float | None, reference: np.ndarray | None = None
) -> bvh.Skeleton:
    """``skeleton`` scaled so that its reference pose stands ``height_m`` metres tall (None: unchanged)."""
    if height_m is None:
        return skeleton
    units, metres = stature(skeleton, reference)
    if not np.isfinite(metres):
        raise SolverError("cannot scale to --height: the skeleton's unit is unknown (not m, cm, mm, dm or inches)")
    return skeleton.scaled((height_m / metres) / units)


def target(
    skeleton: bvh.Skeleton | bvh.Motion, layout: Any, joint_map: JointMap | None, config: FitConfig
) -> tuple[bvh.Skeleton, BodyModel]:
    """The skeleton the fit writes (scaled to ``config.height``) and its `BodyModel` for the keypoint ``layout``
    (a skeleton file's motion gives the reference pose, `bvh.reference_rotations`)."""
    reference = None
    if isinstance(skeleton, bvh.Motion):
        reference = bvh.reference_rotations(skeleton)
        skeleton = skeleton.skeleton
    target_skeleton = scaled_to_height(skeleton, config.height, reference)
    return target_skeleton, build_model(target_skeleton, layout, joint_map, config.max_flexion_deg, reference)
