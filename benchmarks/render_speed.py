"""Renderer speed at 640x480: frames/s drawing only, and drawing + mp4v encoding (goal: at least 100 frames/s).

Run: ``python benchmarks/render_speed.py [--frames 300] [--size 640x480]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import synthetic
from synthetic.render import Renderer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    print(f"{'motion':14s} {'prepare s':>9s} {'draw fps':>9s} {'draw+encode fps':>16s}")
    for name in synthetic.BUILTIN_MOTIONS:
        motion = synthetic.builtin_motion(name, duration=args.frames / 30.0, fps=30.0)
        capture = synthetic.make_capture(motion, azimuth_deg=30.0, width=width, height=height)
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
        print(f"{name:14s} {t1 - t0:9.3f} {n / (t2 - t1):9.1f} {n / (t3 - t2):16.1f}")


if __name__ == "__main__":
    main()
