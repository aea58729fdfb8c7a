"""People built unlike a skeleton: its segments lengthened or shortened, left and right alike.

A segment is the chain of joints between two body points of the joint map (the body points are those a COCO-17 map
puts on the skeleton: shoulders, elbows, wrists, hips, knees, ankles; the pelvis is the root). `SEGMENTS` names
them; scaling one multiplies every OFFSET along its chain (End Sites and side branches keep theirs), so the same
channel values pose a body of other proportions. The root's position channels are scaled by the change of leg
length, so that a standing figure stays on its floor and its steps match its legs.

Factors are plain numbers (1.0 = unchanged); a proportions file is JSON ``{"thigh": 1.08, "forearm": 0.93, ...}``
with any subset of `SEGMENTS`' names.

`segment_lengths` measures a skeleton's segments as the body's observable lengths: the straight distance between
the two body points of a limb, the width between the hips and between the shoulders, mid-hip to mid-shoulder
("spine") and mid-shoulder to nose ("neck"), in the reference pose, in the skeleton's units; the mean of left and
right for the limbs.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass

import numpy as np

import bvh
from capture import JointMap
from capture.body_segments import SEGMENTS as SEGMENTS
from capture.body_segments import segment_chains as segment_chains
from capture.body_segments import segment_distances

from .errors import SyntheticError


@dataclass(frozen=True)
class Proportions:
    """Length factors per segment (`SEGMENTS`; missing ones are 1)."""

    factors: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        for name, value in self.factors:
            if name not in SEGMENTS:
                raise SyntheticError(f"unknown segment {name!r}; valid: {', '.join(SEGMENTS)}")
            if not (np.isfinite(value) and 0.5 <= value <= 2.0):
                raise SyntheticError(f"segment {name}: factor {value!r} is outside 0.5-2.0")

    def get(self, name: str) -> float:
        return dict(self.factors).get(name, 1.0)

    def to_json(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.factors}

    @classmethod
    def from_json(cls, data: object, source: str = "proportions") -> Proportions:
        if not isinstance(data, dict) or not all(isinstance(v, int | float) for v in data.values()):
            raise SyntheticError(f"{source}: expected {{segment: factor}} with segments among {', '.join(SEGMENTS)}")
        try:
            return cls(tuple((str(k), float(v)) for k, v in data.items()))
        except SyntheticError as err:
            raise SyntheticError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Proportions:
        p = os.fspath(path)
        try:
            with open(p, encoding="utf-8") as f:
                data = json.load(f)
        except FileNotFoundError:
            raise SyntheticError(f"{p}: no such proportions file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise SyntheticError(f"{p}: not a JSON proportions file ({err})") from None
        return cls.from_json(data, p)


def random_proportions(rng: np.random.Generator, spread: float = 0.15) -> Proportions:
    """Every segment's factor uniform in ``[1 - spread, 1 + spread]`` (the same for left and right)."""
    return Proportions(tuple((name, float(rng.uniform(1.0 - spread, 1.0 + spread))) for name in SEGMENTS))


def segment_lengths(
    skeleton: bvh.Skeleton, joint_map: JointMap, reference: np.ndarray | None = None
) -> dict[str, float]:
    """Each segment's length (module docstring) in skeleton units, measured in the reference pose (local
    rotations ``[joints, 3, 3]``; None: the rest pose); segments the map cannot place are left out."""
    local = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)) if reference is None else reference
    pos, rot = bvh.forward_kinematics(skeleton.parents, local, skeleton.offsets)
    d = joint_map.as_dict()
    at = {k: pos[skeleton.index(e.joint)] + rot[skeleton.index(e.joint)] @ np.asarray(e.offset) for k, e in d.items()}
    return lengths_of_points(at)


def lengths_of_points(at: dict[str, np.ndarray]) -> dict[str, float]:
    """`segment_lengths` of body points ``{keypoint name: position [..., 3]}`` (COCO-17 names; any leading shape,
    measured per element and the median taken)."""

    def dist(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.nanmedian(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)))

    return {k: float(v) for k, v in segment_distances(at, dist).items()}


def proportioned(motion: bvh.Motion, proportions: Proportions, joint_map: JointMap) -> bvh.Motion:
    """``motion`` on its skeleton re-proportioned by ``proportions`` (see the module docstring); the same channel
    values, the root's position channels scaled by the leg's length change."""
    sk = motion.skeleton
    offsets = np.array(sk.offsets, dtype=np.float64)
    chains = segment_chains(sk, joint_map)
    lengths = {
        n: float(np.sum(np.linalg.norm(sk.offsets[chains[n]], axis=1))) for n in ("thigh", "shank") if n in chains
    }
    leg = sum(lengths.values())
    ratio = sum(proportions.get(n) * v for n, v in lengths.items()) / leg if leg > 0 else 1.0
    for name, joints in chains.items():
        offsets[joints] *= ratio if name == "pelvis_height" else proportions.get(name)
    values = np.array(motion.values)
    live = sk.position_columns[sk.roots[0]]
    values[:, live[live >= 0]] *= ratio
    skeleton = dataclasses.replace(sk, offsets=offsets)
    return bvh.Motion(skeleton, motion.frame_time, values)
