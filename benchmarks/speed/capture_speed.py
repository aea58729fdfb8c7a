"""Speed of the capture package's two cheap stages, each beside a peer run in the same process.

1. Reading a keypoint CSV (long form, COCO-17, 10,000 frames with 20% of the points missing): `capture.read_keypoints`
   beside the plain Python a user would write (`csv.reader`, a dict from keypoint name to column, float() per cell).
   Goal: a 10,000-frame file (five and a half minutes of video at 30 frames/s) reads in under a second of CPU. The
   peer checks nothing (ours detects the form and the layout and gives file:line for every bad cell, duplicate row or
   row of the wrong width); the ratio says what those checks cost.
2. The built-in colour-marker detector (`--model markers`) on frames of a `monocap synth` render at 640x480, one
   thread, beside the real YOLO11n-pose model (../shared/models, a test fixture) on the same frames. Goal: at least
   30 frames per CPU-second on one thread, so that detection on `monocap synth` videos is never what a test or a
   round trip waits for; the ratio says how much cheaper than a real detector it is.

CPU seconds (`time.process_time`) are reported beside wall seconds: the machine is shared, and CPU time of one
thread is what the neighbours disturb least. Fastest of ``--repeats``.

Run: ``python benchmarks/speed/capture_speed.py [--frames 10000] [--video-frames 30] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
import numpy as np

import capture
import synthetic
from capture import COCO17, Track2D
from synthetic.render import Renderer

ROOT = Path(__file__).resolve().parents[2]
YOLO = ROOT.parent / "shared" / "models" / "yolo11n-pose.onnx"
CSV_GOAL_CPU_S = 1.0
MARKERS_GOAL_PER_CPU_S = 30.0


def _timed(fn: Callable[[], object], repeats: int) -> tuple[float, float, object]:
    """Fastest CPU and wall seconds of ``repeats`` calls, and the last result."""
    best_cpu = best_wall = float("inf")
    result = None
    for _ in range(repeats):
        cpu, wall = time.process_time(), time.perf_counter()
        result = fn()
        best_cpu = min(best_cpu, time.process_time() - cpu)
        best_wall = min(best_wall, time.perf_counter() - wall)
    return best_cpu, best_wall, result


def _plain_csv(path: Path, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """The peer: xy ``[frames, keypoints, 2]`` and score ``[frames, keypoints]`` read with the csv module."""
    index = {name: k for k, name in enumerate(COCO17.keypoints)}
    xy = np.full((frames, COCO17.num_keypoints, 2), np.nan)
    score = np.zeros((frames, COCO17.num_keypoints))
    with open(path, newline="") as f:
        rows = csv.reader(f)
        next(rows)
        for frame, name, x, y, s in rows:
            t, k = int(frame), index[name]
            if x:
                xy[t, k] = float(x), float(y)
                score[t, k] = float(s)
    return xy, score


def csv_speed(frames: int, repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-5.0, 645.0, (frames, COCO17.num_keypoints, 2))
    score = rng.uniform(0.01, 1.0, (frames, COCO17.num_keypoints))
    gone = rng.random((frames, COCO17.num_keypoints)) < 0.2
    xy[gone], score[gone] = np.nan, 0.0
    track = Track2D(COCO17, xy, score, 30.0, 640, 480)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "keypoints.csv"
        capture.write_keypoints(track, path)
        size_mb = path.stat().st_size / 1e6
        ours_cpu, ours_wall, back = _timed(lambda: capture.read_keypoints(path, fps=30, width=640, height=480), repeats)
        peer_cpu, peer_wall, (peer_xy, peer_score) = _timed(lambda: _plain_csv(path, frames), repeats)
    seen = ~gone
    same = (
        np.array_equal(back.xy, track.xy, equal_nan=True)
        and np.array_equal(peer_xy, track.xy, equal_nan=True)
        and np.array_equal(back.score[seen], score[seen])
        and np.array_equal(peer_score[seen], score[seen])
    )
    print(f"## Keypoint CSV, {frames} frames, COCO-17, long form ({size_mb:.1f} MB); both read it back exactly: {same}")
    print("| reader | CPU s | wall s | ratio (peer CPU / this CPU) |\n|---|---|---|---|")
    print(f"| capture.read_keypoints | {ours_cpu:.3f} | {ours_wall:.3f} | {peer_cpu / ours_cpu:.1f}x |")
    print(f"| csv.reader + float() | {peer_cpu:.3f} | {peer_wall:.3f} | 1.0x |")
    verdict = "met" if ours_cpu < CSV_GOAL_CPU_S else "NOT met"
    print(f"goal: under {CSV_GOAL_CPU_S:.0f} s of CPU: {verdict}\n")
    return {"frames": frames, "size_mb": size_mb, "ours_cpu_s": ours_cpu, "ours_wall_s": ours_wall,
            "peer_cpu_s": peer_cpu, "peer_wall_s": peer_wall, "same": bool(same),
            "goal_met": verdict == "met"}  # fmt: skip


def _render(frames: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames of a synthetic walk at 640x480 (BGR) and the true 2D keypoints ``[frames, 17, 2]``."""
    motion = synthetic.builtin_motion("walk", duration=frames / 30.0, fps=30.0)
    cap = synthetic.make_capture(
        motion,
        placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=640, height=480),
    )
    renderer = Renderer(cap.motion, cap.camera, cap.joint_map)
    return [renderer.render(i) for i in range(motion.num_frames)], cap.clean.xy


