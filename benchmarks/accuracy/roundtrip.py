"""Synthetic round trip of the solver: truth motion -> keypoints (make_capture) -> solver.fit -> compare with truth.

Cases: every built-in motion (default skeleton) and motions from ../shared/data/bvh on their own skeletons, each
seen from three camera azimuths (0, 45, 90 degrees) at 1280x720, under three noise settings: clean (no noise, no
occlusion scores), realistic (2 px Gaussian per axis, 2% dropout, torso occlusion) and hard (4 px, 5% dropout, 1%
outliers, 1% single-limb swaps, torso occlusion); with ``--noise detector`` (not in the default run) also
realistic noise plus 4 px of drift over 0.5 s (`synthetic.NoiseConfig.drift_sigma`: the slow, frame-to-frame
correlated error of a real detector; its goal is hard's). The camera is known (given to the fit).

Measured per case (on the keypoints' 3D points, i.e. the joints the keypoints observe, in mm):
MPJPE (no alignment), PA-MPJPE (per-frame similarity alignment), reprojection RMSE (px, RMS 2D distance to the
keypoints that hold their own position: no outliers, no swaps) beside the injected noise measured the same way,
acceleration error against the truth (mm/frame^2), jitter ratio (fit's mean acceleration / truth's), foot slide
(how far the fit's ankles move per frame where the truth's stand still, below 100 mm/s; the truth's own figure
beside it) and the share of frames the fit flagged. Goals (overall mean per setting): MPJPE <= 10 / 30 / 60 mm,
no case above 2x its setting's goal, reprojection RMSE <= 1.2x the injected noise, jitter ratio <= 1.5.

Focal test: walk and turn with no camera given (focal length and world frame estimated; realistic noise, each
azimuth): estimated vs true focal (goal within 10%), PA-MPJPE, MPJPE after one rigid alignment of the whole
sequence (goal within 1.5x of the known-camera MPJPE of the same case).

Run: ``python benchmarks/accuracy/roundtrip.py [--quick] [--motions walk,cmu_cgspeed/01_01.bvh] [--markdown]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
from _common import (
    ALL_SETTINGS,
    CASE_FACTOR,
    CLEAN_REPROJ_FLOOR_PX,
    JITTER_GOAL,
    REPROJ_RATIO_GOAL,
    SETTINGS,
    Setting,
    film,
    fmt,
    jsonable,
    named_motion,
    nanmean,
    parse_with_set,
    run_case,
    setting,
    table,
)

import synthetic

FILES = (
    "cmu_cgspeed/01_01.bvh",
    "xia_style/neutral_01_000.bvh",
    "rokoko/jesse_dance.bvh",
    "bvhtoolbox_sample/walk01.bvh",
)
AZIMUTHS = (0.0, 45.0, 90.0)
FOCAL_MOTIONS = ("walk", "turn")
FOCAL_RATIO_GOAL = 0.10
FOCAL_MPJPE_FACTOR = 1.5


def _reproj_ok(case: dict[str, Any]) -> bool:
    if case["injected_rmse_px"] > 0:
        return case["reproj_rmse_px"] <= REPROJ_RATIO_GOAL * case["injected_rmse_px"]
    return case["reproj_rmse_px"] <= CLEAN_REPROJ_FLOOR_PX


def _print(title: str, text: str, markdown: bool) -> None:
    print(f"\n### {title}\n" if markdown else f"\n== {title} ==")
    print(text)
    sys.stdout.flush()


def _summary(cases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for s in ALL_SETTINGS:
        sc = [c for c in cases if c["setting"] == s.name]
        if not sc:
            continue
        mpjpe = [_num(c["mpjpe_mm"]) for c in sc]
        mean = nanmean(mpjpe)
        worst = sc[int(np.nanargmax(np.where(np.isfinite(mpjpe), mpjpe, np.inf)))]
        jitter = [_num(c["jitter_ratio"]) for c in sc]
        out.append(
            {
                "setting": s.name,
                "cases": len(sc),
                "mpjpe_mm": mean,
                "pa_mpjpe_mm": nanmean([_num(c["pa_mpjpe_mm"]) for c in sc]),
                "reproj_rmse_px": nanmean([_num(c["reproj_rmse_px"]) for c in sc]),
                "injected_rmse_px": nanmean([_num(c["injected_rmse_px"]) for c in sc]),
                "accel_error_mm": nanmean([_num(c["accel_error_mm"]) for c in sc]),
                "jitter_ratio": nanmean(jitter),
                "slide_mm": _nanmedian([_num(c.get("slide_mm")) for c in sc]),
                "truth_slide_mm": _nanmedian([_num(c.get("truth_slide_mm")) for c in sc]),
                "flagged_share": nanmean([_num(c["flagged_share"]) for c in sc]),
                "goal_mm": s.goal_mm,
                "goal_met": bool(mean <= s.goal_mm),
                "worst_case": f"{worst['motion']} az={worst['azimuth_deg']:.0f}",
                "worst_mpjpe_mm": _num(worst["mpjpe_mm"]),
                "no_case_above_2x": bool(all(m <= CASE_FACTOR * s.goal_mm for m in mpjpe)),
                "reproj_cases_ok": sum(_reproj_ok(c) for c in sc),
                "reproj_ok": bool(all(_reproj_ok(c) for c in sc)),
                "jitter_cases_ok": sum(j <= JITTER_GOAL for j in jitter),
                "jitter_ok": bool(all(j <= JITTER_GOAL for j in jitter)),
            }
        )
    return out


def _num(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _nanmedian(values: list[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    return float(np.median(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan")


def _tables(data: dict[str, Any], md: bool) -> None:
    """Print every table of a run (``data``: the JSON form of `_run`'s result)."""
    cases, summary, focal = data["cases"], data["summary"], data["focal"]
    headers = ["motion", "setting", "az", "frames", "MPJPE mm", "PA-MPJPE mm", "reproj px", "noise px",
               "accel err mm/f2", "jitter ratio", "foot slide mm/f (truth)", "flagged %", "fit s"]  # fmt: skip
    rows = [
        [c["motion"], c["setting"], f"{c['azimuth_deg']:.0f}", str(c["frames"]), _num(c["mpjpe_mm"]),
         _num(c["pa_mpjpe_mm"]), fmt(_num(c["reproj_rmse_px"]), 2), fmt(_num(c["injected_rmse_px"]), 2),
         fmt(_num(c["accel_error_mm"]), 2), fmt(_num(c["jitter_ratio"]), 2),
         f"{fmt(_num(c.get('slide_mm')), 2)} ({fmt(_num(c.get('truth_slide_mm')), 2)})", 100.0 * c["flagged_share"],
         c["fit_s"]]
        for c in cases
    ]  # fmt: skip
    title = "Round trip per case (camera known; mm on the observed joints; a skeleton's first fit includes compiling)"
    _print(title, table(headers, rows, md), md)
    headers = ["setting", "cases", "MPJPE mm", "goal mm", "met", "worst case", "worst mm", "all <= 2x goal",
               "PA-MPJPE mm", "reproj px", "noise px", "reproj <= 1.2x noise", "accel err mm/f2", "jitter ratio",
               "jitter <= 1.5", "foot slide mm/f (truth), median case", "flagged %"]  # fmt: skip
    rows = [
        [r["setting"], str(r["cases"]), _num(r["mpjpe_mm"]), fmt(r["goal_mm"], 0), r["goal_met"], r["worst_case"],
         _num(r["worst_mpjpe_mm"]), r["no_case_above_2x"], _num(r["pa_mpjpe_mm"]), fmt(_num(r["reproj_rmse_px"]), 2),
         fmt(_num(r["injected_rmse_px"]), 2), f"{fmt(r['reproj_ok'])} ({r['reproj_cases_ok']}/{r['cases']})",
         fmt(_num(r["accel_error_mm"]), 2), fmt(_num(r["jitter_ratio"]), 2),
         f"{fmt(r['jitter_ok'])} ({r['jitter_cases_ok']}/{r['cases']})",
         f"{fmt(_num(r.get('slide_mm')), 2)} ({fmt(_num(r.get('truth_slide_mm')), 2)})",
         100.0 * _num(r["flagged_share"])]
        for r in summary
    ]  # fmt: skip
    _print("Overall per setting (means over cases; goals)", table(headers, rows, md), md)
    print(
        "\nReprojection RMSE and the noise level are both RMS 2D distances in px (the injected Gaussian noise "
        "measured on the same keypoints; isotropic per-axis sigma gives about sigma*sqrt(2): 2.83 px for 2 px, "
        "5.66 px for 4 px, more where occluded keypoints get twice the noise). Outliers and swapped keypoints are "
        f"left out of both. Clean injects no noise: its reprojection goal is a {CLEAN_REPROJ_FLOOR_PX:.0f} px floor."
    )
    _breakdown(cases, md)
    if focal:
        headers = ["motion", "az", "true f px", "estimated f px", "error %", "within 10%", "MPJPE rigid mm",
                   "PA-MPJPE mm", "MPJPE unaligned mm", "known-camera MPJPE mm", "ratio", "within 1.5x"]  # fmt: skip
        rows = [
            [c["motion"], f"{c['azimuth_deg']:.0f}", c["true_focal_px"], c["focal_px"], 100.0 * c["focal_error"],
             c["focal_ok"], _num(c["mpjpe_rigid_mm"]), _num(c["pa_mpjpe_mm"]), _num(c["mpjpe_mm"]),
             _num(c["known_mpjpe_mm"]), fmt(_num(c["mpjpe_rigid_mm"]) / _num(c["known_mpjpe_mm"]), 2),
             c["mpjpe_ok"]]
            for c in focal
        ]  # fmt: skip
        _print(
            "Focal length not given (realistic noise; world frame estimated, so MPJPE after one rigid alignment "
            "of the whole sequence)",
            table(headers, rows, md),
            md,
        )
        print(
            f"\nfocal within 10%: {sum(c['focal_ok'] for c in focal)}/{len(focal)} cases; MPJPE (rigid) within 1.5x "
            f"of the known-camera figure: {sum(c['mpjpe_ok'] for c in focal)}/{len(focal)} cases"
        )
    print(f"\ntotal {data['seconds']:.0f} s; {len(cases)} cases, {len(focal)} focal cases")


def _breakdown(cases: list[dict[str, Any]], md: bool) -> None:
    """Where the error is, per setting: depth vs across the view, first frame, bad frames, worst keypoints."""
    rows = []
    for s in ALL_SETTINGS:
        sc = [c for c in cases if c["setting"] == s.name and "per_frame_mm" in c]
        if not sc:
            continue
        frames = np.array([_num(v) for c in sc for v in c["per_frame_mm"]])
        first = nanmean([_num(c["per_frame_mm"][0]) for c in sc])
        names = sorted({k for c in sc for k in c["per_keypoint_mm"]})
        per_kp = {k: nanmean([_num(c["per_keypoint_mm"].get(k)) for c in sc]) for k in names}
        worst = sorted(per_kp, key=lambda k: -per_kp[k])[:3]
        rows.append([
            s.name,
            float(np.nanmedian([_num(c["mpjpe_mm"]) for c in sc])),
            nanmean([_num(c["depth_error_mm"]) for c in sc]),
            nanmean([_num(c["lateral_error_mm"]) for c in sc]),
            first,
            100.0 * float(np.mean(frames[np.isfinite(frames)] > CASE_FACTOR * s.goal_mm)),
            ", ".join(f"{k} {per_kp[k]:.0f}" for k in worst),
        ])  # fmt: skip
    if rows:
        headers = ["setting", "median case mm", "depth err mm", "across-view err mm", "first frame mm",
                   "frames > 2x goal %", "worst keypoints (mm)"]  # fmt: skip
        _print(
            "Error breakdown (camera axes: depth = along the viewing axis; first frame = the initialisation)",
            table(headers, rows, md),
            md,
        )


def _run(motions: list[str], settings: list[Setting], azimuths: tuple[float, ...], seconds: float,
         focal_motions: list[str], same_map: bool = False) -> dict[str, Any]:  # fmt: skip
    started = time.perf_counter()
    cases: list[dict[str, Any]] = []
    for name in motions:
        motion = named_motion(name, seconds)
        for s in settings:
            for az in azimuths:
                cap = film(motion, name, az, s.noise)
                case = {"motion": name, "setting": s.name, "azimuth_deg": az, **run_case(cap, same_map=same_map)}
                cases.append(case)
                print(
                    f"  {name} {s.name} az={az:.0f}: MPJPE {case['mpjpe_mm']:.1f} mm, "
                    f"fit {case['fit_s']:.1f} s ({case['frames']} frames)",
                    file=sys.stderr,
                    flush=True,
                )
    focal: list[dict[str, Any]] = []
    s = setting("realistic")
    for name in focal_motions:
        motion = named_motion(name, seconds)
        for az in azimuths:
            cap = film(motion, name, az, s.noise)
            same = [c for c in cases if c["motion"] == name and c["setting"] == s.name and c["azimuth_deg"] == az]
            known_mpjpe = same[0]["mpjpe_mm"] if same else run_case(cap, same_map=same_map)["mpjpe_mm"]
            case = {
                "motion": name,
                "setting": s.name,
                "azimuth_deg": az,
                **run_case(cap, camera_known=False, same_map=same_map),
            }
            case["known_mpjpe_mm"] = known_mpjpe
            case["focal_ok"] = bool(case["focal_error"] <= FOCAL_RATIO_GOAL)
            case["mpjpe_ok"] = bool(case["mpjpe_rigid_mm"] <= FOCAL_MPJPE_FACTOR * known_mpjpe)
            focal.append(case)
            print(f"  focal {name} az={az:.0f}: f {case['focal_px']:.0f} px", file=sys.stderr, flush=True)
    data = {"cases": cases, "focal": focal, "seconds": time.perf_counter() - started, "same_map": same_map}
    data["summary"] = _summary(cases)
    return jsonable(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smoke run: 1.5 s per motion, fewer cases")
    parser.add_argument("--motions", help="comma-separated built-in names and/or files under ../shared/data/bvh")
    parser.add_argument("--seconds", type=float, help="seconds of each motion (default 3.5, quick 1.5)")
    parser.add_argument("--noise", help="comma-separated settings (default: clean,realistic,hard; also: detector)")
    parser.add_argument("--no-focal", action="store_true", help="skip the focal-length test")
    parser.add_argument(
        "--same-map", action="store_true", help="give the fit the capture's joint map (default: its own name rules)"
    )
    parser.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    parser.add_argument("--json", help="also write every number to this JSON file")
    parser.add_argument("--render", metavar="JSON", help="print the tables of a saved --json run; fit nothing")
    args, run = parse_with_set(parser, argv, __file__)
    if args.render:
        with open(args.render, encoding="utf-8") as fh:
            _tables(json.load(fh), args.markdown)
        return 0

    if args.motions:
        motions = [m.strip() for m in args.motions.split(",") if m.strip()]
    elif args.quick:
        motions = ["walk", "squat", FILES[0]]
    else:
        motions = [*synthetic.BUILTIN_MOTIONS, *FILES]
    seconds = args.seconds or (1.5 if args.quick else 3.5)
    azimuths = (0.0, 90.0) if args.quick else AZIMUTHS
    settings = [setting(s.strip()) for s in args.noise.split(",")] if args.noise else list(SETTINGS)
    focal_motions = [] if args.no_focal else [m for m in FOCAL_MOTIONS if m in motions or not args.motions]
    data = _run(motions, settings, azimuths, seconds, focal_motions, args.same_map)
    _tables(data, args.markdown)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
    default = not (args.quick or args.motions or args.seconds or args.noise or args.no_focal or args.same_map)
    if args.publish and default and not args.set:
        text = _report.captured(_tables, data, True)
        # the summaries first; the table of every case folded away at the end
        head, _, rest = text.partition("**Round trip per case")
        cases, _, tail = rest.partition("\n**")
        body = f"{head}**{tail}\n\n<details><summary>Every case</summary>\n\n**Round trip per case{cases}\n</details>"
        run.publish("roundtrip", "docs/accuracy.md", body, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
