"""The built-in golf swing through the whole command line, as issue 24 measured it: ``monocap synth --motion
golf_swing --size 960x540 --azimuth 30``, then ``monocap video --model markers`` with the capture's camera and
skeleton given, scored by ``monocap eval`` against ``truth.bvh``. Goal: MPJPE <= 30 mm. Also with the camera
estimated (no ``--camera``: the output's world is then the fit's own, Y up with the floor at 0, so only its PA-MPJPE
compares).

Every command runs as a user's would, each in its own process (the compile cache warm after the first). No setting
was chosen on this motion.

Run: ``python benchmarks/accuracy/golf_markers.py [--no-publish]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
from _common import table

GOAL_MM = 30.0


def monocap(*args: Any) -> str:
    """Run ``monocap ARGS`` in a new process; its stdout (SystemExit with its stderr when it fails)."""
    proc = subprocess.run([sys.executable, "-m", "monocap", *map(str, args)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"monocap {' '.join(map(str, args))} failed: {proc.stderr.strip()}")
    return proc.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    rows, results = [], {}
    with tempfile.TemporaryDirectory(prefix="monocap-golf-") as tmp:
        cap = Path(tmp) / "golf"
        monocap("synth", "--motion", "golf_swing", "--size", "960x540", "--azimuth", "30", "-o", cap)
        for label, extra in (("camera and skeleton given", ["--camera", cap / "camera.json"]),
                             ("skeleton given, camera estimated", [])):  # fmt: skip
            out = Path(tmp) / f"{len(rows)}.bvh"
            t0 = time.perf_counter()
            monocap(
                "video", cap / "video.mp4", "--model", "markers", "--skeleton", cap / "truth.bvh", *extra, "-o", out
            )
            seconds = time.perf_counter() - t0
            report = json.loads(monocap("eval", out, cap / "truth.bvh", "--json"))
            results[label] = {"report": report, "seconds": seconds}
            mpjpe, pa = report["mpjpe"], report["pa_mpjpe"]
            # with the camera estimated the world is the fit's own (Y up, floor at 0): no unaligned MPJPE there
            rows.append([label, f"{mpjpe:.1f}" if extra else "-", f"{pa:.1f}", f"{seconds:.1f}"])
    heads = ["monocap video --model markers", "MPJPE mm", "PA-MPJPE mm", "whole process s"]
    print(f"golf swing round trip (960x540, azimuth 30); {time.strftime('%Y-%m-%d %H:%M')}")
    print(table(heads, rows, markdown=False))
    given = results["camera and skeleton given"]["report"]["mpjpe"]
    goal = (
        f"goal: MPJPE <= {GOAL_MM:g} mm with the camera and skeleton given: {'met' if given <= GOAL_MM else 'NOT met'}"
    )
    print(goal)
    if args.publish:
        run.publish("golf_markers", "docs/accuracy.md", table(heads, rows, markdown=True) + f"\n\n{goal}.", results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
