"""`RenderBody`: the body the renderer draws: capsules along bones, a torso quadrilateral and a head sphere, for any
skeleton (not the solver's `solver.BodyModel`).

Radii are fractions of the figure's height (``stature``, file units) times ``body_width`` (1.0 = a normal adult;
the "body fat" slider), chosen per bone from what the joint map says the bone is (thigh, shank, upper arm, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bvh
from capture import JointMap

# radius as a fraction of stature, by the keypoint at the bone's child end (or the body part the bone belongs to)
_RADIUS = {
    "thigh": 0.040,
    "shank": 0.030,
    "foot": 0.020,
    "upper_arm": 0.026,
    "forearm": 0.021,
    "hand": 0.014,
    "spine": 0.070,
    "pelvis": 0.050,
    "clavicle": 0.028,
    "neck": 0.027,
    "other": 0.015,
}
HEAD_RADIUS = 0.055  # of stature, not scaled by body_width


@dataclass(frozen=True, eq=False)
class RenderBody:
    """Primitives of the rendered body.

    Attributes:
        bone_joints: ``[bones, 2]`` (start joint, end joint) indices; an end of -1 - s means End Site ``s``.
        bone_radius: ``[bones]`` capsule radius, file units.
        bone_kind: ``[bones]`` what each bone is (``thigh``, ``spine``, ``pelvis``, ...).
        torso: joint indices of (left shoulder, right shoulder, right hip, left hip), or None.
        torso_radius: rounding of the torso outline, file units.
        head: the head joint index (or -1) and ``head_centre_local [3]`` the sphere centre in its frame.
        head_radius: file units.
        keypoint_radius: ``[keypoints]`` the radius of the body around each keypoint's joint (its thickest bone).
    """

    bone_joints: np.ndarray
    bone_radius: np.ndarray
    bone_kind: tuple[str, ...]
    torso: tuple[int, int, int, int] | None
    torso_radius: float
    head: int
    head_centre_local: np.ndarray
    head_radius: float
    keypoint_radius: np.ndarray


def _descendants(skeleton: bvh.Skeleton, joint: int) -> set[int]:
    out: set[int] = set()
    stack = [joint]
    while stack:
        j = stack.pop()
        for c in skeleton.children[j]:
            out.add(c)
            stack.append(c)
    return out


def _ancestors(skeleton: bvh.Skeleton, joint: int) -> list[int]:
    out = []
    while joint >= 0:
        out.append(joint)
        joint = skeleton.parents[joint]
    return out


def render_body(skeleton: bvh.Skeleton, joint_map: JointMap, stature: float, body_width: float = 1.0) -> RenderBody:
    """The body primitives of ``skeleton`` (see `RenderBody`); ``stature`` in file units."""
    names = skeleton.names
    entries = joint_map.as_dict()
    kp_joint = {k: names.index(e.joint) for k, e in entries.items() if e.joint in names}
    part: dict[int, str] = {}  # end joint -> part
    for side in ("left", "right"):
        for key, name in (("knee", "thigh"), ("ankle", "shank"), ("elbow", "upper_arm"), ("wrist", "forearm")):
            if f"{side}_{key}" in kp_joint:
                part[kp_joint[f"{side}_{key}"]] = name
        for key, name in (("shoulder", "clavicle"), ("hip", "pelvis")):
            if f"{side}_{key}" in kp_joint:
                part.setdefault(kp_joint[f"{side}_{key}"], name)
    feet = set().union(
        *(_descendants(skeleton, kp_joint[f"{s}_ankle"]) for s in ("left", "right") if f"{s}_ankle" in kp_joint)
    )
    hands = set().union(
        *(_descendants(skeleton, kp_joint[f"{s}_wrist"]) for s in ("left", "right") if f"{s}_wrist" in kp_joint)
    )
    face_keys = [k for k in ("nose", "left_eye", "right_eye", "head") if k in kp_joint]
    head = kp_joint[face_keys[0]] if face_keys else next((j for j, n in enumerate(names) if "head" in n.lower()), -1)
    neck = next((j for j, n in enumerate(names) if "neck" in n.lower()), -1)
    spine = set(_ancestors(skeleton, neck)) if neck >= 0 else set()
    face = _descendants(skeleton, head) | {head} if head >= 0 else set()

    def classify(start: int, end: int) -> str | None:
        if end in face or (end < 0 and start in face):
            return None
        if end >= 0 and end in part:
            return part[end]
        if (end >= 0 and end in feet) or (end < 0 and start in feet):
            return "foot"
        if (end >= 0 and end in hands) or (end < 0 and start in hands):
            return "hand"
        if end >= 0 and end in spine and start in spine:
            return "spine"
        if end == head:
            return "neck"
        return "other"

    bones, radii, kinds = [], [], []
    scale = stature * body_width
    mapped = set(kp_joint.values())
    # a root with one child and no keypoint is a reference/trajectory joint (often on the floor): no bone from it
    reference = {r for r in skeleton.roots if len(skeleton.children[r]) == 1 and r not in mapped}
    for j, p in enumerate(skeleton.parents):
        length = float(np.linalg.norm(skeleton.offsets[j]))
        if p >= 0 and length > 1e-4 * stature and p not in reference:
            kind = classify(p, j)
            if kind in ("spine", "other") and length > 0.35 * stature:
                kind = None  # not a body segment of a human (a helper bone)
            if kind is not None:
                bones.append((p, j))
                radii.append(_RADIUS[kind] * scale)
                kinds.append(kind)
    for s, site in enumerate(skeleton.end_sites):
        if np.linalg.norm(site.offset) > 1e-4 * stature:
            kind = classify(site.parent, -1)
            if kind in ("foot", "hand"):
                bones.append((site.parent, -1 - s))
                radii.append(_RADIUS[kind] * scale)
                kinds.append(kind)
    torso_keys = ("left_shoulder", "right_shoulder", "right_hip", "left_hip")
    torso = tuple(kp_joint[k] for k in torso_keys) if all(k in kp_joint for k in torso_keys) else None
    centre = np.zeros(3)
    if head >= 0:
        site = next((s.offset for s in skeleton.end_sites if s.parent == head), None)
        child = next(iter(skeleton.children[head]), None)
        along = site if site is not None else (skeleton.offsets[child] if child is not None else skeleton.offsets[head])
        length = float(np.linalg.norm(along))
        up = along / length if length > 1e-9 else np.zeros(3)
        ears = [entries[k] for k in ("left_ear", "right_ear") if k in entries and kp_joint[k] == head]
        if len(ears) == 2:  # the joint map places the ears beside the head's centre, a little below it
            centre = 0.5 * (np.asarray(ears[0].offset) + np.asarray(ears[1].offset)) + up * 0.02 * stature
        else:
            centre = up * min(0.5 * length, HEAD_RADIUS * stature)
    bone_joints = np.array(bones, dtype=np.int64).reshape(-1, 2)
    bone_radius = np.array(radii, dtype=np.float64)
    kr = np.zeros(joint_map.layout.num_keypoints)
    for k, e in entries.items():
        j = names.index(e.joint)
        touching = (bone_joints[:, 0] == j) | (bone_joints[:, 1] == j)
        kr[joint_map.layout.index(k)] = bone_radius[touching].max() if np.any(touching) else 0.0
    return RenderBody(
        bone_joints=bone_joints,
        bone_radius=bone_radius,
        bone_kind=tuple(kinds),
        torso=torso,  # type: ignore[arg-type]
        torso_radius=0.045 * scale,
        head=head,
        head_centre_local=centre,
        head_radius=HEAD_RADIUS * stature,
        keypoint_radius=kr,
    )


def bone_endpoints(
    body: RenderBody, skeleton: bvh.Skeleton, positions: np.ndarray, rotations: np.ndarray
) -> np.ndarray:
    """World ends of every bone ``[frames, bones, 2, 3]`` from FK ``positions [frames, joints, 3]``/rotations."""
    start = positions[:, body.bone_joints[:, 0]]
    ends = body.bone_joints[:, 1]
    end = np.empty_like(start)
    joint_end = ends >= 0
    end[:, joint_end] = positions[:, ends[joint_end]]
    if np.any(~joint_end):
        sites = [skeleton.end_sites[-1 - e] for e in ends[~joint_end]]
        local = np.stack([s.offset for s in sites])
        end[:, ~joint_end] = bvh.transform_points(positions, rotations, [s.parent for s in sites], local)
    return np.stack([start, end], axis=2)
