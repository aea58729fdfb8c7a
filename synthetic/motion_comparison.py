"""A fitted motion compared with the truth (`compare_motions`, `MotionComparison`): which points (the same joint
names, an explicit joint map, or the keypoints both skeletons observe through `rules_joint_map`), the units guessed
and converted, then the point metrics of `synthetic.metrics` (its conventions apply)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import bvh
from capture import COCO17, HALPE26, CaptureError, JointMap, Layout, joint_map_by_rules

from .errors import SyntheticError
from .metrics import (
    acceleration_error,
    foot_sliding,
    jitter,
    mean_acceleration,
    mpjpe,
    mpjpe_per_joint,
    pa_mpjpe,
)
from .projection import keypoint_positions


# --- motions ----------------------------------------------------------------------------------------------------
def rules_joint_map(motion: bvh.Motion, layout: Layout) -> JointMap:
    """`capture.joint_map_by_rules` for ``motion``'s skeleton in its reference pose (`bvh.reference_rotations`:
    the rest pose unless that is degenerate): the map `solver.fit` derives by default from the same file."""
    sk = motion.skeleton
    pos, rot = bvh.forward_kinematics(sk.parents, bvh.reference_rotations(motion), sk.offsets)
    return joint_map_by_rules(sk.names, sk.parents, sk.offsets, pos, rot, layout)


@dataclass(frozen=True)
class MotionComparison:
    """A fitted motion compared with the truth.

    Attributes:
        mpjpe: mean per-joint position error, no alignment, in ``units``.
        pa_mpjpe: the same after per-frame Procrustes alignment (rotation, translation, scale), in ``units``.
        per_joint: point name -> mean error over frames, in ``units`` (joint names of the result, or keypoint
            names when the skeletons were compared through keypoints).
        accel_error: mean acceleration error, ``units`` per frame^2.
        result_accel, truth_accel: each motion's own mean acceleration, ``units`` per frame^2.
        foot_slide: how far the result's ankles move per frame where the truth's stand still (move less than
            `SLIDE_STILL_M` from one frame to the next: WHAM's and GVHMR's foot sliding, `foot_sliding`), mm per
            frame (NaN when the ankles are not among the compared points or the units are unknown);
            truth_foot_slide: the truth's own figure there.
        jitter, truth_jitter: each motion's mean jerk over the compared points, in 10 m/s^3 (WHAM's and GVHMR's
            jitter, `jitter`; NaN when the units are unknown).
        frames: number of frames compared.
        joints: the compared points, in order.
        units: ``"mm"`` when both files' units are known (guessed), else ``"file units"``.
        method: ``"names"`` (same joint names), ``"map"`` (explicit joint map) or ``"keypoints:<layout>"``.
        notes: what the comparison had to assume or change (unit conversion, frame counts), one line each.
    """

    mpjpe: float
    pa_mpjpe: float
    per_joint: dict[str, float]
    accel_error: float
    result_accel: float
    truth_accel: float
    frames: int
    joints: tuple[str, ...]
    units: str
    method: str
    notes: tuple[str, ...] = field(default=())
    foot_slide: float = float("nan")
    truth_foot_slide: float = float("nan")
    jitter: float = float("nan")
    truth_jitter: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN becomes None)."""

        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {
            "mpjpe": num(self.mpjpe),
            "pa_mpjpe": num(self.pa_mpjpe),
            "accel_error": num(self.accel_error),
            "result_accel": num(self.result_accel),
            "truth_accel": num(self.truth_accel),
            "foot_slide": num(self.foot_slide),
            "truth_foot_slide": num(self.truth_foot_slide),
            "jitter": num(self.jitter),
            "truth_jitter": num(self.truth_jitter),
            "per_joint": {k: num(v) for k, v in self.per_joint.items()},
            "frames": self.frames,
            "joints": list(self.joints),
            "units": self.units,
            "method": self.method,
            "notes": list(self.notes),
        }


def _points_by_names(
    result: bvh.Motion, truth: bvh.Motion, pairs: Sequence[tuple[str, str]]
) -> tuple[np.ndarray, np.ndarray]:
    rs, ts = result.skeleton, truth.skeleton
    ri = [rs.index(a) for a, _ in pairs]
    ti = [ts.index(b) for _, b in pairs]
    return result.world_positions()[:, ri], truth.world_positions()[:, ti]


def _points_by_rules(result: bvh.Motion, truth: bvh.Motion) -> tuple[np.ndarray, np.ndarray, list[str], str]:
    errors = []
    for layout in (HALPE26, COCO17):
        try:
            map_r, map_t = rules_joint_map(result, layout), rules_joint_map(truth, layout)
        except CaptureError as err:
            errors.append(str(err))
            continue
        common = [k for k in layout.keypoints if k in map_r.as_dict() and k in map_t.as_dict()]
        idx = [layout.index(k) for k in common]
        return keypoint_positions(result, map_r)[:, idx], keypoint_positions(truth, map_t)[:, idx], common, layout.name
    raise SyntheticError(
        f"the skeletons have different joint names and no joint map between them could be derived by name rules "
        f"({errors[-1]}); pass an explicit joint map (result joint -> truth joint)"
    )


