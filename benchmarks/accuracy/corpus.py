"""Round trip of every real skeleton in ../shared/data/bvh: each file's motion, filmed, fitted on its own skeleton.

Where `roundtrip.py` measures the solver on ten motions in depth, this asks whether every skeleton of the corpus
(CMU, Mixamo, Blender, MotionBuilder, MakeHuman, Rokoko, Bandai Namco, 3ds Max, optical exports, ...) fits at all:
a skeleton whose body the solver misreads (its up, facing, hinges or stiff joints) shows as an error several times
the others'. Per file: 3.5 s of its motion at up to 30 fps (as `roundtrip.py` takes a file: from a quarter of a
second in), seen at each azimuth under each noise setting (`_common.SETTINGS`), camera known, fitted with
`solver.fit` on the file's own skeleton (its reference pose as `bvh.reference_rotations` reads it). Files too
short (under `MIN_FRAMES` frames in the window) or that no COCO-17 joint map fits are listed with the reason.

Measured per case: MPJPE (mm, no alignment, on the joints the keypoints observe; a file of unknown units scaled
to a figure of 1.75 m), jitter ratio (fit's mean acceleration / the truth's), reprojection RMSE (px).

Run: ``python benchmarks/accuracy/corpus.py [--azimuths 45] [--noise clean,realistic]
[--files cmu_cgspeed/01_01.bvh,...]
[--markdown] [--json out.json]``.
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
from _common import SHARED_BVH, file_motion, film, fmt, jsonable, parse_with_set, run_case, setting, table

import bvh
import solver
import synthetic

MIN_FRAMES = 20
SECONDS = 3.5


def _files() -> list[str]:
    return sorted(str(p.relative_to(SHARED_BVH)) for p in SHARED_BVH.glob("*/*.bvh"))


def _case(motion: bvh.Motion, rel: str, azimuth: float, noise_name: str) -> dict[str, Any]:
    out = run_case(film(motion, rel, azimuth, setting(noise_name).noise))
    keep = ("mpjpe_mm", "jitter_ratio", "reproj_rmse_px", "fit_s")
    return {"setting": noise_name, "azimuth_deg": azimuth, **{k: out[k] for k in keep}}


def run(files: list[str], azimuths: list[float], noises: list[str]) -> dict[str, Any]:
    """Every file's cases (or why it has none)."""
    rows: list[dict[str, Any]] = []
    for rel in files:
        row: dict[str, Any] = {"file": rel}
        try:
            motion = file_motion(rel, SECONDS)
        except bvh.BVHError as exc:
            rows.append({**row, "skipped": f"does not load: {exc}"})
            continue
        row["frames"] = motion.num_frames
        row["reference"] = "rest pose" if bvh.rest_pose_spreads(motion.skeleton) else "first frame"
        units = bvh.guess_units(motion)
        # a file of unknown units: its errors scaled to a figure of 1.75 m (marked *)
        scale = 1.0 if np.isfinite(units.metres_per_unit) else 1750.0 / units.height
        row["scaled"] = scale != 1.0
        if motion.num_frames < MIN_FRAMES:
            rows.append({**row, "skipped": f"{motion.num_frames} frames (fewer than {MIN_FRAMES})"})
            continue
        try:
            row["cases"] = [_case(motion, rel, az, s) for s in noises for az in azimuths]
            for c in row["cases"]:
                c["mpjpe_mm"] *= scale
        except (synthetic.SyntheticError, solver.SolverError) as exc:
            reason = str(exc).split(": ", 1)[-1]
            rows.append({**row, "skipped": reason if len(reason) < 100 else reason[:97] + "..."})
            continue
        rows.append(row)
        summary = ", ".join(f"{c['setting']} az={c['azimuth_deg']:g} {c['mpjpe_mm']:.1f} mm" for c in row["cases"])
        print(f"  {rel}: {summary}", file=sys.stderr, flush=True)
    return {"rows": rows, "azimuths": azimuths, "noise": noises}


def report(data: dict[str, Any], markdown: bool) -> None:
    noises, azimuths = data["noise"], data["azimuths"]
    heads = [f"{s} az={az:g}" for s in noises for az in azimuths]
    headers = ["file", "frames", "reference", *[f"{h} MPJPE mm" for h in heads], "jitter (each case)", "reproj px"]
    out, skipped = [], []
    for row in data["rows"]:
        if "cases" not in row:
            skipped.append(f"{row['file']}: {row['skipped']}")
            continue
        cases = row["cases"]
        jitter = " / ".join(fmt(c["jitter_ratio"], 2) for c in cases)
        reproj = " / ".join(fmt(c["reproj_rmse_px"], 2) for c in cases)
        mark = "*" if row["scaled"] else ""
        mpjpe = [fmt(c["mpjpe_mm"]) + mark for c in cases]
        out.append([row["file"], row["frames"], row["reference"], *mpjpe, jitter, reproj])
    print(table(headers, out, markdown))
    fitted = [r for r in data["rows"] if "cases" in r]
    for i, h in enumerate(heads):
        values = np.array([r["cases"][i]["mpjpe_mm"] for r in fitted])
        if values.size:
            worst = fitted[int(np.argmax(values))]["file"]
            print(
                f"\n{h}: median {np.median(values):.1f} mm over {values.size} files, worst {values.max():.1f} ({worst})"
            )
    if any(r.get("scaled") for r in fitted):
        print("\n* units unknown (`bvh.guess_units`): the error scaled to a figure of 1.75 m")
    if skipped:
        print("\nnot fitted: " + "; ".join(skipped))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--azimuths", default="45", help="comma-separated camera azimuths, degrees (default 45)")
    parser.add_argument(
        "--noise",
        default="clean,realistic",
        help="comma-separated settings (default clean,realistic; also: hard, detector)",
    )
    parser.add_argument("--files", help="comma-separated files under ../shared/data/bvh (default: all)")
    parser.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    parser.add_argument("--json", help="also write every number to this JSON file")
    args, run_ = parse_with_set(parser, argv, __file__)
    if not SHARED_BVH.is_dir():
        raise SystemExit(f"{SHARED_BVH} is absent (the shared test material lives in ../shared beside the project)")
    files = [f.strip() for f in args.files.split(",") if f.strip()] if args.files else _files()
    azimuths = [float(a) for a in args.azimuths.split(",")]
    noises = [setting(s.strip()).name for s in args.noise.split(",")]
    started = time.perf_counter()
    data = run(files, azimuths, noises)
    data["seconds"] = time.perf_counter() - started
    report(data, args.markdown)
    print(f"\ntotal {data['seconds']:.0f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(jsonable(data), fh, indent=1)
    default = args.azimuths == "45" and args.noise == "clean,realistic" and not args.files
    if args.publish and default and not args.set:
        run_.publish("corpus", "docs/accuracy.md", _report.captured(report, data, True), jsonable(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
