"""Limb depth-flip proposals: the other side of each limb's forward/backward ambiguity, tried frame by frame.

Seen by one camera, a limb bone pointing toward the camera and the same bone pointing away by the same angle project
almost alike (exactly alike under weak perspective): the bone's direction ``u`` and its mirror
``u' = u - 2 (u . v) v`` about the plane perpendicular to the viewing ray ``v`` through the bone's root. Local
solvers started on one side stay there. For each limb bone (upper arm, forearm, thigh, shank: the joint the
shoulder, elbow, hip or knee keypoint sits on) this builds the start with that bone turned onto its mirror direction
(the rest of the limb carried along), solves the frames where the bone points clearly out of the image plane from
it, and chooses per frame between it and the current solution by a two-state Viterbi pass over time: the per-frame
costs (reprojection, priors and limits: the limits are what tell the two apart) plus a cost for every switch, so
that a bone changes side only for a run of frames that pays for it, not frame by frame. The second bones count
as much as the first: an elbow or knee bent toward the camera instead of away is a flip of its own (on the round
trip, adding them took the means 31.4 / 49.5 / 71.7 -> 28.2 / 49.0 / 70.8 mm, clean / realistic / hard;
mirroring whole limbs as well, or a second round, gained nothing more).

Reach starts (`reach_starts`) are proposals of another kind, chosen over time the same way: where an ankle stands
still in the image (`solver.contacts`) but the solution has moved that foot far from where it stands in the rest of
its run (the densest place of the run's positions), the thigh and shank are turned by two-bone IK to put the ankle
back there, the knee tried at four places around the circle of knees that reach it. A leg that drifted into another
minimum as the knees bent (the frontal squat's left leg, its foot 600 mm toward the camera for 44 frames: the
solve started from the truth there costs a third of the drifted one) is brought back.

Conventions: as `solver.objective` (unknowns ``x [frames, dim]`` with a zero root increment, root rotations
``[frames, 3, 3]``, world frame of the camera's extrinsics).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import bvh
from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle

from .model import BodyModel, world_pose

LIMBS = (  # the limb bones tried, as (root, tip) keypoints
    ("left_shoulder", "left_elbow"),
    ("right_shoulder", "right_elbow"),
    ("left_hip", "left_knee"),
    ("right_hip", "right_knee"),
    ("left_elbow", "left_wrist"),
    ("right_elbow", "right_wrist"),
    ("left_knee", "left_ankle"),
    ("right_knee", "right_ankle"),
)
SWITCH = 3.0  # cost of switching a limb between its two sides from one frame to the next, in medians of the cost
MIN_DEPTH = 0.3  # frames whose bone is closer than this (|cos| to the viewing ray) to the image plane are not tried
# the coarse pass solves about every STRIDE-th tried frame of each limb bone (`apply_flips`, `coarse_samples`):
# with eight bones, 5 keeps a 100-frame clip's coarse pass to one batch of the solve (3 took two, 0.11 s instead of
# 0.06); the round trip gave the same figures at 3, 6 and 10 (its 105-frame cases fill one batch either way)
STRIDE = 5


@dataclass(frozen=True)
class FlipStart:
    """The flip start of one limb bone, named by its root keypoint (``limb``). ``x [frames, dim]``; ``depth
    [frames]``: |cos| of the angle between the bone and the viewing ray (0: the bone lies in the image plane and is
    its own mirror; 1: it points along the ray)."""

    limb: str
    x: np.ndarray
    depth: np.ndarray


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations taking unit vectors ``a [n, 3]`` onto ``b [n, 3]``, as matrices ``[n, 3, 3]``."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    unit = np.where(s > 1e-9, axis / np.maximum(s, 1e-12), 0.0)
    return axis_angle_to_matrix(unit * angle)


def limb_flip_starts(
    model: BodyModel, x: np.ndarray, r_root: np.ndarray, camera_position: np.ndarray
) -> list[FlipStart]:
    """One start per limb bone of `LIMBS` that the model maps and moves (same root rotations ``r_root``): that bone
    mirrored in depth about the viewing ray through its root joint, the rest of its limb carried along."""
    local, pos, rot = world_pose(model, x, r_root)
    kp = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    names = list(model.joint_map.as_dict())
    slot = {int(j): i for i, j in enumerate(model.free)}
    out = []
    for a, b in LIMBS:
        if a not in names or b not in names:
            continue
        j = int(model.kp_joint[names.index(a)])
        if j not in slot:
            continue
        pa, pb = kp[:, names.index(a)], kp[:, names.index(b)]
        u = pb - pa
        u /= np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
        v = pa - camera_position
        v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
        along = np.sum(u * v, axis=-1, keepdims=True)
        mirrored = u - 2.0 * along * v
        q = _rotation_between(u, mirrored)  # world rotation turning the bone onto its mirror
        parent_rot = rot[:, model.parents[j]]
        # R_world_joint' = Q R_world_joint  =>  R_local' = P^T Q P R_local; delta' = log(R_ref^T R_local')
        new_local = np.einsum("fji,fjk,fkl,flm->fim", parent_rot, q, parent_rot, local[:, j])
        delta = matrix_to_axis_angle(np.einsum("ji,fjk->fik", model.reference[j], new_local))
        xs = x.copy()
        xs[:, 6 + 3 * slot[j] : 9 + 3 * slot[j]] = delta
        out.append(FlipStart(a, xs, np.abs(along[:, 0])))
    return out


LEGS = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))
KNEE_TURNS = 4  # `reach_starts`: knee positions tried around the circle of knees that reach the target


def reach_starts(
    model: BodyModel, x: np.ndarray, r_root: np.ndarray, targets: np.ndarray, wanted: np.ndarray
) -> list[FlipStart]:
    """One start per leg the model maps and moves: the thigh and shank turned (two-bone IK) so that the ankle
    reaches ``targets [frames, 2, 3]`` (left, right; world), the knee on the circle of reachable knees nearest to
    where it was, the rest of the leg carried along. A leg's start is tried (``depth`` 1) in the frames of
    ``wanted [frames, 2]``, else not (0). For the feet that stand still in the image but whose leg drifted into
    another solution (the frontal squat's left leg: the knee right, the foot 600 mm toward the camera), the target
    being where the foot stands in the rest of its run."""
    _, pos, rot = world_pose(model, x, r_root)
    kp = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)
    names = list(model.joint_map.as_dict())
    slot = {int(j): i for i, j in enumerate(model.free)}
    out = []
    for side, (hip, knee, ankle) in enumerate(LEGS):
        if any(k not in names for k in (hip, knee, ankle)):
            continue
        jt, js = int(model.kp_joint[names.index(hip)]), int(model.kp_joint[names.index(knee)])
        if jt not in slot or js not in slot or jt == js:
            continue
        h, k, a = pos[:, jt], pos[:, js], kp[:, names.index(ankle)]
        target = np.where(wanted[:, side, None], targets[:, side], a)
        l1 = np.linalg.norm(k - h, axis=-1)
        l2 = np.linalg.norm(a - k, axis=-1)
        to_t = target - h
        d = np.clip(np.linalg.norm(to_t, axis=-1), np.abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
        u = to_t / np.maximum(np.linalg.norm(to_t, axis=-1, keepdims=True), 1e-12)
        along = (l1**2 - l2**2 + d**2) / (2 * d)
        radius = np.sqrt(np.maximum(l1**2 - along**2, 0.0))
        centre = h + along[:, None] * u
        # the circle of knees that reach the target: the point of it nearest the current knee
        off = (k - centre) - np.sum((k - centre) * u, axis=-1, keepdims=True) * u
        norm = np.linalg.norm(off, axis=-1, keepdims=True)
        fallback = np.cross(u, np.array([1.0, 0.0, 0.0]))
        off = np.where(
            norm > 1e-9, off / np.maximum(norm, 1e-12), fallback / np.linalg.norm(fallback, axis=-1, keepdims=True)
        )
        t_new = h + d[:, None] * u  # the reachable point toward the target
        parent = rot[:, model.parents[jt]]
        for turn in range(KNEE_TURNS):  # the knee at the point of the circle nearest the current knee, then on
            spun = axis_angle_to_matrix(u * (2.0 * np.pi * turn / KNEE_TURNS))
            k_new = centre + radius[:, None] * np.einsum("fij,fj->fi", spun, off)
            q1 = _rotation_between(_unit_rows(k - h), _unit_rows(k_new - h))
            a1 = h + np.einsum("fij,fj->fi", q1, a - h)
            q2 = _rotation_between(_unit_rows(a1 - k_new), _unit_rows(t_new - k_new))
            thigh_world = np.einsum("fij,fjk->fik", q1, rot[:, jt])
            shank_world = np.einsum("fij,fjk,fkl->fil", q2, q1, rot[:, js])
            thigh_local = np.einsum("fji,fjk->fik", parent, thigh_world)
            shank_local = np.einsum("fji,fjk->fik", thigh_world, shank_world)
            xs = x.copy()
            for j, new_local in ((jt, thigh_local), (js, shank_local)):
                delta = matrix_to_axis_angle(np.einsum("ji,fjk->fik", model.reference[j], new_local))
                xs[:, 6 + 3 * slot[j] : 9 + 3 * slot[j]] = delta
            xs[~wanted[:, side]] = x[~wanted[:, side]]
            out.append(FlipStart(f"{ankle}_reach{turn}", xs, wanted[:, side].astype(np.float64)))
    return out


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def choose_sides(cost_keep: np.ndarray, cost_flip: np.ndarray, switch: float) -> np.ndarray:
    """Viterbi over two states per frame (0: keep, 1: flip): the sequence minimising the summed per-frame costs
    ``[frames]`` plus ``switch`` per change of state; returns the flip mask ``[frames]``."""
    n = cost_keep.size
    costs = np.stack([cost_keep, cost_flip], axis=1)
    acc = costs[0].copy()
    back = np.zeros((n, 2), dtype=np.int64)
    for t in range(1, n):
        stay, change = acc, acc[::-1] + switch
        back[t] = np.where(stay <= change, [0, 1], [1, 0])
        acc = np.minimum(stay, change) + costs[t]
    state = np.zeros(n, dtype=np.int64)
    state[-1] = int(np.argmin(acc))
    for t in range(n - 1, 0, -1):
        state[t - 1] = back[t, state[t]]
    return state.astype(bool)


class _Proposals:
    """Solved flip proposals of one pass, per limb: ``x [frames, dim]``, ``r [frames, 3, 3]``, ``cost [frames]``
    (inf where unsolved or not finite) and ``solved [frames]``."""

    def __init__(self, starts: list[FlipStart], r_root: np.ndarray, solve: Any):
        n = r_root.shape[0]
        self.starts, self.r_root, self._solve = starts, r_root, solve
        self.x = [np.zeros_like(st.x) for st in starts]
        self.r = [np.zeros_like(r_root) for _ in starts]
        self.cost = [np.full(n, np.inf) for _ in starts]
        self.solved = [np.zeros(n, dtype=bool) for _ in starts]

    def solve(self, frames_per_limb: list[np.ndarray], x0: list[np.ndarray] | None = None) -> None:
        """Solve the given frames of every limb in one batch (nothing when there are none), from the limbs' flip
        starts or, with ``x0`` (per limb ``[frames, dim]``), from those; then a frame keeps the better of its new
        and its earlier solve."""
        frames = np.concatenate(frames_per_limb)
        if frames.size == 0:
            return
        if x0 is None:
            x0 = [st.x[f] for st, f in zip(self.starts, frames_per_limb, strict=True)]
        xs, rs, cs = self._solve(np.concatenate(x0), self.r_root[frames], frames)
        at = np.cumsum([0] + [f.size for f in frames_per_limb])
        for n, f in enumerate(frames_per_limb):
            part = slice(at[n], at[n + 1])
            cost = np.where(np.isfinite(cs[part]), cs[part], np.inf)
            better = cost < self.cost[n][f]  # unsolved frames cost inf: a first solve is always kept
            self.x[n][f[better]], self.r[n][f[better]] = xs[part][better], rs[part][better]
            self.cost[n][f[better]] = cost[better]
            self.solved[n][f] = True


def _near(tried: np.ndarray, flagged: np.ndarray, reach: int) -> np.ndarray:
    """The entries of ``tried`` (sorted frame indices) within ``reach`` places of an entry where ``flagged``."""
    near = np.zeros(tried.size, dtype=bool)
    for k in np.nonzero(flagged)[0]:
        near[max(k - reach, 0) : k + reach + 1] = True
    return tried[near]


def coarse_samples(counts: list[int], batch: int | None = None) -> list[np.ndarray]:
    """Which of each limb bone's tried frames the coarse pass solves: positions ``[k]`` into each bone's ``counts``
    tried frames, evenly spread. Every `STRIDE`-th by default; with ``batch`` (the solve's batch size: it pads the
    last batch anyway) about as many in all, rounded to whole batches (at least one, at most every tried frame) and
    shared among the bones in proportion to their counts."""
    if batch is None:
        return [np.arange(0, n, STRIDE) for n in counts]
    total = sum(counts)
    if total == 0:
        return [np.zeros(0, dtype=np.int64) for _ in counts]
    want = min(total, max(1, round(total / STRIDE / batch)) * batch)
    share = np.asarray(counts, dtype=np.float64) * want / total
    k = np.floor(share).astype(np.int64)
    k[np.argsort(k - share)[: want - int(k.sum())]] += 1  # largest remainders first
    return [np.round(np.linspace(0, n - 1, m)).astype(np.int64) for n, m in zip(counts, k, strict=True)]


def _flip_costs(props: _Proposals, n: int, tried: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Per-frame cost ``[frames]`` of bone ``n``'s flipped side for `choose_sides`: its solved proposals; untried
    frames cost what the current side does (both sides alike there); tried but unsolved ones are closed (inf)."""
    cost_flip = best.copy()
    cost_flip[tried] = np.inf
    done = np.nonzero(props.solved[n])[0]
    cost_flip[done] = props.cost[n][done]
    return cost_flip


def _resolve_poor_frames(props: _Proposals, tried: list[np.ndarray], best: np.ndarray, switch: float) -> None:
    """Solve again, in one batch for every bone, the frames inside a run of flipped frames (as `choose_sides` picks
    it) whose own proposal solved worse than the current side: from the pose of the nearest frame of the run that
    solved well (its joint rotations; the frame's own root), keeping the better of the two solves. A proposal
    started from a frame's own mirrored pose can fall into a poorer minimum than its neighbours'; left as it was,
    that frame stayed on the other side for one frame, a spike (the frontal squat jittered 16 times the truth's
    acceleration)."""
    starts, frames_per_bone = [], []
    for n, f in enumerate(tried):
        done = np.nonzero(props.solved[n])[0]
        side = choose_sides(best, _flip_costs(props, n, f, best), switch)[done] if done.size else done.astype(bool)
        poor = side & (props.cost[n][done] >= best[done])
        good = done[side & ~poor]
        frames = done[poor] if good.size else np.zeros(0, dtype=np.int64)
        x0 = props.x[n][frames].copy()  # the frame's own root as its proposal solved it
        if frames.size:
            nearest = good[np.argmin(np.abs(frames[:, None] - good[None]), axis=1)]
            x0[:, 6:] = props.x[n][nearest, 6:]
        starts.append(x0)
        frames_per_bone.append(frames)
    props.solve(frames_per_bone, starts)


def apply_flips(
    model: BodyModel,
    x: np.ndarray,
    r_root: np.ndarray,
    best: np.ndarray,
    camera_position: np.ndarray,
    solve: Any,
    rounds: int = 1,
    batch: int | None = None,
    extra: Any = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, replace ``x`` by a solved limb-flip proposal where that lowers the cost ``best [frames]``.

    ``solve(x0, anchors, frames) -> (x, R_world_root, cost)`` solves the given frames (``frames`` may repeat) from
    ``x0 [len(frames), dim]``. Only frames whose bone points out of the image plane by at least `MIN_DEPTH` are tried
    (in the others both sides are close to one solution: there the flipped side costs what the current one does; on
    the 10-case sweep this keeps the error and costs a third of trying every frame). Coarse to fine: every
    `STRIDE`-th tried frame of each limb bone is solved first (with ``batch``, about as many, filling whole batches of
    the solve: `coarse_samples`) and the sides chosen over those samples alone (each standing for the frames between
    it and the next); only around the samples where that chooses the flipped side are the other tried frames solved,
    and the sides are then chosen over every solved frame (a tried frame left unsolved keeps its side). A flip that
    pays for its two switches lasts several frames, so it shows in the samples; where no limb flips (most clips)
    this solves a `STRIDE`-th of the proposals. Every bone's proposals of a pass are built from the same solution
    and solved in one batch; the frames inside a chosen run whose own proposal solved poorly are solved again
    from a neighbour's (`_resolve_poor_frames`); the sides are then taken bone by bone, each run as the choice over
    time makes it (every frame of it, even one whose cost rose a little: a frame left out was a one-frame spike;
    on the round trip, jitter 1.92 / 2.55 / 3.19 -> 1.78 / 2.16 / 2.83 clean / realistic / hard). More rounds let
    two bones flip in one frame. Returns ``(x, r_root, flipped [frames] bool)``.
    """
    x, r_root, best = x.copy(), r_root.copy(), best.copy()
    n_frames = x.shape[0]
    flipped = np.zeros(n_frames, dtype=bool)
    switch = SWITCH * float(np.median(best))
    for _ in range(rounds):
        starts = limb_flip_starts(model, x, r_root, camera_position)
        if extra is not None:  # more starts from the same solution (`reach_starts`), chosen over time alike
            starts += extra(x, r_root)
        tried = [np.nonzero(start.depth >= MIN_DEPTH)[0] for start in starts]
        if not any(f.size for f in tried):
            break
        props = _Proposals(starts, r_root, solve)

        picks = coarse_samples([f.size for f in tried], batch)
        coarse = [f[p] for f, p in zip(tried, picks, strict=True)]
        props.solve(coarse)
        finer = []
        for n, f in enumerate(tried):
            c = coarse[n]
            if c.size == 0:
                finer.append(c)
                continue
            span = f.size / c.size  # tried frames per sample
            side = choose_sides(span * best[c], span * props.cost[n][c], switch)
            flagged = np.zeros(f.size, dtype=bool)
            flagged[picks[n]] = side
            candidates = _near(f, flagged, int(np.ceil(span)) - 1)
            finer.append(candidates[~props.solved[n][candidates]])
        props.solve(finer)
        _resolve_poor_frames(props, tried, best, switch)

        changed = False
        for n, f in enumerate(tried):
            done = np.nonzero(props.solved[n])[0]
            if done.size == 0:
                continue
            take = choose_sides(best, _flip_costs(props, n, f, best), switch)[done]
            if take.any():
                at = done[take]
                x[at], r_root[at], best[at] = props.x[n][at], props.r[n][at], props.cost[n][at]
                flipped[at] = True
                changed = True
        if not changed:
            break
    return x, r_root, flipped
