"""Renderer speed at 640x480: frames/s drawing only, and drawing + mp4v encoding (goal: at least 100 frames/s).

Run: ``python benchmarks/speed/render_speed.py [--frames 300] [--size 640x480]`` (under a minute). Writes
``benchmarks/results/render_speed.json`` and its table in docs/performance.md (``--no-publish``: neither).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report

import synthetic
from synthetic.render import Renderer

GOAL_FPS = 100.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--size", default="640x480")
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    width, height = (int(v) for v in args.size.split("x"))
    print(f"{'motion':14s} {'prepare s':>9s} {'draw fps':>9s} {'draw+encode fps':>16s}")
    rows = []
    for name in synthetic.BUILTIN_MOTIONS:
        motion = synthetic.builtin_motion(name, duration=args.frames / 30.0, fps=30.0)
        capture = synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=width, height=height),
        )
        t0 = time.perf_counter()
        renderer = Renderer(capture.motion, capture.camera, capture.joint_map)
        t1 = time.perf_counter()
        for i in range(motion.num_frames):
            renderer.render(i)
        t2 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            renderer.write_video(str(Path(tmp) / "video.mp4"), motion.fps)
        t3 = time.perf_counter()
        n = motion.num_frames
        rows.append({"motion": name, "frames": n, "prepare_s": t1 - t0, "draw_fps": n / (t2 - t1),
                     "draw_encode_fps": n / (t3 - t2)})  # fmt: skip
        print(f"{name:14s} {t1 - t0:9.3f} {n / (t2 - t1):9.1f} {n / (t3 - t2):16.1f}")
    slowest = min(r["draw_encode_fps"] for r in rows)
    verdict = "met" if slowest >= GOAL_FPS else "NOT met"
    print(f"goal: at least {GOAL_FPS:.0f} frames/s drawing and encoding: {verdict}")
    if args.publish:
        headers = ["motion", "frames", "prepare s", "draw frames/s", "draw + encode frames/s"]
        cells = [[r["motion"], r["frames"], f"{r['prepare_s']:.3f}", f"{r['draw_fps']:.0f}",
                  f"{r['draw_encode_fps']:.0f}"] for r in rows]  # fmt: skip
        note = f"{args.size}; goal at least {GOAL_FPS:.0f} frames/s drawing and encoding: **{verdict}**."
        run.publish("render_speed", "docs/performance.md", _report.markdown_table(headers, cells), rows, note)


if __name__ == "__main__":
    main()
