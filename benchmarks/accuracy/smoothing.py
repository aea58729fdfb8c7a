"""What ``--smooth`` (`solver.FitConfig.smoothing`) does: MPJPE and jitter of slow, fast and sudden motions.

Cases: the built-in walk (fast, periodic), arm raises and turn (slow), golf swing (a still address, then a sudden
downswing) and the Rokoko dance (fast, on its own skeleton), 3.5 s at 30 fps, seen from 45 degrees at 1280x720
with the round trip's realistic noise (2 px per axis, 2% dropout), camera known; each fitted at every smoothing
of ``--levels``. Printed per case and level: MPJPE (mm, no alignment), the jitter ratio (the fit's mean keypoint
acceleration over the truth's: 1 is the truth's own smoothness) and the reprojection RMSE (px), as
`benchmarks/accuracy/roundtrip.py` measures them.

Run: ``python benchmarks/accuracy/smoothing.py [--levels 0,0.25,1,4,16] [--markdown]``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
from _common import film, fmt, named_motion, run_case, setting, table

MOTIONS = ("walk", "arm_raises", "turn", "golf_swing", "rokoko/jesse_dance.bvh")
AZIMUTH = 45.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", default="0,0.25,1,4,16", help="comma-separated --smooth values")
    parser.add_argument("--seconds", type=float, default=3.5, help="seconds of each motion")
    parser.add_argument("--markdown", action="store_true", help="print Markdown tables")
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    import solver

    levels = [float(v) for v in args.levels.split(",")]
    noise = setting("realistic").noise
    rows, results = [], []
    for name in MOTIONS:
        cap = film(named_motion(name, args.seconds), name, AZIMUTH, noise)
        cells: list[str] = [name]
        for level in levels:
            case = run_case(cap, config=solver.FitConfig(smoothing=level))
            results.append({"motion": name, "smoothing": level, **case})
            cells.append(f"{fmt(case['mpjpe_mm'])} / {fmt(case['jitter_ratio'], 2)} / {fmt(case['reproj_rmse_px'], 2)}")
            print(f"  {name} --smooth {level:g}: MPJPE {case['mpjpe_mm']:.1f} mm", file=sys.stderr)
        rows.append(cells)
    headers = ["motion (realistic noise, az 45)"] + [f"--smooth {v:g}: MPJPE mm / jitter / reproj px" for v in levels]
    print(table(headers, rows, args.markdown))
    if args.publish and args.levels == "0,0.25,1,4,16" and args.seconds == 3.5:
        run.publish("smoothing", "docs/accuracy.md", table(headers, rows, True), results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
