"""The body's segments: observable lengths between COCO-17 body points, and the skeleton joints that make each.

Segments (`SEGMENTS`): a limb's two body points (`LIMBS`; thigh: hip-knee, shank: knee-ankle, upper arm:
shoulder-elbow, forearm: elbow-wrist; left and right alike), the width between the hips and between the shoulders,
mid-hip to mid-shoulder (``spine``) and mid-shoulder to the nose (``neck``).

The solver (the subject's proportions) and synthetic captures (people built unlike a skeleton) measure segments the
same way, so this lives here, in the package both may import (as `capture.joint_map` does). It works on a
skeleton's parent indices and joint names through the joint map, not on `bvh` types, because `capture` imports no
other package of ours.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .joint_map import JointMap

SEGMENTS: tuple[str, ...] = ("thigh", "shank", "upper_arm", "forearm", "hips", "shoulders", "spine", "neck")
LIMBS = {"thigh": ("hip", "knee"), "shank": ("knee", "ankle"), "upper_arm": ("shoulder", "elbow"),
         "forearm": ("elbow", "wrist")}  # fmt: skip
"""segment -> (proximal body point, distal body point), without the ``left_`` / ``right_`` side."""


def _norm(a: Any, b: Any) -> np.ndarray:
    return np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)


def segment_distances(at: dict[str, Any], dist: Callable[[Any, Any], Any] = _norm) -> dict[str, Any]:
    """Each segment's length of body points ``{COCO-17 name: position [..., 3]}``, as ``dist(a, b)`` measures the
    distance of two points (default: the Euclidean one, keeping any leading shape ``[...]``); a limb's is the mean
    of its left and right. Segments whose body points are not all given are left out."""
    out: dict[str, Any] = {}
    for name, (a, b) in LIMBS.items():
        sides = [
            dist(at[f"{s}_{a}"], at[f"{s}_{b}"]) for s in ("left", "right") if f"{s}_{a}" in at and f"{s}_{b}" in at
        ]
        if sides:
            out[name] = np.mean(sides, axis=0)
    hips = "left_hip" in at and "right_hip" in at
    if hips:
        out["hips"] = dist(at["left_hip"], at["right_hip"])
    if "left_shoulder" in at and "right_shoulder" in at:
        out["shoulders"] = dist(at["left_shoulder"], at["right_shoulder"])
        mid_sh = 0.5 * (np.asarray(at["left_shoulder"]) + np.asarray(at["right_shoulder"]))
        if hips:
            out["spine"] = dist(mid_sh, 0.5 * (np.asarray(at["left_hip"]) + np.asarray(at["right_hip"])))
        if "nose" in at:
            out["neck"] = dist(at["nose"], mid_sh)
    return out


def _chain(parents: tuple[int, ...], top: int, bottom: int) -> list[int]:
    """The joints from ``top`` (excluded) down to ``bottom`` (included); empty unless ``bottom`` descends from it."""
    out, j = [], bottom
    while j >= 0 and j != top:
        out.append(j)
        j = parents[j]
    return out[::-1] if j == top else []


def _ancestors(parents: tuple[int, ...], j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = parents[j]
    return out


def segment_chains(skeleton: Any, joint_map: JointMap) -> dict[str, list[int]]:
    """The joints whose OFFSETs make each segment, both sides together (segments the map cannot place are left
    out), and ``"pelvis_height"``: the chain from the root to where the legs part, which the leg's change scales.

    ``skeleton``: a `bvh.Skeleton` (its ``parents``, ``roots`` and ``index(name)`` are used).
    """
    idx = {k: skeleton.index(e.joint) for k, e in joint_map.as_dict().items()}
    par = skeleton.parents
    chains: dict[str, list[int]] = {}
    for name, (a, b) in LIMBS.items():
        chains[name] = [j for s in ("left", "right") if f"{s}_{a}" in idx and f"{s}_{b}" in idx
                        for j in _chain(par, idx[f"{s}_{a}"], idx[f"{s}_{b}"])]  # fmt: skip
    root = skeleton.roots[0]
    pelvis = root
    if "left_hip" in idx and "right_hip" in idx:
        right = set(_ancestors(par, idx["right_hip"]))
        pelvis = next(j for j in _ancestors(par, idx["left_hip"]) if j in right)  # where the legs part
        chains["hips"] = _chain(par, pelvis, idx["left_hip"]) + _chain(par, pelvis, idx["right_hip"])
        chains["pelvis_height"] = _chain(par, root, pelvis)  # what holds the pelvis up: follows the legs
    if "left_shoulder" in idx and "right_shoulder" in idx:
        right = set(_ancestors(par, idx["right_shoulder"]))
        branch = next(j for j in _ancestors(par, idx["left_shoulder"]) if j in right)  # where the arms part
        below = set(_ancestors(par, pelvis))
        start = next(j for j in _ancestors(par, branch) if j in below)  # where the spine leaves the pelvis's chain
        chains["spine"] = _chain(par, start, branch)
        chains["shoulders"] = _chain(par, branch, idx["left_shoulder"]) + _chain(par, branch, idx["right_shoulder"])
        head = next((idx[k] for k in ("nose", "left_eye", "left_ear") if k in idx), None)
        if head is not None:
            chains["neck"] = _chain(par, branch, head)
    return {k: v for k, v in chains.items() if v}
