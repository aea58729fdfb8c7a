"""Flexion angles between body segments, and anatomical names for joints.

Convention: the flexion angle at a joint is the angle between the parent segment (parent -> joint) and the child
segment (joint -> child), i.e. 180 degrees minus the included angle at the joint, in **degrees**: a straight knee or
elbow is 0, a knee bent to a right angle is 90. It is unsigned (the angle between two directions), computed from
world positions, so it does not depend on the file's Euler orders or rest pose. Segments of zero length (a
zero OFFSET) are skipped: the parent point is the nearest ancestor at a distinct place, the child point the main
chain child's. The main chain child of a joint with several children is the one on the same body side (``Spine1``
-> ``Neck`` rather than a shoulder; ``Hips`` -> ``Spine``), the one with the deepest sub-chain among those; a joint
with no child joint uses its End Site.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

import bvh

from .errors import MonocapError

_ASF_CORES = {"hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand"}
_ANATOMICAL = re.compile(r"^(left|right)_?(shoulder|elbow|wrist|hip|knee|ankle)$")


def body_side(name: str) -> str | None:
    """``"left"``, ``"right"`` or None from a joint name (``LeftArm``, ``upperarm.L``, ``lhumerus``, ``Arm_R``)."""
    low = name.split(":")[-1].lower()
    if low.startswith("left"):
        return "left"
    if low.startswith("right"):
        return "right"
    m = re.search(r"[._ -]([lr])$", low) or re.match(r"^([lr])[._ -]", low)
    if m:
        return "left" if m.group(1) == "l" else "right"
    m = re.match(r"^([lr])(.+)$", low)
    if m and re.sub(r"[\d_. -]", "", m.group(2)) in _ASF_CORES:
        return "left" if m.group(1) == "l" else "right"
    return None


def _depth(children: list[list[int]], j: int) -> int:
    return 1 + max((_depth(children, c) for c in children[j]), default=0)


def main_child(skeleton: bvh.Skeleton, joint: int) -> int | None:
    """The main chain child of ``joint`` (see the module docstring), or None for a joint without child joints."""
    children: list[list[int]] = [[] for _ in skeleton.names]
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            children[p].append(j)
    kids = children[joint]
    if not kids:
        return None
    side = body_side(skeleton.names[joint])
    same = [c for c in kids if body_side(skeleton.names[c]) == side] or kids
    return max(same, key=lambda c: (_depth(children, c), -c))


def _segment_points(skeleton: bvh.Skeleton, joint: int) -> tuple[int, tuple[str, int]]:
    """(proximal joint index, ("joint" | "site", index)) for the two segments meeting at ``joint``."""
    rest = skeleton.rest_positions()
    name = skeleton.names[joint]
    parent = skeleton.parents[joint]
    while parent >= 0 and np.linalg.norm(rest[parent] - rest[joint]) < 1e-9:
        parent = skeleton.parents[parent]
    if parent < 0:
        raise MonocapError(f"joint {name!r} has no parent segment (it is a root); a flexion angle needs one")
    child = main_child(skeleton, joint)
    while child is not None and np.linalg.norm(skeleton.offsets[child]) < 1e-9:
        child = main_child(skeleton, child)
    if child is not None:
        return parent, ("joint", child)
    sites = [i for i, s in enumerate(skeleton.end_sites) if s.parent == joint and np.linalg.norm(s.offset) > 1e-9]
    if not sites:
        raise MonocapError(f"joint {name!r} has no child segment (no child joint or End Site); pick another joint")
    return parent, ("site", sites[0])


def flexion_angles(motion: bvh.Motion, joints: Sequence[int | str]) -> np.ndarray:
    """Flexion angle of each of ``joints`` every frame ``[frames, len(joints)]``, degrees (0 = straight)."""
    sk = motion.skeleton
    idx = [sk.index(j) if isinstance(j, str) else int(j) for j in joints]
    pos = motion.world_positions()
    sites = motion.end_site_positions() if sk.end_sites else None
    out = np.empty((motion.num_frames, len(idx)))
    for n, j in enumerate(idx):
        parent, (kind, child) = _segment_points(sk, j)
        distal = pos[:, child] if kind == "joint" else sites[:, child]  # type: ignore[index]
        u = pos[:, j] - pos[:, parent]
        v = distal - pos[:, j]
        cos = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
        out[:, n] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return out


def resolve_joint(motion: bvh.Motion, name: str) -> str:
    """The skeleton joint meant by ``name``: the joint itself, or an anatomical limb name (``LeftKnee``,
    ``left_elbow``, ``right-hip``) found by the name rules of `capture.joint_map_by_rules` (so ``LeftKnee`` is
    ``LeftLeg`` on a CMU-style skeleton). MonocapError listing the joints when neither matches."""
    sk = motion.skeleton
    if name in sk.names:
        return name
    keypoint = anatomical_keypoint(name)
    if keypoint is not None:
        from capture import COCO17, CaptureError
        from synthetic.motion_comparison import rules_joint_map

        try:
            entry = rules_joint_map(motion, COCO17).as_dict().get(keypoint)
        except CaptureError:
            entry = None
        if entry is not None:
            return entry.joint
    raise MonocapError(f"no joint named {name!r}; joints: {', '.join(sk.names)}")


def anatomical_keypoint(name: str) -> str | None:
    """The keypoint an anatomical limb name means (``LeftKnee``, ``left_elbow``, ``right-hip``, ``Right Wrist`` ->
    ``left_knee`` ...), or None for any other name."""
    snake = re.sub(r"(?<=[a-z])(?=[A-Z])", "_", name.strip()).lower().replace("-", "_").replace(" ", "_")
    m = _ANATOMICAL.match(snake)
    return None if m is None else f"{m.group(1)}_{m.group(2)}"
