"""`BodyModel`: a BVH skeleton and a joint map prepared as flat arrays for the solver.

Conventions: lengths in the skeleton's units; rotations as axis-angle 3-vectors in radians, relative to the
reference pose (`bvh.reference_rotations`: the rest pose, all channels zero, unless the skeleton's rest pose is
degenerate): ``R_parent_joint = R_ref_joint @ Exp(delta_joint)``. Only joints whose rotation moves some observed
keypoint are unknowns ("free" joints); the others stay at rest. The root's rotation is stored separately (it is
tracked frame to frame as ``R_world_root``).

Knees and elbows are found through the joint map (the joints the ``*_knee`` and ``*_elbow`` keypoints sit on) and
modelled as hinges: the hinge axis, in the joint's local frame, is perpendicular to the distal bone and to the
direction the limb flexes (knees: shank backward; elbows: forearm forward), read off the reference pose; where the
reference has the limb bent by more than `BENT_REFERENCE_DEG` (a file's first frame), perpendicular to the plane
of that bend instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bvh
from capture import JointMap, Layout, joint_map_by_rules
from capture.errors import CaptureError

from .errors import SolverError

# The upper arm's direction must keep at least this angle from the body's straight-back direction (shoulder
# extension reaches about 50-60 degrees behind the hanging arm; an arm held straight backward is not a pose people
# hold): it tells an arm raised toward the camera from the same arm flipped behind the body.
REACH_BACK_DEG = 35.0
# a knee or elbow bent more than this in the reference pose gets its hinge axis from the bend itself
BENT_REFERENCE_DEG = 20.0
HIP_FLEX_LIGHT = 0.7  # share of the pose prior taken off the hips' flexion axis
_STIFF = ("spine", "chest", "neck", "ab", "back", "collar", "clavicle", "shoulder")
_LIMB_ROOT_KEYPOINTS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")


@dataclass(frozen=True, eq=False)
class BodyModel:
    """Arrays the objective needs.

    Attributes:
        skeleton: the target skeleton (possibly scaled).
        reference: local rotations of the reference pose ``[joints, 3, 3]`` (identity: the rest pose); every
            direction below (body axes, hinge axes, limits, the neutral pose) is read off this pose.
        parents: ``[joints]``; offsets: ``[joints, 3]`` (skeleton units).
        free: indices of the joints whose rotation is solved ``[free]`` (root excluded).
        root: index of the root joint.
        kp_index: layout index of each mapped keypoint ``[n]``; kp_joint: joint of each ``[n]``;
        kp_offset: offset in that joint's frame ``[n, 3]``.
        prior_scale: per free joint and axis multiplier of the pose prior ``[free, 3]`` (in the joint's frame).
        prior_mean: per free joint, the neutral rotation the prior pulls toward ``[free, 3]`` (axis-angle): arms
            lowered 65 degrees from a T-pose, knees bent 5 and elbows 15 degrees; zero elsewhere.
        hinge_slot: per free joint, index into the hinge arrays or -1 ``[free]``.
        hinge_axis: unit hinge axes in the local frame ``[hinges, 3]``.
        limit_free: free-joint index of each one-axis range limit ``[limits]``; limit_axis: the axis in that
            joint's local frame ``[limits, 3]``; limit_lo, limit_hi: the allowed range of ``delta . axis``, radians
            ``[limits]``. Knees and elbows: flexion 0 to `max_flexion`; hips (thighs): flexion -20 (extension) to
            125 degrees and abduction -25 (adduction) to 60 degrees.
        reach_kp: per arm, the mapped-keypoint indices (into ``kp_index``) of its shoulder and elbow ``[arms, 2]``;
            reach_parent: the joint whose frame stands for the torso there (the parent of the shoulder keypoint's
            joint) ``[arms]``; reach_forward: the body's forward direction in that joint's frame ``[arms, 3]``. The
            upper arm may not point backward beyond `REACH_BACK_DEG` from straight back.
        bone_scale: a typical bone length (skeleton units), used to make translations comparable to radians.
        torso_length: rest distance between hip centre and shoulder centre (skeleton units).
        rest_up, rest_left, rest_forward: the body's axes in the rest pose, skeleton coordinates ``[3]``.
        joint_map: the map used.
    """

    skeleton: bvh.Skeleton
    reference: np.ndarray
    parents: tuple[int, ...]
    offsets: np.ndarray
    free: np.ndarray
    root: int
    kp_index: np.ndarray
    kp_joint: np.ndarray
    kp_offset: np.ndarray
    prior_scale: np.ndarray
    prior_mean: np.ndarray
    hinge_slot: np.ndarray
    hinge_axis: np.ndarray
    limit_free: np.ndarray
    limit_axis: np.ndarray
    limit_lo: np.ndarray
    limit_hi: np.ndarray
    reach_kp: np.ndarray
    reach_parent: np.ndarray
    reach_forward: np.ndarray
    bone_scale: float
    torso_length: float
    rest_up: np.ndarray
    rest_left: np.ndarray
    rest_forward: np.ndarray
    joint_map: JointMap

    @property
    def num_free(self) -> int:
        return int(self.free.size)


def reference_pose(skeleton: bvh.Skeleton, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``[joints, 3]`` and rotations ``[joints, 3, 3]`` of the reference pose (local rotations
    ``reference [joints, 3, 3]``, identity when None: the rest pose), roots at their OFFSETs."""
    local = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)) if reference is None else reference
    return bvh.forward_kinematics(skeleton.parents, local, skeleton.offsets)