def _detector(spec: str, images: list[np.ndarray], truth: np.ndarray, repeats: int) -> tuple[float, float, float]:
    """Frames per CPU-second and per wall second of the model ``spec`` on one thread, one frame per call, and its
    median keypoint error in px against ``truth [frames, 17, 2]`` (frames where it found nobody left out)."""
    model = capture.load_model(spec, threads=1)
    model(images[:2])  # warm-up: the first run of an onnxruntime session allocates
    cpu, wall, out = _timed(lambda: [model([fr]) for fr in images], repeats)
    err = np.nanmedian([np.hypot(*(p[0][0].xy - t).T) for p, t in zip(out, truth, strict=True) if p[0]])
    return len(images) / cpu, len(images) / wall, float(err)


def detector_speed(frames: int, repeats: int) -> list[dict[str, float | str]]:
    images, truth = _render(frames)
    rows = [("markers", *_detector("markers", images, truth, repeats))]
    if YOLO.is_file():
        rows.append(("yolo11n-pose.onnx", *_detector(str(YOLO), images, truth, repeats)))
    print(f"## Detectors on {len(images)} frames of a `monocap synth` walk at 640x480, one thread")
    print("| model | frames per CPU-second | frames/s wall | ratio (this / YOLO11n-pose, CPU) | median error px |")
    print("|---|---|---|---|---|")
    for name, per_cpu, per_wall, e in rows:
        ratio = f"{per_cpu / rows[1][1]:.1f}x" if len(rows) > 1 else "(no YOLO model at ../shared/models)"
        print(f"| {name} | {per_cpu:.1f} | {per_wall:.1f} | {ratio} | {e:.2f} |")
    verdict = "met" if rows[0][1] >= MARKERS_GOAL_PER_CPU_S else "NOT met"
    print(f"goal: markers at least {MARKERS_GOAL_PER_CPU_S:.0f} frames per CPU-second: {verdict}")
    keys = ("model", "per_cpu_s", "per_wall_s", "median_error_px")
    return [dict(zip(keys, r, strict=True)) for r in rows]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10_000, help="frames of the keypoint CSV")
    parser.add_argument("--video-frames", type=int, default=30, help="rendered frames for the detectors")
    parser.add_argument("--repeats", type=int, default=3)
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    csv_row = csv_speed(args.frames, args.repeats)
    detectors = detector_speed(args.video_frames, args.repeats)
    if args.publish:
        c, m = csv_row, detectors[0]
        rows = [[f"read a {c['frames']:,}-frame COCO-17 keypoint CSV ({c['size_mb']:.1f} MB)",
                 f"`capture.read_keypoints` {c['ours_cpu_s']:.2f} s of CPU",
                 f"`csv.reader` + `float()` {c['peer_cpu_s']:.2f} s", f"{c['peer_cpu_s'] / c['ours_cpu_s']:.1f}x",
                 f"under {CSV_GOAL_CPU_S:.0f} s of CPU: {'met' if c['goal_met'] else 'NOT met'}"]]  # fmt: skip
        peer = detectors[1] if len(detectors) > 1 else None
        rows.append(
            [
                f"`--model markers` on a `monocap synth` render, 640x480, one thread, {args.video_frames} frames",
                f"{m['per_cpu_s']:.0f} frames per CPU-second (median error {m['median_error_px']:.2f} px)",
                f"yolo11n-pose {peer['per_cpu_s']:.1f}" if peer else "(no yolo11n-pose at ../shared/models)",
                f"{m['per_cpu_s'] / peer['per_cpu_s']:.1f}x" if peer else "-",
                f"at least {MARKERS_GOAL_PER_CPU_S:.0f} frames per CPU-second: "
                + ("met" if m["per_cpu_s"] >= MARKERS_GOAL_PER_CPU_S else "NOT met"),
            ]
        )
        headers = ["stage", "this", "peer in the same run", "ratio", "goal"]
        note = f"Fastest of {args.repeats} runs each."
        run.publish("capture_speed", "docs/performance.md", _report.markdown_table(headers, rows),
                    {"csv": csv_row, "detectors": detectors}, note)  # fmt: skip


if __name__ == "__main__":
    main()
