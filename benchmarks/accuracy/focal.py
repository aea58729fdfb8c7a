"""Focal length from the track (no camera given): how close the estimate comes, over motions, lenses and views.

Each case: a built-in motion on the default skeleton filmed at 1280x720 with a horizontal field of view of 35, 50
or 70 degrees (long-side fields of view 35 / 50 / 70: the image is landscape) from azimuth 0, 45 or 90, realistic
noise; `solver.fit` with no camera, so the focal length and the world frame are estimated. Per case: the true and
estimated focal length (px), the error (%), whether a typical camera's was taken (`FitDiagnostics.focal_typical`),
and the MPJPE after one rigid alignment of the whole sequence (mm; the world frame is the fit's own). Summary: the
mean and median error, the count within 10%, the mean rigid MPJPE.

``--set FIELD=VALUE`` (repeatable) sets a `solver.FitConfig` field for every fit, e.g. ``--set init_steps=80``, so
that variants can be compared in one environment.

Run: ``python benchmarks/accuracy/focal.py [--motions walk,turn] [--fovs 35,50,70] [--azimuths 0,45,90] [--seconds 2.5]
[--set FIELD=VALUE] [--markdown] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from _common import fmt, parse_with_set, run_case, setting, table

import synthetic

MOTIONS = ("walk", "turn", "squat", "jumping_jacks", "arm_raises", "golf_swing")
WITHIN = 0.10


def focal_case(name: str, fov: float, azimuth: float, seconds: float) -> dict[str, Any]:
    """Fit one capture with no camera given (`_common.run_case`); its focal figures."""
    motion = synthetic.builtin_motion(name, duration=seconds, fps=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", synthetic.SyntheticWarning)
        cap = synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=azimuth, fov_deg=fov),
            noise=setting("realistic").noise,
            name=name,
        )
    r = run_case(cap, camera_known=False)
    return {
        "motion": name,
        "fov_deg": fov,
        "azimuth_deg": azimuth,
        "true_focal_px": r["true_focal_px"],
        "focal_px": r["focal_px"],
        "error": r["focal_error"],
        "typical": r["focal_typical"],
        "mpjpe_rigid_mm": r["mpjpe_rigid_mm"],
    }


def summary(cases: list[dict[str, Any]]) -> dict[str, float]:
    """Mean and median error (%), the count within `WITHIN`, typical count, mean rigid MPJPE (mm)."""
    err = np.array([c["error"] for c in cases])
    return {
        "cases": len(cases),
        "mean_error_pct": 100.0 * float(err.mean()),
        "median_error_pct": 100.0 * float(np.median(err)),
        "within": int(np.sum(err <= WITHIN)),
        "typical": int(sum(c["typical"] for c in cases)),
        "mpjpe_rigid_mm": float(np.mean([c["mpjpe_rigid_mm"] for c in cases])),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--motions", default=",".join(MOTIONS), help="comma-separated built-in motions")
    parser.add_argument("--fovs", default="35,50,70", help="comma-separated horizontal fields of view, degrees")
    parser.add_argument("--azimuths", default="0,45,90", help="comma-separated camera azimuths, degrees")
    parser.add_argument("--seconds", type=float, default=2.5, help="seconds of each motion")
    parser.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    parser.add_argument("--json", help="also write every number to this JSON file")
    args, run = parse_with_set(parser, argv, __file__)
    motions = [m for m in args.motions.split(",") if m]
    unknown = [m for m in motions if m not in synthetic.BUILTIN_MOTIONS]
    if unknown:
        raise SystemExit(f"unknown motion {unknown[0]!r}; valid: {', '.join(synthetic.BUILTIN_MOTIONS)}")
    fovs = [float(v) for v in args.fovs.split(",")]
    azimuths = [float(v) for v in args.azimuths.split(",")]

    started = time.perf_counter()
    cases = []
    for name in motions:
        for fov in fovs:
            for az in azimuths:
                c = focal_case(name, fov, az, args.seconds)
                cases.append(c)
                print(
                    f"  {name} fov {fov:g} az {az:g}: f {c['focal_px']:.0f} / {c['true_focal_px']:.0f} px",
                    file=sys.stderr,
                    flush=True,
                )
    headers = ["motion", "fov", "az", "true f px", "estimated f px", "error %", "typical", "MPJPE rigid mm"]
    rows = [
        [
            c["motion"],
            f"{c['fov_deg']:g}",
            f"{c['azimuth_deg']:g}",
            fmt(c["true_focal_px"]),
            fmt(c["focal_px"]),
            fmt(100.0 * c["error"]),
            "yes" if c["typical"] else "",
            fmt(c["mpjpe_rigid_mm"]),
        ]
        for c in cases
    ]
    print(table(headers, rows, args.markdown))
    s = summary(cases)
    line = (
        f"{s['cases']} cases: focal error mean {s['mean_error_pct']:.1f}%, median {s['median_error_pct']:.1f}%, "
        f"within {100 * WITHIN:.0f}%: {s['within']}/{s['cases']}, a typical camera's taken: {s['typical']}; "
        f"MPJPE after rigid alignment, mean {s['mpjpe_rigid_mm']:.1f} mm"
    )
    print(f"\n{line}; {time.perf_counter() - started:.0f} s")
    default = args.motions == ",".join(MOTIONS) and args.fovs == "35,50,70" and args.azimuths == "0,45,90"
    if args.publish and default and args.seconds == 2.5 and not args.set:
        body = table(headers, rows, True) + f"\n\n{line}."
        run.publish("focal", "docs/accuracy.md", body, {"cases": cases, "summary": s})
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"cases": cases, "summary": s, "set": args.set}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
