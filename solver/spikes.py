"""Spike repair: a limb (or the whole body) that jumps to another solution for a few frames and back.

Seen from the front, a leg as it plants or lifts projects almost alike with the foot half a metre toward the camera:
the per-frame solves and the flip pass can leave single frames in that other minimum, and the whole-sequence solve
does not bring them back (a local method, and its acceleration penalty is robust: logarithmic for large jumps, so
that sudden true moves stay sharp; on a clean track it weighs little besides). In the output such a frame is a
foot that teleports and returns (the round trip's frontal clean walk: five such frames, a foot slide of 161 mm per
frame where the truth's feet stand).

After the whole-sequence solves, each group of unknowns (the whole body, seen on the torso's keypoints; each
arm and leg: the joints of its root and middle keypoints, seen on its middle and tip keypoints) is checked for
short regions where its keypoints stray from their running median over ``width`` frames by more than a share of
the group's length (`spike_regions`; a limb in true motion follows its median closely). In each, every run of up
to ``width // 2`` frames through the farthest frame (`candidate_runs`) restarts the group's unknowns from the
linear interpolation between the frames around it and is solved again; the run whose new solution lowers the
whole-sequence objective most over the terms the region touches (the second solve's: adapted weights and held
feet) is kept, if any does (`repair_spikes`). Run before the second solve instead, it changed what that solve held
and smoothed, and the frontal walks drifted in depth (the round trip's frontal walk01 hard 107 -> 123 mm).

Conventions: as `solver.sequence` (unknowns ``x [frames, dim]``: root translation, root rotation increment, the
free joints' axis-angle rotations; world frame of the camera's extrinsics); lengths in skeleton units.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

import bvh

from .diagnostics import frame_runs
from .model import BodyModel, world_pose

# seconds of the running median (`spike_width`): at 30 fps 11 frames, runs of up to 5 frames are spikes (the
# round trip, clean / realistic / hard: 7 frames 26.5 / 38.7 / 50.8 mm, jitter 1.58 / 1.53 / 2.05; 11 frames
# 26.4 / 38.6 / 50.6, jitter 1.54 / 1.41 / 1.98; 15 frames 26.3 / 38.6 / 50.5, a clean case 2 mm worse)
SPIKE_WINDOW_S = 0.35
SPIKE_WIDTH = 11  # frames: `spike_width` at 30 fps, the library functions' default
SPIKE_SHARE = 0.25  # of its group's length, how far a keypoint must stray from its running median
MERGE_GAP = 3  # runs closer than this share acceleration rows: they are tried as one

TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
LIMB_CHAINS = (  # (root, middle, tip) keypoints of each limb
    ("left_shoulder", "left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow", "right_wrist"),
    ("left_hip", "left_knee", "left_ankle"),
    ("right_hip", "right_knee", "right_ankle"),
)


@dataclass(frozen=True)
class SpikeGroup:
    """Unknowns that jump together: ``columns`` of ``x`` restarted, ``watched`` keypoint indices (into the model's
    keypoints) whose running median finds the runs, ``length`` the group's size in the reference pose (skeleton
    units: a limb's two bones, the torso's height) that the threshold is a share of."""

    name: str
    columns: np.ndarray
    watched: np.ndarray
    length: float


@dataclass(frozen=True)
class Repair:
    """A run of frames ``[start, stop)`` of a group whose new solution was kept."""

    group: str
    start: int
    stop: int


def spike_groups(model: BodyModel) -> list[SpikeGroup]:
    """The whole body (every unknown, watched on the torso's keypoints) and each limb of `LIMB_CHAINS` that the
    model maps and moves (the unknowns of the joints its root and middle keypoints sit on, watched on its middle
    and tip keypoints)."""
    names = list(model.joint_map.as_dict())
    slot = {int(j): i for i, j in enumerate(model.free)}
    dim = 6 + 3 * model.num_free
    _, pos, rot = world_pose(model, np.zeros((1, dim)), np.eye(3)[None])
    rest = bvh.transform_points(pos, rot, model.kp_joint, model.kp_offset)[0]

    def at(*keys: str) -> np.ndarray:
        return np.mean([rest[names.index(k)] for k in keys], axis=0)

    groups = []
    if all(k in names for k in TORSO):
        height = float(np.linalg.norm(at(*TORSO[:2]) - at(*TORSO[2:])))
        groups.append(SpikeGroup("body", np.arange(dim), np.asarray([names.index(k) for k in TORSO]), height))
    for root, middle, tip in LIMB_CHAINS:
        if any(k not in names for k in (root, middle, tip)):
            continue
        joints = {int(model.kp_joint[names.index(k)]) for k in (root, middle)}
        columns = [6 + 3 * slot[j] + a for j in sorted(joints) if j in slot for a in range(3)]
        if columns:
            side, limb = root.split("_")[0], "arm" if "shoulder" in root else "leg"
            watched = np.asarray([names.index(middle), names.index(tip)])
            length = float(np.linalg.norm(at(middle) - at(root)) + np.linalg.norm(at(tip) - at(middle)))
            groups.append(SpikeGroup(f"{side}_{limb}", np.asarray(columns), watched, length))
    return groups


def spike_width(fps: float) -> int:
    """The running median's width in frames at ``fps``: `SPIKE_WINDOW_S`, odd, at least 3."""
    return max(3, 2 * round(SPIKE_WINDOW_S * fps / 2.0) + 1)


def spike_regions(points: np.ndarray, threshold: float, width: int = SPIKE_WIDTH) -> list[tuple[int, int, int]]:
    """Regions ``(start, stop, peak)`` of frames ``[start, stop)`` where some point of ``points [frames, k, 3]``
    lies farther than ``threshold`` from its running median over ``width`` frames, and the frame ``peak`` where one
    lies farthest; regions less than `MERGE_GAP` frames apart merged, longer than ``width`` or touching either end
    (no frame on both sides to restart from) left out. A spike's region can be longer than the spike: on a fast
    limb, a spike's frames shift the median of its neighbours by a frame's motion or two."""
    n = points.shape[0]
    if n < width:
        return []
    median = median_filter(points, size=(width, 1, 1), mode="nearest")
    deviation = np.max(np.linalg.norm(points - median, axis=-1), axis=1)
    runs: list[tuple[int, int]] = []
    for a, last in frame_runs(deviation > threshold):
        b = last + 1
        if runs and a - runs[-1][1] < MERGE_GAP:
            runs[-1] = (runs[-1][0], b)
        else:
            runs.append((a, b))
    return [(a, b, a + int(np.argmax(deviation[a:b]))) for a, b in runs if a > 0 and b < n and b - a <= width]


def candidate_runs(start: int, stop: int, peak: int, longest: int = SPIKE_WIDTH // 2) -> list[tuple[int, int]]:
    """The runs ``[a, b)`` inside the region ``[start, stop)`` that hold its ``peak`` and are at most ``longest``
    frames long (the spike the region holds, one of them)."""
    return [
        (a, a + length)
        for length in range(1, longest + 1)
        for a in range(max(start, peak - length + 1), min(peak, stop - length) + 1)
    ]


def repair_spikes(
    x: np.ndarray,
    groups: Sequence[SpikeGroup],
    positions: Callable[[np.ndarray], np.ndarray],
    solve: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    data_cost: Callable[[np.ndarray, np.ndarray], np.ndarray],
    temporal_cost: Callable[[np.ndarray, int, int], float],
    share: float = SPIKE_SHARE,
    width: int = SPIKE_WIDTH,
) -> tuple[np.ndarray, list[Repair]]:
    """The trajectory ``x [frames, dim]`` with its spikes put back (see the module's docstring).

    Args:
        groups: the groups tried (`spike_groups`), in order; each run's restart is built from ``x``.
        positions: ``positions(x [frames, dim]) -> [frames, keypoints, 3]``, the keypoints' world positions.
        solve: ``solve(x0 [k, dim], frames [k]) -> (x [k, dim], data cost [k])``: those frames solved from
            ``x0`` (one call for every run of every group).
        data_cost: ``data_cost(x [k, dim], frames [k]) -> [k]``: the frames' own terms of the objective.
        temporal_cost: ``temporal_cost(x, start, stop)``: the terms that couple frames ``[start, stop)`` with
            others (`solver.sequence.local_acceleration_cost`). A run's new solution is kept where the two
            together are lower over its region.
        share: how far a watched keypoint must stray from its running median, as a share of its group's length.

    Returns the repaired trajectory and the runs kept.
    """
    points = positions(x)
    regions: list[tuple[str, int, int, list[tuple[int, int]]]] = []
    starts, frames = [], []
    for group in groups:
        for start, stop, peak in spike_regions(points[:, group.watched], share * group.length, width):
            runs = candidate_runs(start, stop, peak, width // 2)
            for a, b in runs:
                t = (np.arange(a, b) - (a - 1))[:, None] / (b - a + 1)
                restart = x[a:b].copy()
                restart[:, group.columns] = (1.0 - t) * x[a - 1, group.columns] + t * x[b, group.columns]
                starts.append(restart)
                frames.append(np.arange(a, b))
            regions.append((group.name, start, stop, runs))
    if not regions:
        return x, []
    solved, solved_cost = solve(np.concatenate(starts), np.concatenate(frames))
    touched = np.unique(np.concatenate([np.arange(start, stop) for _, start, stop, _ in regions]))
    frame_cost = np.full(x.shape[0], np.nan)
    frame_cost[touched] = data_cost(x[touched], touched)
    out, kept, at = x.copy(), [], 0
    for name, start, stop, runs in regions:  # per region, the run that lowers the objective most, if any
        best, best_cost = None, float(np.sum(frame_cost[start:stop])) + temporal_cost(out, start, stop)
        for a, b in runs:
            trial, trial_cost = out.copy(), frame_cost.copy()
            trial[a:b], trial_cost[a:b] = solved[at : at + b - a], solved_cost[at : at + b - a]
            at += b - a
            if not (np.all(np.isfinite(trial[a:b])) and np.all(np.isfinite(trial_cost[a:b]))):
                continue
            c = float(np.sum(trial_cost[start:stop])) + temporal_cost(trial, start, stop)
            if c < best_cost:
                best, best_cost = (trial, trial_cost, a, b), c
        if best is not None:
            out, frame_cost = best[0], best[1]
            kept.append(Repair(name, best[2], best[3]))
    return out, kept