def local_rotations(model: BodyModel, delta: np.ndarray, r_root: np.ndarray) -> np.ndarray:
    """Every joint's local rotation ``[frames, joints, 3, 3]`` (numpy) from the free joints' axis-angles
    ``delta [frames, 3 * free]`` and the root's world rotation ``r_root [frames, 3, 3]``; joints that are not free
    keep their reference rotation."""
    from bvh.rotations import axis_angle_to_matrix

    n = delta.shape[0]
    local = np.broadcast_to(model.reference, (n, model.skeleton.num_joints, 3, 3)).copy()
    local[:, model.root] = r_root
    local[:, model.free] = model.reference[model.free] @ axis_angle_to_matrix(delta.reshape(n, -1, 3))
    return local


def world_pose(model: BodyModel, x: np.ndarray, r_root: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(local [frames, joints, 3, 3], positions [frames, joints, 3], rotations [frames, joints, 3, 3])`` of the
    unknowns ``x [frames, dim]`` (root increment ignored) with root rotations ``r_root [frames, 3, 3]``."""
    n = x.shape[0]
    local = local_rotations(model, x[:, 6:], r_root)
    offsets = np.broadcast_to(model.offsets, (n, model.skeleton.num_joints, 3)).copy()
    offsets[:, model.root] = x[:, :3]
    pos, rot = bvh.forward_kinematics(model.parents, local, offsets)
    return local, pos, rot


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def build_model(
    skeleton: bvh.Skeleton,
    layout: Layout,
    joint_map: JointMap | None = None,
    max_flexion_deg: float = 150.0,
    reference: np.ndarray | None = None,
) -> BodyModel:
    """Prepare ``skeleton`` for fitting keypoints of ``layout`` (joint map from name rules unless given), with
    ``reference [joints, 3, 3]`` (local rotations; None: the rest pose) as the pose directions are read from."""
    if len(skeleton.roots) != 1:
        raise SolverError(f"the target skeleton has {len(skeleton.roots)} roots; fitting needs exactly one")
    ref = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)).copy() if reference is None else reference.copy()
    ref[skeleton.roots[0]] = np.eye(3)
    pos, rot = reference_pose(skeleton, ref)
    try:
        jm = joint_map or joint_map_by_rules(skeleton.names, skeleton.parents, skeleton.offsets, pos, rot, layout)
        kp_index, kp_joint, kp_offset = jm.resolve(skeleton.names)
    except CaptureError as err:
        raise SolverError(str(err)) from None
    if kp_index.size < 6:
        raise SolverError(
            f"only {kp_index.size} keypoints of {layout.name} map to the skeleton; at least 6 are needed. "
            f"Skeleton joints: {', '.join(skeleton.names)}"
        )
    root = skeleton.roots[0]
    parents = skeleton.parents
    # A joint is free when its rotation moves an observed keypoint: a keypoint on a strict descendant, or on the
    # joint itself with a non-zero offset.
    moves = np.zeros(skeleton.num_joints, dtype=bool)
    for j, off in zip(kp_joint, kp_offset, strict=True):
        if np.linalg.norm(off) > 1e-9:
            moves[j] = True
        a = parents[j]
        while a >= 0:
            moves[a] = True
            a = parents[a]
    free = np.array([j for j in range(skeleton.num_joints) if moves[j] and j != root], dtype=np.int64)

    d = jm.as_dict()

    def kp_pos(name: str) -> np.ndarray | None:
        if name not in d:
            return None
        j = skeleton.index(d[name].joint)
        return pos[j] + rot[j] @ np.asarray(d[name].offset)

    ls, rs, lh, rh = (kp_pos(n) for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip"))
    if any(p is None for p in (ls, rs, lh, rh)):
        raise SolverError("the joint map needs shoulders and hips to orient the body")
    shoulder_c, hip_c = 0.5 * (ls + rs), 0.5 * (lh + rh)
    up = _unit(shoulder_c - hip_c)
    left = _unit((ls - rs) + (lh - rh))
    left = _unit(left - up * float(left @ up))
    forward = np.cross(left, up)

    hinge_axes: list[np.ndarray] = []
    hinge_slot = np.full(free.size, -1, dtype=np.int64)
    prior = np.ones((free.size, 3))
    children = skeleton.children
    hinge_joints: dict[int, np.ndarray] = {}
    flex0: dict[int, float] = {}
    for side in ("left", "right"):
        for key, bend in (("knee", -forward), ("elbow", forward)):
            name = f"{side}_{key}"
            if name not in d:
                continue
            j = skeleton.index(d[name].joint)
            distal = [c for c in children[j] if np.linalg.norm(skeleton.offsets[c]) > 1e-9]
            if not distal:
                continue
            bone = _unit(rot[j] @ skeleton.offsets[distal[0]])
            axis = np.cross(bone, bend)
            if np.linalg.norm(axis) < 1e-3:
                axis = left if key == "knee" else np.cross(bone, up)
            prox_kp, dist_kp = (
                (f"{side}_hip", f"{side}_ankle") if key == "knee" else (f"{side}_shoulder", f"{side}_wrist")
            )
            a, b, c = kp_pos(prox_kp), kp_pos(name), kp_pos(dist_kp)
            if a is not None and b is not None and c is not None:
                prox, dist = _unit(b - a), _unit(c - b)
                bent = np.cross(prox, dist)
                if np.arctan2(np.linalg.norm(bent), prox @ dist) > np.radians(BENT_REFERENCE_DEG):
                    # a reference pose with the limb clearly bent (a file's first frame): the bend's own plane is
                    # the hinge's (a knee or elbow bent that far bends anatomically), whatever the body's facing
                    # says (on the Rokoko dance, the facing's axis left 8-27 degrees of the knees' turns off it)
                    axis = bent - bone * float(bent @ bone)
                # the reference pose's own flexion (0 for a straight limb: rest poses), so that limits and the
                # neutral pose are anatomical angles whatever the reference
                flex0[j] = float(np.arctan2(_unit(axis) @ bent, prox @ dist))
            hinge_joints[j] = rot[j].T @ _unit(axis)
    # the joints that turn the upper arms and thighs (those the shoulder and hip keypoints sit on) are limbs, whatever
    # their names say: a 3ds Max-style CMU skeleton calls its upper arm joint "LeftShoulder" (its clavicle
    # "LeftCollar"), where CMU's own files and Mixamo's call the clavicle so
    limb_roots = {skeleton.index(d[k].joint) for k in _LIMB_ROOT_KEYPOINTS if k in d}
    for n, j in enumerate(free):
        name = skeleton.names[j].lower()
        if j in hinge_joints:
            hinge_slot[n] = len(hinge_axes)
            hinge_axes.append(hinge_joints[j])
            # flexion is what keypoints see best (the hinge term holds the rest): a light prior along the axis
            prior[n] = 1.0 - 0.8 * hinge_joints[j] ** 2
        elif any(s in name for s in _STIFF) and not name.endswith(("arm", "uparm")) and j not in limb_roots:
            prior[n] = 3.0
        # twist about the joint's own distal bone is not observed by keypoints: hold it
        distal = [c for c in children[j] if np.linalg.norm(skeleton.offsets[c]) > 1e-9]
        if distal and j not in hinge_joints:
            b = _unit(skeleton.offsets[distal[0]])
            # multiplier in the local frame: scale = 1 + k * (b b^T) applied as a diagonal approximation
            prior[n] = prior[n] * (1.0 + 2.0 * b * b)
    mean = np.zeros((free.size, 3))
    slot_of = {int(j): n for n, j in enumerate(free)}
    for n, j in enumerate(free):
        if hinge_slot[n] >= 0:
            is_knee = any(skeleton.index(d[f"{s}_knee"].joint) == j for s in ("left", "right") if f"{s}_knee" in d)
            mean[n] = (np.deg2rad(5.0 if is_knee else 15.0) - flex0.get(int(j), 0.0)) * hinge_axes[hinge_slot[n]]
    for side in ("left", "right"):
        if f"{side}_shoulder" not in d or f"{side}_elbow" not in d:
            continue
        j = skeleton.index(d[f"{side}_shoulder"].joint)
        elbow = kp_pos(f"{side}_elbow")
        if j not in slot_of or elbow is None:
            continue
        bone = _unit(elbow - pos[j])
        drop = np.degrees(np.arcsin(np.clip(-bone @ up, -1, 1)))
        if drop < 45.0:  # a T-pose-like rest: the neutral arm hangs lowered
            lateral = _unit(bone - up * float(bone @ up))
            target = _unit(lateral * np.cos(np.radians(65.0)) - up * np.sin(np.radians(65.0)))
            axis = np.cross(bone, target)
            angle = np.arctan2(np.linalg.norm(axis), float(bone @ target))
            mean[slot_of[j]] = rot[j].T @ (_unit(axis) * angle)
    limits: list[tuple[int, np.ndarray, float, float]] = []
    for n, j in enumerate(free):
        if hinge_slot[n] >= 0:
            f0 = flex0.get(int(j), 0.0)
            limits.append((n, hinge_axes[hinge_slot[n]], -f0, np.deg2rad(max_flexion_deg) - f0))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        if f"{side}_hip" not in d:
            continue
        j = skeleton.index(d[f"{side}_hip"].joint)
        if j not in slot_of:
            continue
        n = slot_of[j]
        # a rotation about +left moves the thigh backward: flexion = -(delta . left); about +forward moves the
        # left thigh outward (abduction) and the right one inward. Angles of the reference's thigh from straight
        # down are subtracted, so the ranges are anatomical.
        hip, knee = kp_pos(f"{side}_hip"), kp_pos(f"{side}_knee")
        f0 = a0 = 0.0
        if hip is not None and knee is not None:
            thigh = _unit(knee - hip)
            f0 = float(np.arctan2(thigh @ forward, -thigh @ up))
            a0 = float(np.arctan2(sign * (thigh @ left), -thigh @ up))
        flex_axis = rot[j].T @ (-left)
        # hips flex a lot (sitting, squatting, climbing): like knees, a light prior along flexion, held by limits
        prior[n] = prior[n] * (1.0 - HIP_FLEX_LIGHT * flex_axis**2)
        limits.append((n, flex_axis, np.deg2rad(-20.0) - f0, np.deg2rad(125.0) - f0))
        limits.append((n, rot[j].T @ (sign * forward), np.deg2rad(-25.0) - a0, np.deg2rad(60.0) - a0))
    reach_kp, reach_parent, reach_forward = [], [], []
    mapped = [layout.keypoints[i] for i in kp_index]
    for side in ("left", "right"):
        sh, el = f"{side}_shoulder", f"{side}_elbow"
        if sh not in mapped or el not in mapped:
            continue
        parent = parents[skeleton.index(d[sh].joint)]
        if parent < 0:
            continue
        reach_kp.append((mapped.index(sh), mapped.index(el)))
        reach_parent.append(parent)
        reach_forward.append(rot[parent].T @ forward)
    bones = np.linalg.norm(skeleton.offsets, axis=1)
    bone_scale = float(np.median(bones[bones > 1e-9]))
    return BodyModel(
        skeleton=skeleton,
        reference=ref,
        parents=tuple(parents),
        offsets=np.asarray(skeleton.offsets, dtype=np.float64),
        free=free,
        root=root,
        kp_index=kp_index,
        kp_joint=kp_joint,
        kp_offset=kp_offset,
        prior_scale=prior,
        prior_mean=mean,
        hinge_slot=hinge_slot,
        hinge_axis=np.array(hinge_axes, dtype=np.float64).reshape(-1, 3),
        limit_free=np.array([x[0] for x in limits], dtype=np.int64),
        limit_axis=np.array([x[1] for x in limits], dtype=np.float64).reshape(-1, 3),
        limit_lo=np.array([x[2] for x in limits], dtype=np.float64),
        limit_hi=np.array([x[3] for x in limits], dtype=np.float64),
        reach_kp=np.array(reach_kp, dtype=np.int64).reshape(-1, 2),
        reach_parent=np.array(reach_parent, dtype=np.int64),
        reach_forward=np.array(reach_forward, dtype=np.float64).reshape(-1, 3),
        bone_scale=bone_scale,
        torso_length=float(np.linalg.norm(shoulder_c - hip_c)),
        rest_up=up,
        rest_left=left,
        rest_forward=forward,
        joint_map=jm,
    )
