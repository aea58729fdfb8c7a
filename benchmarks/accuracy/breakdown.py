"""Where the solver's 3D error comes from: joints, frames, depth flips versus noise, initialisation versus optimum.

For each round-trip case (a motion, a camera azimuth, a noise setting; camera known, fit on the truth's own
skeleton) this fits the capture with `solver.fit` and breaks the error down:

- MPJPE (mm, no alignment) on the observed joints, and per body part (torso, head, arms, legs), and along the
  camera's viewing axis (depth) versus across it;
- depth flips: for each limb bone (upper arm, forearm, thigh, shank), the share of frames in which the bone points
  toward the camera in the fit and away from it in the truth (or the reverse), counted where the truth's bone is
  clearly out of the image plane (its depth component above a quarter of its length); and the MPJPE of the frames
  with no flipped bone beside those with one;
- initialisation versus optimum: the same per-frame objective (`solver.objective`, same weights, no temporal
  terms) is solved from the truth in every frame. Its MPJPE is what the objective itself allows (noise and prior
  bias); its cost beside the fit's cost says whether the fit's wrong frames are a failed search (the fit's cost is
  higher: a better optimum exists near the truth) or an objective that cannot tell (the fit's cost is as low or
  lower: the data do not decide the depth).

Run: ``python benchmarks/accuracy/breakdown.py [--quick] [--cases walk:0:clean,squat:45:realistic] [--markdown]
[--set FIELD=VALUE]`` (``--set``: a `solver.FitConfig` field for every fit; repeatable).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from _common import ALL_SETTINGS, add_set_option, fit_config, fmt, mm_per_unit, named_motion, set_config, setting, table

import bvh
import synthetic

DEFAULT_CASES = (
    "walk:0:clean",
    "walk:45:clean",
    "walk:0:realistic",
    "walk:45:realistic",
    "golf_swing:0:clean",
    "golf_swing:90:clean",
    "squat:0:clean",
    "squat:45:realistic",
    "arm_raises:0:realistic",
    "jumping_jacks:90:realistic",
    "cmu_cgspeed/01_01.bvh:0:clean",
    "xia_style/neutral_01_000.bvh:45:clean",
    "rokoko/jesse_dance.bvh:45:clean",
)
QUICK_CASES = ("walk:0:clean", "squat:0:clean", "walk:45:realistic")
BONES = (  # (name, proximal keypoint, distal keypoint)
    ("l_upper_arm", "left_shoulder", "left_elbow"),
    ("l_forearm", "left_elbow", "left_wrist"),
    ("r_upper_arm", "right_shoulder", "right_elbow"),
    ("r_forearm", "right_elbow", "right_wrist"),
    ("l_thigh", "left_hip", "left_knee"),
    ("l_shank", "left_knee", "left_ankle"),
    ("r_thigh", "right_hip", "right_knee"),
    ("r_shank", "right_knee", "right_ankle"),
)
PARTS = {
    "torso": ("left_shoulder", "right_shoulder", "left_hip", "right_hip"),
    "head": ("nose", "left_eye", "right_eye", "left_ear", "right_ear"),
    "arms": ("left_elbow", "right_elbow", "left_wrist", "right_wrist"),
    "legs": ("left_knee", "right_knee", "left_ankle", "right_ankle"),
}
CLEAR_DEPTH = 0.25  # a bone counts for flips where |its depth component| > this share of its length
SEARCH_MARGIN = 1.05  # the fit's cost above this multiple of the truth-started optimum's: a failed search


def parameters_from_motion(model: Any, motion: bvh.Motion) -> tuple[np.ndarray, np.ndarray]:
    """The solver's unknowns of every frame of ``motion`` (on the model's skeleton): ``x [frames, dim]`` with a
    zero root increment, and the root rotations ``[frames, 3, 3]`` as anchors."""
    from bvh.rotations import matrix_to_axis_angle

    local = motion.local_rotations()
    trans = motion.local_translations()
    x = np.zeros((motion.num_frames, 6 + 3 * model.num_free))
    x[:, :3] = trans[:, model.root]
    rel = np.einsum("jki,fjkl->fjil", model.reference[model.free], local[:, model.free])  # R_ref^T R
    x[:, 6:] = matrix_to_axis_angle(rel).reshape(motion.num_frames, -1)
    return x, local[:, model.root]


def breakdown(name: str, azimuth: float, setting_name: str, seconds: float) -> dict[str, Any]:
    """Fit one case and break its error down (see the module docstring); a dict of figures."""
    import solver
    from solver.batches import frame_costs, independent_frames, observed
    from solver.fit import solves_for
    from solver.model import local_rotations
    from solver.objective import camera_arrays
    from solver.observations import prepare
    from solver.prior_term import prior_directions, slow_error_px, slow_gain
    from solver.target import target

    motion = named_motion(name, seconds)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", synthetic.SyntheticWarning)
        cap = synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=azimuth),
            noise=setting(setting_name).noise,
            name=name,
        )
    config = fit_config()
    res = solver.fit(cap.noisy, cap.motion, cap.camera, None, config)
    scale = mm_per_unit(cap.motion)
    names = list(cap.layout.keypoints)
    truth = cap.points_world * scale
    pred = synthetic.keypoint_positions(res.motion, cap.joint_map) * scale
    out: dict[str, Any] = {"case": f"{name} az{azimuth:g} {setting_name}", "mpjpe": synthetic.mpjpe(pred, truth)}
    per_kp = synthetic.mpjpe_per_joint(pred, truth)
    for part, kps in PARTS.items():
        out[part] = float(np.nanmean([per_kp[names.index(k)] for k in kps]))
    r_cam = np.asarray(cap.camera.R_cam_world)
    diff = (pred - truth) @ r_cam.T
    out["depth"] = float(np.nanmean(np.abs(diff[..., 2])))
    out["lateral"] = float(np.nanmean(np.linalg.norm(diff[..., :2], axis=-1)))

    # depth flips per limb bone, in camera axes
    flipped = np.zeros((cap.noisy.num_frames, len(BONES)), dtype=bool)
    for b, (_, a, c) in enumerate(BONES):
        ia, ic = names.index(a), names.index(c)
        bt = (truth[:, ic] - truth[:, ia]) @ r_cam.T
        bp = (pred[:, ic] - pred[:, ia]) @ r_cam.T
        length = np.linalg.norm(bt, axis=-1)
        clear = np.abs(bt[:, 2]) > CLEAR_DEPTH * length
        flipped[:, b] = clear & (np.sign(bt[:, 2]) != np.sign(bp[:, 2]))
        out[f"flip_{BONES[b][0]}"] = float(np.mean(flipped[:, b]))
    any_flip = flipped.any(axis=1)
    per_frame = synthetic.mpjpe_per_frame(pred, truth)
    out["flip_frames"] = float(np.mean(any_flip))
    out["mpjpe_no_flip"] = float(np.nanmean(per_frame[~any_flip])) if (~any_flip).any() else float("nan")
    out["mpjpe_flip"] = float(np.nanmean(per_frame[any_flip])) if any_flip.any() else float("nan")

    # initialisation versus optimum: the per-frame objective (the fit's observations, the learned prior's
    # directions included) solved from the truth
    sk, model = target(cap.motion, cap.layout, None, config)
    obj, solves = solves_for(model, config, cap.layout.name)
    prep = prepare(cap.noisy, model, config)
    gain = slow_gain(prep.noise_px, slow_error_px(prep.fit_xy, prep.cleaned.weight, config))
    dirs, dir_w = prior_directions(obj, cap.noisy, prep.fit_xy, prep.cleaned.weight, cap.camera, config, gain)
    obs = observed(prep.xy, prep.w_track, obj.num_bones, dirs, np.where(prep.usable[:, None], dir_w, 0.0))
    cam = camera_arrays(cap.camera)
    x_true, r_true = parameters_from_motion(model, cap.motion)
    x_fit, r_fit = parameters_from_motion(model, res.motion)
    x_opt, r_opt, _, _ = independent_frames(solves, x_true, r_true, obs, cam)
    c_true, c_fit, c_opt = (
        frame_costs(solves, x, r, obs, cam) for x, r in ((x_true, r_true), (x_fit, r_fit), (x_opt, r_opt))
    )
    local = local_rotations(model, x_opt[:, 6:], r_opt)
    opt_motion = bvh.Motion.from_rotations(sk, x_opt[:, :3], local, cap.motion.frame_time)
    pred_opt = synthetic.keypoint_positions(opt_motion, cap.joint_map) * scale
    out["mpjpe_truth_start"] = synthetic.mpjpe(pred_opt, truth)
    out["cost_truth"] = float(np.median(c_true))
    out["cost_opt"] = float(np.median(c_opt))
    out["cost_fit"] = float(np.median(c_fit))
    search = c_fit > SEARCH_MARGIN * c_opt + 1.0
    out["search_fail_frames"] = float(np.mean(search))
    out["mpjpe_search_fail"] = float(np.nanmean(per_frame[search])) if search.any() else float("nan")
    out["mpjpe_other"] = float(np.nanmean(per_frame[~search])) if (~search).any() else float("nan")
    worst = np.argsort(-np.nan_to_num(per_frame))[:3]
    out["worst_frames"] = ", ".join(f"{int(i)} ({per_frame[i]:.0f})" for i in sorted(worst))
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="three cases, 2 s each")
    ap.add_argument("--cases", help="comma list of MOTION:AZIMUTH:SETTING")
    ap.add_argument("--seconds", type=float, default=3.5)
    ap.add_argument("--markdown", action="store_true")
    add_set_option(ap)
    args = ap.parse_args(argv)
    set_config(args.set)
    cases = args.cases.split(",") if args.cases else list(QUICK_CASES if args.quick else DEFAULT_CASES)
    seconds = 2.0 if args.quick else args.seconds
    valid = {s.name for s in ALL_SETTINGS}
    rows = []
    for c in cases:
        name, az, st = c.rsplit(":", 2)
        if st not in valid:
            raise SystemExit(f"unknown setting {st!r} in {c!r}; valid: {', '.join(sorted(valid))}")
        r = breakdown(name, float(az), st, seconds)
        rows.append(r)
        print(f"done {r['case']}: {r['mpjpe']:.1f} mm", file=sys.stderr, flush=True)
    head1 = ["case", "MPJPE", "torso", "head", "arms", "legs", "depth", "lateral"]
    print(
        table(
            head1,
            [
                [r["case"], *(fmt(r[k]) for k in ("mpjpe", "torso", "head", "arms", "legs", "depth", "lateral"))]
                for r in rows
            ],
            args.markdown,
        )
    )
    print()
    bones = [b[0] for b in BONES]
    head2 = ["case", "frames w/ flip %", "MPJPE no-flip", "MPJPE flip", *(f"{b} %" for b in bones)]
    print(
        table(
            head2,
            [
                [
                    r["case"],
                    fmt(100 * r["flip_frames"], 0),
                    fmt(r["mpjpe_no_flip"]),
                    fmt(r["mpjpe_flip"]),
                    *(fmt(100 * r[f"flip_{b}"], 0) for b in bones),
                ]
                for r in rows
            ],
            args.markdown,
        )
    )
    print()
    head3 = [
        "case",
        "MPJPE from truth",
        "cost truth",
        "cost optimum",
        "cost fit",
        "search-fail %",
        "MPJPE search-fail",
        "MPJPE rest",
        "worst frames (mm)",
    ]
    print(
        table(
            head3,
            [
                [
                    r["case"],
                    fmt(r["mpjpe_truth_start"]),
                    fmt(r["cost_truth"]),
                    fmt(r["cost_opt"]),
                    fmt(r["cost_fit"]),
                    fmt(100 * r["search_fail_frames"], 0),
                    fmt(r["mpjpe_search_fail"]),
                    fmt(r["mpjpe_other"]),
                    r["worst_frames"],
                ]
                for r in rows
            ],
            args.markdown,
        )
    )


if __name__ == "__main__":
    main()
