"""The subject's proportions: one symmetric set of segment lengths, measured on a skeleton or predicted by the
learned prior, and a skeleton rebuilt with them.

Segments (`SEGMENTS`) are the body's observable lengths between COCO-17 body points: a limb's two joints (thigh:
hip-knee, shank: knee-ankle, upper arm: shoulder-elbow, forearm: elbow-wrist; left and right alike), the width
between the hips and between the shoulders, mid-hip to mid-shoulder (``spine``) and mid-shoulder to the nose
(``neck``). On a skeleton they are measured in its reference pose through the joint map (the points its keypoints
sit on), in skeleton units; the prior's are in its body scales (`solver.prior.features.body_scale`: mid-hip to
mid-shoulder plus the leg, about 0.78 of the stature).

`with_lengths` rebuilds a skeleton to given lengths by scaling the OFFSETs along each segment's chain of joints
(`segment_chains`; End Sites and side branches keep theirs), both sides by the same factor; the chain that holds the
pelvis up above the root follows the legs. Human ranges (`HUMAN_RANGE`): each segment's share of the body scale
within a factor of the built-in adult's (`bvh.default`, after D. A. Winter's tables).

(`synthetic.proportions` measures captures the same way: both measure and walk the segments with
`capture.body_segments`.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

import bvh
from capture import JointMap
from capture.body_segments import LIMBS as LIMBS
from capture.body_segments import SEGMENTS as SEGMENTS
from capture.body_segments import segment_chains as segment_chains
from capture.body_segments import segment_distances

# a segment's share of the body scale may differ from the built-in adult's by this factor either way
HUMAN_RANGE = (0.78, 1.28)


def body_points(skeleton: bvh.Skeleton, joint_map: JointMap, reference: np.ndarray | None = None) -> dict:
    """Every mapped keypoint's position ``[3]`` (skeleton units) in the reference pose (local rotations ``[joints,
    3, 3]``; None: the rest pose)."""
    local = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)) if reference is None else reference
    pos, rot = bvh.forward_kinematics(skeleton.parents, local, skeleton.offsets)
    out = {}
    for k, e in joint_map.as_dict().items():
        j = skeleton.index(e.joint)
        out[k] = pos[j] + rot[j] @ np.asarray(e.offset, dtype=np.float64)
    return out


def point_lengths(at: dict, reduce: str = "median") -> dict[str, float]:
    """Segment lengths of body points ``{COCO-17 name: position [..., 3]}`` (any leading shape: each element
    measured, then the median (``reduce="median"``) taken; ``"none"`` keeps them, as arrays ``[...]``)."""
    out = segment_distances(at)
    if reduce == "none":
        return out
    return {k: float(np.nanmedian(v)) for k, v in out.items()}


def segment_lengths(
    skeleton: bvh.Skeleton, joint_map: JointMap, reference: np.ndarray | None = None
) -> dict[str, float]:
    """Each segment's length (skeleton units) in the reference pose; segments the map cannot place are left out."""
    return point_lengths(body_points(skeleton, joint_map, reference))


def body_scale_of(lengths: dict[str, float]) -> float:
    """The body scale of segment lengths: spine plus thigh plus shank (the prior's unit)."""
    return lengths["spine"] + lengths["thigh"] + lengths["shank"]


def bounded(lengths: dict[str, float], reference: dict[str, float]) -> dict[str, float]:
    """``lengths`` with each segment's share of the body scale clipped to `HUMAN_RANGE` times ``reference``'s (the
    built-in adult's segment lengths); the body scale itself kept."""
    scale, ref_scale = body_scale_of(lengths), body_scale_of(reference)
    lo, hi = HUMAN_RANGE
    out = {}
    for k, v in lengths.items():
        share = reference[k] / ref_scale
        out[k] = float(np.clip(v / scale, lo * share, hi * share) * scale)
    return {k: v * scale / body_scale_of(out) for k, v in out.items()}


def with_lengths(
    skeleton: bvh.Skeleton,
    joint_map: JointMap,
    lengths: dict[str, float],
    reference: np.ndarray | None = None,
) -> bvh.Skeleton:
    """``skeleton`` with its segments at ``lengths`` (skeleton units; segments not given keep theirs), measured in
    the reference pose (local rotations ``[joints, 3, 3]``; None: the rest pose). The pelvis's height above the
    root follows the legs' change; every other OFFSET (the root's, feet, toes, End Sites) the body scale's, so that
    the same lengths rebuild the same skeleton whatever size it was before."""
    chains = segment_chains(skeleton, joint_map)
    offsets = np.array(skeleton.offsets, dtype=np.float64)
    before = segment_lengths(skeleton, joint_map, reference)
    grow = 1.0
    if all(k in before for k in ("spine", "thigh", "shank")):
        grow = body_scale_of({**before, **lengths}) / body_scale_of(before)
    in_chain = sorted({j for c in chains.values() for j in c})
    rest = np.setdiff1d(np.arange(skeleton.num_joints), in_chain)
    offsets[rest] *= grow
    sites = tuple(dataclasses.replace(e, offset=np.asarray(e.offset) * grow) for e in skeleton.end_sites)
    skeleton = dataclasses.replace(skeleton, end_sites=sites)
    leg0 = sum(np.linalg.norm(offsets[chains[n]], axis=1).sum() for n in ("thigh", "shank") if n in chains)
    order = [n for n in SEGMENTS if n in lengths and n in chains]
    for _ in range(12):  # spine and neck depend a little on the shoulders' chain: a few sweeps settle them
        sk = dataclasses.replace(skeleton, offsets=offsets)
        now = segment_lengths(sk, joint_map, reference)
        for name in order:
            if now.get(name, 0.0) > 1e-12:
                offsets[chains[name]] *= lengths[name] / now[name]
    if "pelvis_height" in chains and leg0 > 0:
        leg = sum(np.linalg.norm(offsets[chains[n]], axis=1).sum() for n in ("thigh", "shank") if n in chains)
        offsets[chains["pelvis_height"]] *= leg / leg0
    return dataclasses.replace(skeleton, offsets=offsets)


@dataclasses.dataclass(frozen=True)
class SubjectLengths:
    """One symmetric set of segment lengths.

    Attributes:
        lengths: ``((segment, length), ...)`` in `SEGMENTS` order, in metres (or the skeleton's units).
        source: how they were found (``"prior"``: measured from the keypoints, ``"actor"``: an actor profile's,
            ``"skeleton"``: the target skeleton's own).
        height: the stature of the skeleton built with them (same units; NaN when not known yet).
    """

    lengths: tuple[tuple[str, float], ...]
    source: str = "prior"
    height: float = float("nan")

    def as_dict(self) -> dict[str, float]:
        return dict(self.lengths)

    @classmethod
    def of(cls, lengths: dict[str, float], source: str, height: float = float("nan")) -> SubjectLengths:
        return cls(tuple((k, float(lengths[k])) for k in SEGMENTS if k in lengths), source, float(height))