def compare_motions(
    result: bvh.Motion,
    truth: bvh.Motion,
    *,
    joints: Sequence[str] | None = None,
    joint_map: Mapping[str, str] | None = None,
) -> MotionComparison:
    """Compare ``result`` with ``truth`` by world joint positions, frame by frame (frame index, not time).

    Which points: with ``joint_map`` (result joint name -> truth joint name), those pairs; else, when both
    skeletons have the same joint names, those joints (all, or the subset ``joints``); else the keypoints both
    skeletons observe through name-rule joint maps to Halpe-26 (or COCO-17), positions in 3D. ``joints`` names
    result joints, or keypoints (``left_knee``) in the keypoint case.

    Units: each file's unit is guessed (`bvh.guess_units`); when both are known, positions are converted to metres
    and errors reported in millimetres; otherwise in file units (with a note when only one is known or they look
    different). Different frame counts: the common prefix is compared, with a note.
    """
    notes: list[str] = []
    if result.num_frames != truth.num_frames:
        n = min(result.num_frames, truth.num_frames)
        notes.append(
            f"frame counts differ (result {result.num_frames}, truth {truth.num_frames}); compared the first {n}"
        )
        result, truth = result.slice(0, n), truth.slice(0, n)
    if result.num_frames == 0:
        raise SyntheticError("nothing to compare: a motion has no frames")
    if not np.isclose(result.frame_time, truth.frame_time, rtol=1e-6):
        notes.append(f"frame rates differ ({result.fps:.4g} vs {truth.fps:.4g} fps); compared frame by frame")

    rs, ts = result.skeleton, truth.skeleton
    if joint_map is not None:
        pairs = list(joint_map.items())
        for a, b in pairs:
            if a not in rs.names or b not in ts.names:
                side, name, names = ("result", a, rs.names) if a not in rs.names else ("truth", b, ts.names)
                raise SyntheticError(
                    f"joint map names {side} joint {name!r}, which is absent; joints: {', '.join(names)}"
                )
        p, t = _points_by_names(result, truth, pairs)
        names, method = [a for a, _ in pairs], "map"
    elif set(rs.names) == set(ts.names):
        names, method = list(rs.names), "names"
        p, t = _points_by_names(result, truth, [(n, n) for n in names])
    else:
        p, t, names, layout_name = _points_by_rules(result, truth)
        method = f"keypoints:{layout_name}"
    if joints is not None:
        unknown = [j for j in joints if j not in names]
        if unknown:
            raise SyntheticError(f"unknown joints {', '.join(unknown)}; comparable: {', '.join(names)}")
        idx = [names.index(j) for j in joints]
        p, t, names = p[:, idx], t[:, idx], list(joints)

    gr, gt = bvh.guess_units(result), bvh.guess_units(truth)
    known_r, known_t = gr.unit != "unknown", gt.unit != "unknown"
    if known_r and known_t:
        scale_r, scale_t, units = 1000.0 * gr.metres_per_unit, 1000.0 * gt.metres_per_unit, "mm"
        if gr.unit != gt.unit:
            notes.append(f"units differ (result {gr.unit}, truth {gt.unit}); both converted to metres")
    else:
        scale_r = scale_t = 1.0
        units = "file units"
        if known_r != known_t:
            which = "result" if known_t else "truth"
            notes.append(f"the {which} file's unit could not be guessed; errors are in file units, unconverted")
    p, t = p * scale_r, t * scale_t
    per = mpjpe_per_joint(p, t)
    slide = truth_slide = float("nan")
    feet = _ankle_points(result, names, method)
    if feet and units == "mm":
        slide = foot_sliding(p[:, feet], t[:, feet])
        truth_slide = foot_sliding(t[:, feet], t[:, feet])
    jit = truth_jit = float("nan")
    if units == "mm":
        jit, truth_jit = jitter(p / 1000.0, truth.fps), jitter(t / 1000.0, truth.fps)
    return MotionComparison(
        mpjpe=mpjpe(p, t),
        pa_mpjpe=pa_mpjpe(p, t),
        per_joint={n: float(v) for n, v in zip(names, per, strict=True)},
        accel_error=acceleration_error(p, t),
        result_accel=mean_acceleration(p),
        truth_accel=mean_acceleration(t),
        frames=int(p.shape[0]),
        joints=tuple(names),
        units=units,
        method=method,
        notes=tuple(notes),
        foot_slide=slide,
        truth_foot_slide=truth_slide,
        jitter=jit,
        truth_jitter=truth_jit,
    )


def _ankle_points(result: bvh.Motion, names: Sequence[str], method: str) -> list[int]:
    """Indices into the compared ``names`` of the two ankles: the keypoints themselves, or the result's joints that
    the name rules map the ankle keypoints to (empty when they are not both compared)."""
    if method.startswith("keypoints"):
        keys = ["left_ankle", "right_ankle"]
    else:
        try:
            mapping = rules_joint_map(result, COCO17).as_dict()
        except CaptureError:
            return []
        keys = [mapping[k].joint for k in ("left_ankle", "right_ankle") if k in mapping]
    idx = [list(names).index(k) for k in keys if k in names]
    return idx if len(idx) == 2 else []
