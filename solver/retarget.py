"""Retargeting: a motion solved on the subject's own proportions transferred onto another rig.

The rig keeps its hierarchy, names, OFFSETs and channel orders; what is transferred is where the limbs point.
Correspondence is by body point: a keypoint's joint on the source (its joint map) and on the rig (the rig's).

1. Alignment of the rest poses: the rotation ``A`` taking the rig's reference-pose body frame (left: hip to hip,
   up: mid-hip to mid-shoulder) onto the source's (the rig may face another way, or be Z up).
2. Rotations: every rig joint that carries a body point turns in the world as the source's joint carrying that
   point turns from the source's rest pose (``W_rig = W_src W_src_rest^T A W_rig_rest``); other joints keep their
   reference-pose rotation relative to their parent.
3. A direction-only solve: proximal to distal (torso, neck, then each limb's upper and lower bone), the rig joint
   at the segment's top is swung by the smallest rotation that makes the segment's direction (from body point to
   body point) the source's; everything below follows. Limb directions then match the source's exactly where a
   chain is straight, and to within the bend of a rig's intermediate joints elsewhere.
4. The root path: the source's mid-hip path scaled by the ratio of leg lengths (rig over source), in the rig's
   units; then feet kept on the floor: on the frames where a source foot stands (``planted``, or within
   `STANCE_HEIGHT_M` of the floor and slow), the rig's lowest point of that foot is brought onto the floor by a
   vertical shift of the root, interpolated between stance frames.

World frame: the source's (Y up, floor at y = 0); lengths: metres for the source, the rig's file units for the
output (`bvh.guess_units`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix
from capture import JointMap

from .errors import SolverError
from .model import build_model

LEGS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
STANCE_HEIGHT_M = 0.05
STANCE_SPEED_M_S = 0.35
# (segment top, segment bottom) body points, proximal to distal; "mid_hip", "mid_shoulder" are midpoints
PAIRS = (("mid_hip", "mid_shoulder"), ("mid_shoulder", "nose"),
         *((f"{s}_{a}", f"{s}_{b}") for s in ("left", "right")
           for a, b in (("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow"), ("elbow", "wrist"))))  # fmt: skip


@dataclass(frozen=True)
class Retargeted:
    """A retargeted motion and how well it matches.

    Attributes:
        motion: on the rig's skeleton (its units), Y up, floor at 0.
        direction_error_deg: ``[frames, pairs]`` angle between each segment's direction on the rig and on the
            source (`PAIRS` that both map), degrees.
        pairs: the names of those segments (``"left_hip-left_knee"``, ...).
        stance: ``[frames, 2]`` left and right foot standing (source).
        foot_height: ``[frames, 2]`` the rig's lowest point of each foot above the floor, metres.
        leg_ratio: rig leg length over the source's.
    """

    motion: bvh.Motion
    direction_error_deg: np.ndarray
    pairs: tuple[str, ...]
    stance: np.ndarray
    foot_height: np.ndarray
    leg_ratio: float


def _points(
    pos: np.ndarray, rot: np.ndarray, sk: bvh.Skeleton, jm: JointMap, scale: float = 1.0
) -> dict[str, np.ndarray]:
    """Body points ``{name: [..., 3]}`` of poses ``pos [..., joints, 3]``, ``rot [..., joints, 3, 3]`` (the map's
    offsets times ``scale``, to the positions' units)."""
    out = {}
    for k, e in jm.as_dict().items():
        j = sk.index(e.joint)
        out[k] = pos[..., j, :] + rot[..., j, :, :] @ (scale * np.asarray(e.offset, dtype=np.float64))
    for mid, (a, b) in (("mid_hip", ("left_hip", "right_hip")), ("mid_shoulder", ("left_shoulder", "right_shoulder"))):
        if a in out and b in out:
            out[mid] = 0.5 * (out[a] + out[b])
    return out


def _body_frame(p: dict[str, np.ndarray]) -> np.ndarray:
    """``[..., 3, 3]`` columns left, up, forward of the body at body points ``p``."""
    left = p["left_hip"] - p["right_hip"] + p.get("left_shoulder", 0) - p.get("right_shoulder", 0)
    up = p["mid_shoulder"] - p["mid_hip"]
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    left = left - up * np.sum(left * up, axis=-1, keepdims=True)
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    return np.stack([left, up, np.cross(left, up)], axis=-1)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[..., 3, 3]`` the smallest rotation taking directions ``a`` to ``b`` (``[..., 3]``)."""
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    unit = np.where(s > 1e-9, axis / np.maximum(s, 1e-12), 0.0)
    return np.asarray(axis_angle_to_matrix(unit * angle))


def _descendants(parents: tuple[int, ...], j: int) -> np.ndarray:
    out = {j}
    for k, p in enumerate(parents):
        if p in out:
            out.add(k)
    return np.array(sorted(out))


def _top_joint(sk: bvh.Skeleton, jm: JointMap, top: str, bottom: str) -> int:
    """The rig joint to swing for a segment: the top body point's joint, or for the torso and neck the first joint
    on the path from the pelvis (the legs' common ancestor) toward the bottom point."""
    d = jm.as_dict()
    idx = {k: sk.index(e.joint) for k, e in d.items()}
    if top not in ("mid_hip", "mid_shoulder"):
        return idx[top]
    par = sk.parents

    def ancestors(j: int) -> list[int]:
        out = []
        while j >= 0:
            out.append(j)
            j = par[j]
        return out

    a, b = ("left_hip", "right_hip") if top == "mid_hip" else ("left_shoulder", "right_shoulder")
    right = set(ancestors(idx[b]))
    base = next(j for j in ancestors(idx[a]) if j in right)
    end = idx["left_shoulder"] if bottom == "mid_shoulder" else idx[bottom]
    path = ancestors(end)
    if base not in path:
        return base
    below = path[: path.index(base)]
    return below[-1] if below else base


def rig_joint_map(rig: bvh.Motion, layout: object, joint_map: JointMap | None) -> JointMap:
    """The rig's joint map (``joint_map`` or the name rules', in its reference pose); SolverError naming the
    missing legs when the rig's hips, knees and ankles cannot all be placed."""
    jm = build_model(rig.skeleton, layout, joint_map, reference=bvh.reference_rotations(rig)).joint_map
    missing = [k for k in LEGS if k not in jm.as_dict()]
    if missing:
        raise SolverError(
            f"cannot retarget onto the rig: no joint for {', '.join(missing)} (its legs are not mappable); give "
            "--map MAP.toml naming them, or --no-retarget"
        )
    return jm


def _stance(points: dict[str, np.ndarray], fps: float, planted: dict[str, np.ndarray] | None) -> np.ndarray:
    """``[frames, 2]`` whether the source's left and right feet stand."""
    out = []
    for side in ("left", "right"):
        ankle = points[f"{side}_ankle"]
        held = [np.asarray(v, dtype=bool) for k, v in (planted or {}).items() if k.startswith(f"{side}_")]
        if held:
            out.append(np.any(held, axis=0))
            continue
        speed = np.zeros(ankle.shape[0])
        if ankle.shape[0] > 1:
            v = np.linalg.norm(np.diff(ankle, axis=0), axis=-1) * fps
            speed = np.minimum(np.r_[v[:1], v], np.r_[v, v[-1:]])
        low = ankle[:, 1] - np.percentile(ankle[:, 1], 5)
        out.append((low < STANCE_HEIGHT_M) & (speed < STANCE_SPEED_M_S))
    return np.stack(out, axis=1)


def _foot_low(pos: np.ndarray, rot: np.ndarray, sk: bvh.Skeleton, ankle: int, scale: float) -> np.ndarray:
    """``[frames]`` the lowest y of the ankle joint, the joints below it and their End Sites (offsets times
    ``scale``, to the positions' units)."""
    below = _descendants(sk.parents, ankle)
    ys = [pos[:, below, 1]]
    sites = [s for s in sk.end_sites if s.parent in set(below.tolist())]
    if sites:
        pts = bvh.transform_points(pos, rot, [s.parent for s in sites], np.stack([s.offset for s in sites]) * scale)
        ys.append(pts[..., 1])
    return np.min(np.concatenate(ys, axis=1), axis=1)


def retarget(
    motion: bvh.Motion,
    source_map: JointMap,
    rig: bvh.Motion,
    rig_map: JointMap,
    *,
    planted: dict[str, np.ndarray] | None = None,
) -> Retargeted:
    """``motion`` (metres, Y up, floor at 0, on the skeleton ``source_map`` maps) transferred onto ``rig`` (a
    skeleton file as loaded; ``rig_map`` from `rig_joint_map`), as the module docstring says. ``planted``: per
    keypoint name, ``[frames]`` whether the fit held it planted (`solver.FitDiagnostics.planted`)."""
    src, rsk = motion.skeleton, rig.skeleton
    n = motion.num_frames
    pos_s, rot_s = motion.world_transforms()
    rest_pos_s, rest_rot_s = bvh.forward_kinematics(src.parents, np.broadcast_to(np.eye(3), (src.num_joints, 3, 3)),
                                                    src.offsets)  # fmt: skip
    ref_r = bvh.reference_rotations(rig)
    rest_pos_r, rest_rot_r = bvh.forward_kinematics(rsk.parents, ref_r, rsk.offsets)
    guess = bvh.guess_units(rig)
    metres = guess.metres_per_unit if np.isfinite(guess.metres_per_unit) else 1.0
    ps = _points(pos_s, rot_s, src, source_map)
    ps0 = _points(rest_pos_s, rest_rot_s, src, source_map)
    pr0 = _points(rest_pos_r * metres, rest_rot_r, rsk, rig_map, metres)
    align = _body_frame(ps0) @ _body_frame(pr0).T  # rig rest frame -> source rest frame
    # 2. rotations: joints carrying body points turn as the source's do
    sd, rd = source_map.as_dict(), rig_map.as_dict()
    twin = {rsk.index(rd[k].joint): src.index(sd[k].joint) for k in rd if k in sd}
    twin.setdefault(rsk.roots[0], src.roots[0])
    world = np.zeros((n, rsk.num_joints, 3, 3))
    for j in range(rsk.num_joints):
        p = rsk.parents[j]
        if j in twin:
            s = twin[j]
            world[:, j] = rot_s[:, s] @ rest_rot_s[s].T @ align @ rest_rot_r[j]
        else:  # its reference rotation relative to its parent (a root without a twin: the rest pose aligned)
            world[:, j] = align @ rest_rot_r[j] if p < 0 else world[:, p] @ rest_rot_r[p].T @ rest_rot_r[j]
    # 3. the direction-only solve, proximal to distal
    offsets_m = rsk.offsets * metres
    pairs = [(a, b) for a, b in PAIRS if a in ps and b in ps and a in pr0 and b in pr0]

    def pose(world_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local = world_rot.copy()
        for j, p in enumerate(rsk.parents):
            if p >= 0:
                local[:, j] = np.swapaxes(world_rot[:, p], -1, -2) @ world_rot[:, j]
        return bvh.forward_kinematics(rsk.parents, local, offsets_m)

    for a, b in pairs:
        top = _top_joint(rsk, rig_map, a, b)
        pos_r, rot_r = pose(world)
        pr = _points(pos_r, rot_r, rsk, rig_map, metres)
        swing = _swing(pr[b] - pr[a], ps[b] - ps[a])
        below = _descendants(rsk.parents, top)
        world[:, below] = swing[:, None] @ world[:, below]
    pos_r, rot_r = pose(world)
    pr = _points(pos_r, rot_r, rsk, rig_map, metres)
    errors = []
    for a, b in pairs:
        u, v = pr[b] - pr[a], ps[b] - ps[a]
        cos = np.sum(u * v, axis=-1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-12)
        errors.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))

    # 4. the root path, scaled by leg length, then feet on the floor
    def leg_length(p: dict[str, np.ndarray]) -> float:
        sides = [np.linalg.norm(p[f"{s}_hip"] - p[f"{s}_knee"]) + np.linalg.norm(p[f"{s}_knee"] - p[f"{s}_ankle"])
                 for s in ("left", "right")]  # fmt: skip
        return float(np.mean(sides))

    leg = {"source": leg_length(ps0), "rig": leg_length(pr0)}
    ratio = float(leg["rig"] / leg["source"])
    target_hip = ps["mid_hip"] * ratio
    shift = target_hip - pr["mid_hip"]  # pose() put the rig's root at its OFFSET
    stance = _stance(ps, motion.fps, planted)
    feet = [rsk.index(rd[f"{s}_ankle"].joint) for s in ("left", "right")]
    low = np.stack([_foot_low(pos_r + shift[:, None], rot_r, rsk, f, metres) for f in feet], axis=1)
    floor = np.where(stance, low, np.nan)
    if np.any(stance):
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # frames where no foot stands: NaN, interpolated below
            need = np.nanmean(floor, axis=1)
    else:
        need = np.full(n, np.percentile(low.min(axis=1), 10))
    known = np.isfinite(need)
    frames = np.arange(n)
    lift = np.interp(frames, frames[known], need[known]) if known.any() else np.zeros(n)
    shift[:, 1] -= lift
    root = rsk.roots[0]
    root_pos = (pos_r[:, root] + shift) / metres
    local = world.copy()
    for j, p in enumerate(rsk.parents):
        if p >= 0:
            local[:, j] = np.swapaxes(world[:, p], -1, -2) @ world[:, j]
    out = bvh.Motion.from_rotations(rsk, root_pos, local, motion.frame_time)
    heights = np.stack([_foot_low(pos_r + shift[:, None], rot_r, rsk, f, metres) for f in feet], axis=1)
    return Retargeted(
        motion=out,
        direction_error_deg=np.stack(errors, axis=1) if errors else np.zeros((n, 0)),
        pairs=tuple(f"{a}-{b}" for a, b in pairs),
        stance=stance,
        foot_height=heights,
        leg_ratio=ratio,
    )
