"""The real clip against its 3D reference: monocap's fit of ``pose2sim_single_cam03.mp4`` scored on truth from three
other calibrated cameras (``../shared/data/video/pose2sim_single_cam03_ref3d.npz``, see SOURCES.md there).

The clip's keypoints are detected once with YOLO11n-pose (``../shared/models``; kept in ``--work``), then fitted as
`monocap video` fits them by default (the subject's proportions measured, `monocap.body.fit_body`, on the built-in
hierarchy; the camera estimated, as a user's run does, and again with the clip's calibrated camera given), and on
the built-in skeleton's own lengths (``--no-fit-proportions``) with the learned prior and without it
(``learned_prior_weight=0``). Scored on the
12 limb keypoints (shoulders to ankles) the fit's skeleton carries, against the reference's:

- PA-MPJPE (mm): a similarity per frame (the pose alone); the reference's own accuracy is a few centimetres (its
  SOURCES.md: differences under about 30 mm are not resolvable with it). MediaPipe BlazePose scores 109.5 mm.
- clip MPJPE (mm): after ONE similarity for the whole clip, which also scores the root's path and depth drift.
- torso lean error (degrees): the mean absolute difference between the fit's torso lean (mid-hip to mid-shoulder
  against its world's up) and the reference's (against the lab's up, +Z).
- floor (mm): on the frames where a reference ankle stands (moves less than 1 cm to the next frame), the fit's
  lowest foot point above the floor: with the calibrated camera the fit is in the lab's world (floor z = 0); with
  the estimated camera after the clip's similarity into the lab's world.
- jitter (10 m/s^3, WHAM's and GVHMR's definition) of the fit and of the reference.
- the learned prior's lift alone (its own 3D keypoints, no skeleton, through the calibrated intrinsics): PA-MPJPE
  only, what the fits start from.

No setting of the solver or the prior was chosen by these figures (the clip and its reference are held out).

Run: ``python benchmarks/accuracy/real_clip.py [--work DIR] [--set FIELD=VALUE] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from _common import REAL_REFERENCE as REFERENCE
from _common import REAL_VIDEO as VIDEO
from _common import YOLO_MODEL as MODEL
from _common import configure_solver, fit_config, fmt, jsonable, parse_with_set, real_clip_track, table

LIMBS = tuple(f"{s}_{p}" for p in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle") for s in ("left", "right"))
STILL_M = 0.01  # a reference ankle moving less than this to the next frame stands


def _lean(torso: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Angle (degrees) of torso vectors ``[F, 3]`` from ``up``."""
    u = torso / np.linalg.norm(torso, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(u @ up, -1.0, 1.0)))


def score(res: Any, ref: dict[str, Any], known_camera: bool) -> dict[str, float]:
    """The fit ``res`` (`solver.FitResult`) against the reference (see the module docstring)."""
    import bvh
    import synthetic

    names = list(ref["keypoints"])
    idx = [names.index(k) for k in LIMBS]
    truth = ref["points_world"][:, idx]  # [F, 12, 3] metres, lab world (+Z up)
    jm = res.joint_map
    pts = synthetic.keypoint_positions(res.motion, jm)
    layout = jm.layout.keypoints
    pred = pts[:, [layout.index(k) for k in LIMBS]]
    metres = bvh.guess_units(res.motion).metres_per_unit
    pred_m = pred * metres
    out = {
        "pa_mpjpe_mm": 1000.0 * synthetic.pa_mpjpe(pred_m, truth),
        "clip_mpjpe_mm": 1000.0 * synthetic.clip_aligned_mpjpe(pred_m, truth),
        "jitter": synthetic.jitter(pred_m, res.motion.fps),
        "reference_jitter": synthetic.jitter(truth, res.motion.fps),
    }

    def torso(p: np.ndarray) -> np.ndarray:
        sh = 0.5 * (p[:, LIMBS.index("left_shoulder")] + p[:, LIMBS.index("right_shoulder")])
        hp = 0.5 * (p[:, LIMBS.index("left_hip")] + p[:, LIMBS.index("right_hip")])
        return sh - hp

    up_fit = np.array([0.0, 0.0, 1.0]) if known_camera else np.array([0.0, 1.0, 0.0])
    ref_torso = torso(truth)
    ok = np.all(np.isfinite(ref_torso), axis=1)
    out["lean_error_deg"] = float(
        np.mean(np.abs(_lean(torso(pred_m)[ok], up_fit) - _lean(ref_torso[ok], np.r_[0, 0, 1])))
    )
    out["lean_fit_deg"] = float(np.mean(_lean(torso(pred_m)[ok], up_fit)))
    out["lean_reference_deg"] = float(np.mean(_lean(ref_torso[ok], np.r_[0, 0, 1])))
    feet = foot_points(res) * metres
    if not known_camera:  # into the lab's world by the clip's similarity (fitted on the limb keypoints)
        feet = _apply_similarity(pred_m, truth, feet)
    stance = stance_frames(ref)
    lowest = np.min(feet[..., 2], axis=1)
    out["floor_mm"] = float(1000.0 * np.mean(lowest[stance])) if stance.any() else float("nan")
    out["floor_abs_mm"] = float(1000.0 * np.mean(np.abs(lowest[stance]))) if stance.any() else float("nan")
    return out


def foot_points(res: Any) -> np.ndarray:
    """``[frames, points, 3]`` (skeleton units, the fit's world) of the fit ``res``: every joint and End Site from
    the knees down, whose lowest is the foot's lowest point."""
    sk = res.motion.skeleton
    points = np.concatenate([res.motion.world_positions(), res.motion.end_site_positions()], axis=1)
    knee_joints = {sk.index(res.joint_map.as_dict()[k].joint) for k in ("left_knee", "right_knee")}
    below = [j for j in range(sk.num_joints) if any(_descends(sk.parents, j, k) for k in knee_joints)]
    below += [sk.num_joints + i for i, e in enumerate(sk.end_sites) if any(
        e.parent == k or _descends(sk.parents, e.parent, k) for k in knee_joints)]  # fmt: skip
    return points[:, below]


