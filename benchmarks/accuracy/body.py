"""The subject's own body (issue 25), side by side in one run: proportions measured from the keypoints against the
truth's, retargeting onto every rig of ``../shared/data/bvh``, a second take with the first take's actor profile,
and the real clip's segment lengths against its 3D reference.

1. Proportions: CMU trials re-proportioned by random factors (`synthetic.random_proportions`, every segment within
   +-15%, left and right alike), 3 s at 30 fps filmed at 1280x720 from 30 degrees with 1.5 px of noise and torso
   occlusion, the camera known. Each fitted three times: given the true skeleton (`solver.fit` on the truth file),
   without it (`monocap.body.fit_body` with ``--fit-proportions --height`` the truth's stature as the built-in
   hierarchy stands on the true segments, `built_in_stature`: a single camera cannot tell size), and on the
   built-in skeleton at that stature (``--height`` alone: what a user gets without ``--fit-proportions``).
   Segment-length error: the median over the 8 segments of ``|measured / true - 1|`` (and scale-free: each set
   over its own body scale); the built-in skeleton's, for comparison. MPJPE (mm) on the 12 limb keypoints, no
   alignment, and hip-aligned (each frame's mid-hip moved onto the truth's: the root's depth taken out). Goals:
   lengths within 5%, MPJPE at most 1.2x the true skeleton's.
   ``--split test`` (default): CMU subject 7 (held out: figures only); ``--split validation``: subject 6 and the
   built-in motions (what choices may be made on).
2. Retargeting: the first case's fit (on the measured proportions) onto each rig that a COCO-17 map reaches: the
   limb directions' error against the solved ones (degrees, the 8 limb bones, 95th percentile and worst over
   frames; goal 5) and the standing feet's height above the floor (cm of the rig, median and 95th percentile over
   the stance frames the fit held planted; goal 2).
3. Actor profile: subject 7's other trial, 90 frames of the same person (the first case's proportions), fitted with
   the first case's profile (``--actor``) and without it (``--fit-proportions --height``).
4. The real clip (``pose2sim_single_cam03.mp4``, YOLO11n-pose keypoints kept in ``--work``), fitted with
   ``--fit-proportions`` and the camera estimated: its segment lengths against the reference's 3D keypoints
   (median over frames), absolute (no stature given: the built-in body scale) and scale-free; goal 10%.

Run: ``python benchmarks/accuracy/body.py [--split test|validation] [--quick] [--work DIR] [--json out.json]``;
``python benchmarks/accuracy/body.py --calibrate`` measures `solver.subject.PRIOR_BIAS` again (built-in motions only).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
from _common import REAL_REFERENCE as REF
from _common import SHARED, SHARED_BVH, film, fmt, jsonable, real_clip_track, table, told
from real_clip import foot_points, score, stance_frames

import bvh

MOCAP = SHARED / "data" / "mocap" / "cmu_iclone"
LIMBS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
         "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")  # fmt: skip
SPLITS = {"test": ["007_01.bvh", "007_05.bvh", "007_09.bvh"], "validation": ["006_01.bvh", "006_05.bvh", "walk"]}
SECOND_TAKE = {"test": "007_03.bvh", "validation": "006_03.bvh"}
BONES = [f"{s}_{a}-{s}_{b}" for s in ("left", "right")
         for a, b in (("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow"), ("elbow", "wrist"))]  # fmt: skip


def header() -> str:
    versions = []
    for pkg in ("numpy", "jax", "jaxlib", "optimistix", "equinox", "onnxruntime"):
        try:
            versions.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{pkg} -")
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return (f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}; load average {load}; {os.cpu_count()} CPUs; Python "
            f"{platform.python_version()}; {'; '.join(versions)}")  # fmt: skip


def source(name: str, seconds: float, seed: int) -> bvh.Motion:
    import synthetic

    if not name.endswith(".bvh"):
        return synthetic.builtin_motion(name, duration=seconds, fps=30.0, seed=seed)
    m = bvh.load(MOCAP / name)
    step = max(1, round(m.fps / 30.0))
    skip = int(0.5 * m.fps) + 1  # iClone files open on a T-pose
    return m.slice(skip, skip + round(seconds * m.fps), step)


def capture(name: str, seconds: float, seed: int) -> Any:
    import synthetic

    motion = source(name, seconds, seed)
    jm = synthetic.default_joint_map(motion)
    props = synthetic.random_proportions(np.random.default_rng([seed, 25]))
    person = synthetic.proportioned(motion, props, jm)
    noise = synthetic.NoiseConfig(pixel_sigma=1.5, seed=seed)
    return film(person, name, 30.0, noise)


def mm(motion: bvh.Motion) -> float:
    g = bvh.guess_units(motion)
    return 1000.0 * g.metres_per_unit if np.isfinite(g.metres_per_unit) else 1.0


def limb_mpjpe(res: Any, cap: Any, aligned: bool = False) -> float:
    """MPJPE (mm) on the 12 limb keypoints, in the capture's world (no alignment), or with ``aligned`` after moving
    each frame's mid-hip onto the truth's (what is left when the root's depth, which a body's size sets for one
    camera, is taken out)."""
    import synthetic

    idx = [cap.layout.index(k) for k in LIMBS]
    pred = synthetic.keypoint_positions(res.motion, res.joint_map)[:, idx] * mm(res.motion)
    truth = cap.points_world[:, idx] * mm(cap.motion)
    if aligned:
        hips = [LIMBS.index("left_hip"), LIMBS.index("right_hip")]
        pred = pred - pred[:, hips].mean(axis=1, keepdims=True) + truth[:, hips].mean(axis=1, keepdims=True)
    return synthetic.mpjpe(pred, truth)


def length_errors(got: dict[str, float], truth: dict[str, float]) -> tuple[float, float]:
    """(median over segments of |got/truth - 1|, the same scale-free)."""
    from solver.proportions import body_scale_of

    g, t = body_scale_of(got), body_scale_of(truth)
    keys = [k for k in truth if k in got]
    return (float(np.median([abs(got[k] / truth[k] - 1) for k in keys])),
            float(np.median([abs(got[k] / g / (truth[k] / t) - 1) for k in keys])))  # fmt: skip


def fit_subject(
    cap: Any, height: float | None, actor: Path | None = None, camera: Any = "known", measure: bool = True
) -> Any:
    """The capture fitted on the built-in hierarchy as `monocap fit` does: with the subject's proportions measured
    (``--fit-proportions --height``), from ``actor`` (``--actor``), or with ``measure`` False on the built-in
    skeleton scaled to ``height`` (``--height`` alone)."""
    import solver
    from monocap.body import fit_body
    from monocap.fit_setup import FitSetup

    setup = FitSetup(fit_proportions=actor is None and measure, actor=actor, height_m=None if actor else height)
    config = told(cap, solver.FitConfig(height=setup.height_m))
    cam = camera
    if camera == "known":  # the capture's camera, its world in the truth file's units: in metres for the subject
        cam = replace(cap.camera, t_cam_world=np.asarray(cap.camera.t_cam_world) * mm(cap.motion) / 1000.0)
    return fit_body(cap.noisy, setup, bvh.default_motion(), None, cam, config, None)


def built_in_stature(lengths: dict[str, float]) -> float:
    """The stature (m) the built-in hierarchy stands on the segment ``lengths`` (m): the ``--height`` a user of that
    body gives. The truth file's own extent is not it: CMU's iClone hierarchy ends lower at the head than the built-in
    one, and its extent is 9-14% under the built-in hierarchy's on the same segments, which as ``--height`` shrank
    every measured segment by as much (and put the body 10% too near the camera)."""
    import synthetic
    from solver.proportions import with_lengths
    from solver.target import stature

    base = bvh.default_skeleton()
    return stature(with_lengths(base, synthetic.default_joint_map(bvh.default_motion()), lengths))[0]


def proportions(split: str, quick: bool, rows: list, report: dict) -> Any:
    import solver
    from solver.target import stature

    cases = SPLITS[split][:1] if quick else SPLITS[split]
    first = None
    for seed, name in enumerate(cases):
        cap = capture(name, 3.0, seed)
        jm = cap.joint_map
        truth = solver.segment_lengths(cap.motion.skeleton, jm, bvh.reference_rotations(cap.motion))
        metres = mm(cap.motion) / 1000.0
        truth = {k: v * metres for k, v in truth.items()}
        height = built_in_stature(truth)
        t0 = time.perf_counter()
        given = solver.fit(cap.noisy, cap.motion, cap.camera, None, told(cap, solver.FitConfig()))
        t1 = time.perf_counter()
        without = fit_subject(cap, height)
        t2 = time.perf_counter()
        plain = fit_subject(cap, height, measure=False)  # the built-in skeleton at the subject's height
        got = without.subject.as_dict()
        built_in = solver.segment_lengths(bvh.default_skeleton(), without.joint_map)
        err, free = length_errors(got, truth)
        b_err, b_free = length_errors({k: v * height / stature(bvh.default_skeleton())[0] for k, v in built_in.items()},
                                      truth)  # fmt: skip
        e_given, e_without = limb_mpjpe(given, cap), limb_mpjpe(without, cap)
        r_given, r_without = limb_mpjpe(given, cap, True), limb_mpjpe(without, cap, True)
        e_plain, r_plain = limb_mpjpe(plain, cap), limb_mpjpe(plain, cap, True)
        rows.append([f"{name} (seed {seed})", cap.noisy.num_frames, fmt(100 * err), fmt(100 * free), fmt(100 * b_err),
                     fmt(100 * b_free), fmt(e_given), fmt(e_without), fmt(e_plain), fmt(e_without / e_given, 2),
                     fmt(r_given), fmt(r_without), fmt(r_plain), fmt(r_without / r_given, 2), fmt(t1 - t0, 0),
                     fmt(t2 - t1, 0)])  # fmt: skip
        report["proportions"].append({"case": name, "seed": seed, "length_error": err, "length_error_scale_free": free,
                                      "built_in_error": b_err, "built_in_error_scale_free": b_free,
                                      "mpjpe_given_mm": e_given, "mpjpe_without_mm": e_without,
                                      "hip_aligned_given_mm": r_given, "hip_aligned_without_mm": r_without,
                                      "mpjpe_built_in_mm": e_plain, "hip_aligned_built_in_mm": r_plain,
                                      "lengths": got, "truth": truth})  # fmt: skip
        print("  " + " | ".join(str(c) for c in rows[-1]), flush=True)
        if first is None:
            first = (cap, without, height)
    return first


def retargeting(first: Any, report: dict) -> list:
    from capture import COCO17
    from solver.retarget import retarget, rig_joint_map

    _, res, _ = first
    rows = []
    for path in sorted(SHARED_BVH.glob("*/*.bvh")):
        rel = path.relative_to(SHARED_BVH).as_posix()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rig = bvh.load(path)
            rm = rig_joint_map(rig, COCO17, None)
        except Exception as err:  # not a human the rules map, or a file without frames
            rows.append([rel, "-", "-", "-", "-", f"not mapped ({type(err).__name__})"])
            continue
        out = retarget(res.motion, res.joint_map, rig, rm, planted=res.diagnostics.planted)
        cols = [out.pairs.index(b) for b in BONES if b in out.pairs]
        d = out.direction_error_deg[:, cols]
        g = bvh.guess_units(rig)
        # foot heights are in metres for known units; a rig of unknown units: in the subject's metres (by leg ratio)
        h = out.foot_height[out.stance] / (1.0 if np.isfinite(g.metres_per_unit) else out.leg_ratio)
        h = np.abs(h) * 100.0
        rows.append([rel, fmt(np.percentile(d, 95), 2), fmt(d.max(), 2), fmt(np.median(h), 2),
                     fmt(np.percentile(h, 95), 2), f"leg ratio {out.leg_ratio:.3g}"])  # fmt: skip
        report["retargeting"].append({"rig": rel, "direction_p95_deg": float(np.percentile(d, 95)),
                                      "direction_max_deg": float(d.max()), "stance_foot_median_cm": float(np.median(h)),
                                      "stance_foot_p95_cm": float(np.percentile(h, 95))})  # fmt: skip
    return rows


def second_take(first: Any, split: str, work: Path, report: dict) -> list:
    import solver
    from monocap.actor import actor_profile

    _, res_a, height = first
    profile = work / "first_take.actor.json"
    work.mkdir(parents=True, exist_ok=True)
    profile.write_text(json.dumps(actor_profile(res_a)))
    cap = capture(SECOND_TAKE[split], 3.0, 0)  # seed 0: the first case's proportions, another trial
    truth = solver.segment_lengths(cap.motion.skeleton, cap.joint_map, bvh.reference_rotations(cap.motion))
    truth = {k: v * mm(cap.motion) / 1000.0 for k, v in truth.items()}
    rows = []
    for label, res in (("without (--fit-proportions --height)", fit_subject(cap, height)),
                       ("with the first take's --actor", fit_subject(cap, height, actor=profile))):  # fmt: skip
        err, _ = length_errors(res.subject.as_dict(), truth)
        e, e_hip = limb_mpjpe(res, cap), limb_mpjpe(res, cap, aligned=True)
        rows.append([label, cap.noisy.num_frames, fmt(100 * err), fmt(e), fmt(e_hip)])
        report["actor"].append({"fit": label, "length_error": err, "mpjpe_mm": e, "hip_aligned_mm": e_hip})
        print("  " + " | ".join(str(c) for c in rows[-1]), flush=True)
    return rows


def real_clip(work: Path, report: dict) -> list:
    from solver.proportions import point_lengths

    track = real_clip_track(work)
    ref = np.load(REF)
    names = [str(k) for k in ref["keypoints"]]
    truth = point_lengths({k: ref["points_world"][:, i] for i, k in enumerate(names)})

    class Clip:  # the fit_subject interface: a track and (no) camera
        noisy = track
        camera = None

    res = fit_subject(Clip, None, camera=None)
    got = res.subject.as_dict()
    err, free = length_errors(got, truth)
    rows = [[k, fmt(truth[k], 3), fmt(got[k], 3), fmt(100 * (got[k] / truth[k] - 1))] for k in truth]
    rows.append(["median |error| (absolute / scale-free)", "", "", f"{100 * err:.1f} / {100 * free:.1f}"])
    scored = score(res, dict(ref), known_camera=False)  # as real_clip.py scores its fits
    floor = own_floor_mm(res, ref)
    rows.append(["PA-MPJPE mm (real_clip.py's, on these lengths)", "", fmt(scored["pa_mpjpe_mm"]), ""])
    rows.append(["standing feet above the fit's own floor, mm (median / 95th pct; goal 50)", "",
                 f"{fmt(floor[0])} / {fmt(floor[1])}", ""])  # fmt: skip
    report["real_clip"] = {"lengths": got, "reference": truth, "length_error": err, "length_error_scale_free": free,
                           "pa_mpjpe_mm": scored["pa_mpjpe_mm"], "floor_mm": floor}  # fmt: skip
    return rows


def own_floor_mm(res: Any, ref: Any) -> tuple[float, float]:
    """The fit's lowest foot point (`real_clip.foot_points`) above its own floor (y = 0, metres of the built-in
    skeleton) on the frames where a reference ankle stands (`real_clip.stance_frames`): the median and 95th
    percentile of ``|height|`` in mm."""
    stance = stance_frames(dict(ref))
    lowest = np.min(foot_points(res)[..., 1], axis=1)
    h = np.abs(lowest[: stance.size][stance[: lowest.size]]) * 1000.0
    return float(np.median(h)), float(np.percentile(h, 95))


def calibrate() -> None:
    import synthetic
    from solver.prior_lengths import prior_lengths
    from solver.proportions import body_scale_of, segment_lengths

    base = segment_lengths(bvh.default_skeleton(), synthetic.default_joint_map(bvh.default_motion()))
    ratios: dict[str, list[float]] = {k: [] for k in base}
    for name in ("walk", "squat", "golf_swing", "jumping_jacks", "arm_raises", "turn"):
        for seed in range(2):
            m = synthetic.builtin_motion(name, duration=4.0, fps=30.0, seed=seed + 10)
            cap = film(m, name, [20.0, 60.0][seed], synthetic.NoiseConfig(pixel_sigma=1.5, seed=seed))
            est = prior_lengths(cap.noisy, cap.camera)
            for k in base:
                ratios[k].append((base[k] / body_scale_of(base)) / (est[k] / body_scale_of(est)))
    print("PRIOR_BIAS = {" + ", ".join(f'"{k}": {np.median(v):.3f}' for k, v in ratios.items()) + "}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", choices=sorted(SPLITS), default="test")
    parser.add_argument("--quick", action="store_true", help="one proportions case")
    parser.add_argument("--work", type=Path, default=Path("/tmp/monocap-real-clip"))
    parser.add_argument("--json", type=Path)
    parser.add_argument("--calibrate", action="store_true")
    _report.add_publish_option(parser)
    args = parser.parse_args()
    run = _report.Run(__file__, sys.argv[1:])
    print(header(), flush=True)
    if args.calibrate:
        calibrate()
        return
    from monocap.runtime import configure_solver

    configure_solver()
    report: dict[str, Any] = {"split": args.split, "proportions": [], "retargeting": [], "actor": []}
    sections: list[str] = []

    def show(title: str, heads: list[str], rows: list, after: str = "") -> None:
        print(f"\n{title}", flush=True)
        print(table(heads, rows, False))
        if after:
            print(after)
        sections.append(f"**{title}**\n\n{table(heads, rows, True)}" + (f"\n\n{after}" if after else ""))

    rows: list = []
    first = proportions(args.split, args.quick, rows, report)
    heads = ["case", "frames", "length err %", "scale-free %", "built-in %", "built-in scale-free %",
             "MPJPE true skel", "MPJPE measured", "MPJPE built-in", "ratio", "hip-aligned true",
             "hip-aligned measured", "hip-aligned built-in", "ratio", "fit s (true)", "fit s (measured)"]  # fmt: skip
    p = report["proportions"]
    goal = (f"Median over cases: length error {100 * np.median([r['length_error'] for r in p]):.1f}% (goal 5), MPJPE "
            f"ratio {np.median([r['mpjpe_without_mm'] / r['mpjpe_given_mm'] for r in p]):.2f} (goal 1.2), hip-aligned "
            f"{np.median([r['hip_aligned_without_mm'] / r['hip_aligned_given_mm'] for r in p]):.2f}. Unaligned, a "
            "measured body a few percent off in size stands a few percent off in depth.")  # fmt: skip
    show(f"1. Proportions ({args.split}; lengths: median |error| over segments, %)", heads, rows, goal)
    show("2. Retargeting the first case onto each rig (directions: degrees; standing feet: cm)",
         ["rig", "dir p95", "dir max", "foot median", "foot p95", ""], retargeting(first, report))  # fmt: skip
    show("3. Second take of the same person, 90 frames",
         ["fit", "frames", "length err %", "MPJPE mm", "hip-aligned mm"],
         second_take(first, args.split, args.work, report))  # fmt: skip
    show("4. The real clip's segment lengths (m) against the reference", ["segment", "reference", "measured",
         "error %"], real_clip(args.work, report))  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(jsonable(report), indent=1))
    if args.publish and args.split == "test" and not args.quick:
        run.publish("body", "docs/accuracy.md", "\n\n".join(sections), report)


if __name__ == "__main__":
    main()
