"""The video pipeline's cost per stage against detection alone (goal: the whole pipeline at most 1.15x detection).

On the shared clip with the YOLO11n-pose model, in one run: decode alone (read every frame), detection alone (decode
+ model + tracking, what `monocap detect` does), then `monocap video`'s pipeline (`monocap.pipeline.run_video`:
load, detect, fit, write) twice: cold (first fit in this process: JAX compilation, or loading it from the
persistent cache) and warm. Prints the table, the ratio and the fitted BVH's reprojection RMSE (diagnostics).

Run: ``python benchmarks/video_pipeline.py [--video V.mp4] [--model M.onnx] [--end N] [--threads T]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
VIDEO = SHARED / "data" / "video" / "pose2sim_single_cam03.mp4"
MODEL = SHARED / "models" / "yolo11n-pose.onnx"


def _decode(video: Path, end: str | None) -> tuple[int, float]:
    from capture import open_video

    t0 = time.perf_counter()
    n = sum(1 for _ in open_video(video, end=end))
    return n, time.perf_counter() - t0


def _detect(video: Path, model, end: str | None) -> tuple[int, float]:
    from capture import detect_video, open_video

    t0 = time.perf_counter()
    track, _ = detect_video(open_video(video, end=end), model)
    return track.num_frames, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--video", type=Path, default=VIDEO)
    parser.add_argument("--model", type=Path, default=MODEL)
    parser.add_argument("--end", default=None, help="Stop before this frame (default: the whole clip).")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: all cores).")
    args = parser.parse_args()
    for p in (args.video, args.model):
        if not p.exists():
            raise SystemExit(f"{p} is absent (the shared material lives in ../shared beside the project)")

    from capture import load_model, open_video
    from monocap.pipeline import VideoJob, run_video

    model = load_model(str(args.model), threads=args.threads)
    first = next(iter(open_video(args.video)))[1]
    model([first], [None])  # onnxruntime's first run allocates; not part of any stage
    frames, decode_s = _decode(args.video, args.end)
    _, detect_s = _detect(args.video, model, args.end)
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("cold", "warm"):
            job = VideoJob(args.video, Path(tmp) / f"{label}.bvh", model=str(args.model), end=args.end,
                           threads=args.threads)  # fmt: skip
            t0 = time.perf_counter()
            outcome = run_video(job)
            runs[label] = (time.perf_counter() - t0, outcome)

    print(f"{args.video.name}: {frames} frames {first.shape[1]}x{first.shape[0]}, model {args.model.name}")
    print(f"{'stage':28s} {'seconds':>8s} {'frames/s':>9s}")

    def row(name: str, seconds: float) -> None:
        print(f"{name:28s} {seconds:8.2f} {frames / seconds if seconds > 0 else float('inf'):9.1f}")

    row("decode alone", decode_s)
    row("detection alone (+decode)", detect_s)
    for label, (total, outcome) in runs.items():
        t = outcome.timings
        print(f"pipeline, {label}:")
        row("  load model + skeleton", t["load"])
        row("  decode + detect", t["detect"])
        row("  fit", t["fit"])
        row("  write BVH + sidecar", t["write"])
        row("  whole pipeline", total)
    warm_total, warm = runs["warm"]
    cold_total, _ = runs["cold"]
    print(f"pipeline / detection alone: {warm_total / detect_s:.3f} warm, {cold_total / detect_s:.3f} cold "
          "(goal: at most 1.15)")  # fmt: skip
    d = warm.result.diagnostics
    print(
        f"fitted BVH: reprojection RMSE {d.rmse_px:.2f} px over {frames} frames, focal {d.focal_px:.0f} px "
        f"({'estimated' if d.focal_estimated else 'given'}), {100 * d.flagged_share:.1f}% of frames flagged"
    )
    print("fit stages (warm, s): " + ", ".join(f"{k} {v:.2f}" for k, v in d.timings.items()))


if __name__ == "__main__":
    main()