def stance_frames(ref: dict[str, Any]) -> np.ndarray:
    """``[frames]`` True where a reference ankle stands: moves less than `STILL_M` to the next frame."""
    names = list(ref["keypoints"])
    ankles = ref["points_world"][:, [names.index("left_ankle"), names.index("right_ankle")]]
    step = np.linalg.norm(np.diff(ankles, axis=0), axis=-1)
    return np.r_[np.any(step < STILL_M, axis=1), False]


def _descends(parents: tuple[int, ...], joint: int, ancestor: int) -> bool:
    j = joint
    while j >= 0:
        if j == ancestor:
            return True
        j = parents[j]
    return False


def _apply_similarity(pred: np.ndarray, truth: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points [F, M, 3]`` moved by the one similarity that takes ``pred [F, N, 3]`` onto ``truth``."""
    p, t = pred.reshape(-1, 3), truth.reshape(-1, 3)
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(t), axis=1)
    mp, mt = p[ok].mean(0), t[ok].mean(0)
    dp, dt = p[ok] - mp, t[ok] - mt
    u, s, vt = np.linalg.svd(dt.T @ dp / ok.sum())
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rot = u @ d @ vt
    scale = float(np.sum(s * np.diag(d)) / (np.sum(dp**2) / ok.sum()))
    return scale * (points - mp) @ rot.T + mt


def lifter_alone(track: Any, ref: dict[str, Any]) -> float:
    """PA-MPJPE (mm) of the learned prior's own 3D (`solver.prior.lift`, through the calibrated camera's
    intrinsics) on the 12 limb keypoints: what the fit starts from before the skeleton and the image are fitted."""
    import synthetic
    from capture import COCO17
    from solver.prior import lift

    k = ref["K"]
    valid = np.nan_to_num(track.score) >= 0.3
    out = lift(np.nan_to_num(track.xy), valid, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    names = list(ref["keypoints"])
    truth = ref["points_world"][:, [names.index(n) for n in LIMBS]]
    pred = out.points[:, [list(COCO17.keypoints).index(n) for n in LIMBS]]
    return 1000.0 * synthetic.pa_mpjpe(pred, truth)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/monocap-real-clip"), help="Keeps the detection.")
    parser.add_argument("--json", type=Path, default=None)
    args, run = parse_with_set(parser, argv, __file__)
    for p in (VIDEO, REFERENCE, MODEL):
        if not p.exists():
            raise SystemExit(f"{p} is absent (the shared material lives in ../shared beside the project)")
    import bvh
    import solver
    from capture import Camera

    configure_solver()
    z = np.load(REFERENCE)
    ref = {k: z[k] for k in z.files}
    track = real_clip_track(args.work)
    k = ref["K"]
    calibrated = Camera(int(ref["width"]), int(ref["height"]), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]),
                        float(k[1, 2]), R_cam_world=ref["R_cam_world"], t_cam_world=ref["t_cam_world"])  # fmt: skip
    skeleton = bvh.default_motion()  # as `monocap video` passes the built-in skeleton (with its reference pose)
    base = fit_config()
    rows, results = [], {}
    for variant in ("proportions measured", "prior", "no prior"):
        config = replace(base, learned_prior_weight=0.0) if variant == "no prior" else base
        for known in (False, True):
            t0 = time.perf_counter()
            camera = calibrated if known else None
            if variant == "proportions measured":  # the default of `monocap video` without --skeleton
                from monocap.body import fit_body
                from monocap.fit_setup import FitSetup

                res = fit_body(track, FitSetup(), skeleton, None, camera, config, None)
            else:
                res = solver.fit(track, skeleton, camera, config=config)
            s = score(res, ref, known)
            s["fit_s"] = time.perf_counter() - t0
            s["focal_px"] = res.diagnostics.focal_px
            key = f"{variant}, {'camera given' if known else 'camera estimated'}"
            results[key] = s
            rows.append([key, s["pa_mpjpe_mm"], s["clip_mpjpe_mm"], s["lean_error_deg"], s["floor_mm"],
                         s["jitter"], s["focal_px"], s["fit_s"]])  # fmt: skip
    lifted = lifter_alone(track, ref)
    results["lifter alone, camera given"] = {"pa_mpjpe_mm": lifted}
    rows.append(["the learned prior's lift alone (no skeleton), camera given", lifted, "", "", "", "", "", ""])
    print(f"real clip (pose2sim cam03, 100 frames, YOLO11n-pose) against its 3D reference; "
          f"{time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.2f}")  # fmt: skip
    heads = ["fit", "PA-MPJPE mm", "clip MPJPE mm", "lean err deg", "floor mm", "jitter", "focal px", "fit s"]
    print(table(heads, rows, markdown=False))
    print(
        f"reference jitter {fmt(results[next(iter(results))]['reference_jitter'])}; MediaPipe BlazePose PA-MPJPE 109.5"
    )
    if args.json:
        args.json.write_text(json.dumps(jsonable(results), indent=2))
    if args.publish and not args.set:
        note = (
            "The real clip (pose2sim cam03, 100 frames, YOLO11n-pose) against its 3D reference; reference jitter "
            f"{fmt(results[next(iter(results))]['reference_jitter'])}; MediaPipe BlazePose scores 109.5 mm PA-MPJPE."
        )
        run.publish("real_clip", "docs/accuracy.md", table(heads, rows, markdown=True), results, note)


if __name__ == "__main__":
    main()
