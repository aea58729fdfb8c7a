"""The subject's own body: its segment lengths measured from the track, and the skeleton rebuilt with them.

`measure_subject` lifts the track with the learned prior (`solver.prior_lengths`), corrects each segment by the
prior's known bias (`PRIOR_BIAS`), bounds it to human ranges (`solver.proportions.bounded`) and sizes the set to the
target skeleton's body scale (mid-hip to mid-shoulder plus the leg), so that without a stature the subject is as big
as the target skeleton (a single camera cannot tell a small person near from a tall one far); `FitConfig.height`
scales the rebuilt skeleton afterwards as it scales any target. `subject_skeleton` rebuilds the target on them.

Lengths: the target skeleton's units (metres for the built-in one).
"""

from __future__ import annotations

import numpy as np

import bvh
from capture import Camera, JointMap, Track2D

from .errors import SolverError
from .model import build_model
from .proportions import SubjectLengths, body_scale_of, bounded, segment_lengths, with_lengths

# The prior's length of each segment relative to the body scale is biased (its training bodies, CMU's skeletons,
# are built otherwise than `bvh.default`'s and it regresses toward them): the true share over the prior's, the
# median over 12 synthetic captures of the built-in skeleton (walk, squat, golf_swing, jumping_jacks, arm_raises,
# turn; 2 seeds and azimuths each, 1.5 px noise) with the shipped lifter; `benchmarks/accuracy/body.py --calibrate`
# measures them again (after the lifter is retrained).
PRIOR_BIAS = {"thigh": 1.018, "shank": 0.900, "upper_arm": 1.228, "forearm": 1.009, "hips": 1.011,
              "shoulders": 1.211, "spine": 1.083, "neck": 0.900}  # fmt: skip
DEFAULT_FOV_DEG = 55.0  # the prior's view when no camera or focal length is given (its ratios hardly depend on it)


def target_joint_map(skeleton: bvh.Skeleton, layout: object, joint_map: JointMap | None) -> JointMap:
    """The joint map a fit of ``skeleton`` uses for ``layout`` (``joint_map``, or the name rules')."""
    return build_model(skeleton, layout, joint_map).joint_map


def measure_subject(
    track: Track2D,
    skeleton: bvh.Skeleton,
    joint_map: JointMap | None = None,
    *,
    camera: Camera | None = None,
    focal_px: float | None = None,
    min_score: float = 0.3,
    bias: dict[str, float] | None = None,
) -> SubjectLengths:
    """The subject's segment lengths (``skeleton``'s units, its body scale) from ``track``: see the module
    docstring. ``camera`` or ``focal_px`` give the prior its view (else a typical camera's); segments the prior
    cannot measure (their keypoints unseen) keep ``skeleton``'s. SolverError when the track's layout lacks
    COCO-17's body points."""
    from .prior_lengths import prior_lengths

    if camera is None:
        if focal_px:
            camera = Camera(track.width, track.height, focal_px, focal_px, track.width / 2, track.height / 2)
        else:
            camera = Camera.from_fov(track.width, track.height, DEFAULT_FOV_DEG)
    jm = target_joint_map(skeleton, track.layout, joint_map)
    own = segment_lengths(skeleton, jm)
    if any(k not in own for k in ("spine", "thigh", "shank")):
        raise SolverError("cannot measure the subject: the joint map places no hips, shoulders, knees or ankles")
    ratios = prior_lengths(track, camera, min_score)
    if any(k not in ratios for k in ("spine", "thigh", "shank")):
        raise SolverError(
            f"cannot measure the subject's proportions from {track.layout.name} keypoints: the hips, shoulders, "
            "knees and ankles must be seen (give --skeleton, or --actor with a profile)"
        )
    corr = PRIOR_BIAS if bias is None else bias
    ratios = {k: v * corr.get(k, 1.0) for k, v in ratios.items()}
    scale = body_scale_of(own) / body_scale_of(ratios)
    measured = {k: (ratios[k] * scale if k in ratios else v) for k, v in own.items()}
    return SubjectLengths.of(bounded(measured, own), "prior")


def subject_skeleton(
    skeleton: bvh.Skeleton, layout: object, joint_map: JointMap | None, subject: SubjectLengths
) -> bvh.Skeleton:
    """``skeleton`` with the subject's segment lengths (same hierarchy, names, channels; the OFFSETs along each
    segment scaled)."""
    jm = target_joint_map(skeleton, layout, joint_map)
    lengths = {k: v for k, v in subject.lengths if np.isfinite(v) and v > 0}
    return with_lengths(skeleton, jm, lengths)
