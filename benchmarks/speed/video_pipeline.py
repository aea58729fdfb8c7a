"""The video pipeline's cost per stage against detection alone (goal: the whole pipeline at most 1.15x detection).

On the shared clip with the YOLO11n-pose model, in one run: decode alone (read every frame), then `monocap video`'s
pipeline (`monocap.video_job.run_video`: load, detect, fit, write) cold (first fit in this process: JAX compilation,
or loading it from the persistent cache), then ``--repeats`` rounds of detection alone (load the model, decode,
detect, track the person: what `monocap detect` does, and what the pipeline does before its fit) and the warm
pipeline, one after the other. Timings on this shared 2-core machine move by 10-20% from run to run, so the table
shows each warm figure's fastest round (and the median), the ratio is taken between the fastest rounds, and per
round (each pipeline against the detection run just before it). Prints the table, the ratios and the fitted BVH's
reprojection RMSE.

Run: ``python benchmarks/speed/video_pipeline.py [--video V.mp4] [--model M.onnx] [--end N] [--threads T]
[--repeats R]``. A run on the default clip and model writes ``benchmarks/results/video_pipeline.json`` and its
table in docs/performance.md (``--no-publish``: neither).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
VIDEO = SHARED / "data" / "video" / "pose2sim_single_cam03.mp4"
MODEL = SHARED / "models" / "yolo11n-pose.onnx"


def _decode(video: Path, end: str | None) -> tuple[int, float]:
    from capture import open_video

    t0 = time.perf_counter()
    n = sum(1 for _ in open_video(video, end=end))
    return n, time.perf_counter() - t0


def _detect(video: Path, model_path: Path, threads: int | None, end: str | None) -> tuple[int, float]:
    from capture import detect_video, load_model, open_video

    t0 = time.perf_counter()
    model = load_model(str(model_path), threads=threads)  # as the pipeline does on every run
    track, _ = detect_video(open_video(video, end=end), model)
    return track.num_frames, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--video", type=Path, default=VIDEO)
    parser.add_argument("--model", type=Path, default=MODEL)
    parser.add_argument("--end", default=None, help="Stop before this frame (default: the whole clip).")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: all cores).")
    parser.add_argument("--repeats", type=int, default=3, help="Rounds of detection alone and warm pipeline.")
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    for p in (args.video, args.model):
        if not p.exists():
            raise SystemExit(f"{p} is absent (the shared material lives in ../shared beside the project)")

    from capture import load_model, open_video
    from monocap.video_job import VideoJob, run_video

    model = load_model(str(args.model), threads=args.threads)
    first = next(iter(open_video(args.video)))[1]
    model([first], [None])  # onnxruntime's first run allocates; not part of any stage
    frames, decode_s = _decode(args.video, args.end)
    detect_s: list[float] = []
    warm: list[tuple[float, object]] = []
    with tempfile.TemporaryDirectory() as tmp:

        def pipeline(label: str) -> tuple[float, object]:
            job = VideoJob(args.video, Path(tmp) / f"{label}.bvh", model=str(args.model), end=args.end,
                           threads=args.threads)  # fmt: skip
            t0 = time.perf_counter()
            outcome = run_video(job)
            return time.perf_counter() - t0, outcome

        cold = pipeline("cold")
        for _ in range(max(args.repeats, 1)):
            detect_s.append(_detect(args.video, args.model, args.threads, args.end)[1])
            warm.append(pipeline("warm"))

    print(f"{args.video.name}: {frames} frames {first.shape[1]}x{first.shape[0]}, model {args.model.name}")
    print(f"{'stage':28s} {'seconds':>8s} {'frames/s':>9s} {'median s':>9s}")

    table: list[dict[str, object]] = []

    def row(name: str, values: list[float], section: str = "") -> None:
        best = min(values)
        median = f"{statistics.median(values):9.2f}" if len(values) > 1 else ""
        print(f"{name:28s} {best:8.2f} {frames / best if best > 0 else float('inf'):9.1f} {median}")
        table.append({"stage": f"{section}{name.strip()}", "seconds": best, "median_s": statistics.median(values),
                      "rounds": len(values)})  # fmt: skip

    row("decode alone", [decode_s])
    row("detection alone (load+decode)", detect_s)
    for label, rounds in (("cold", [cold]), (f"warm, fastest of {len(warm)}", warm)):
        print(f"pipeline, {label}:")
        for key, name in (("load", "load model + skeleton"), ("detect", "decode + detect"), ("fit", "fit"),
                          ("write", "write BVH + sidecar")):  # fmt: skip
            row(f"  {name}", [o.timings[key] for _, o in rounds], f"pipeline ({label}): ")
        row("  whole pipeline", [total for total, _ in rounds], f"pipeline ({label}): ")
    best_detect, best_warm = min(detect_s), min(total for total, _ in warm)
    print(f"pipeline / detection alone: {best_warm / best_detect:.3f} warm, {cold[0] / best_detect:.3f} cold "
          f"(fastest rounds; medians: {statistics.median(t for t, _ in warm) / statistics.median(detect_s):.3f} "
          "warm; goal: at most 1.15)")  # fmt: skip
    # each round's pipeline against the detection run just before it (the machine's speed drifts over a minute:
    # neighbours share it)
    per_round = sorted(t / d for (t, _), d in zip(warm, detect_s, strict=True))
    print(f"per round (warm pipeline / the detection alone just before it): median {statistics.median(per_round):.3f}, "
          f"range {per_round[0]:.3f}-{per_round[-1]:.3f} over {len(per_round)} rounds")  # fmt: skip
    d = warm[-1][1].result.diagnostics
    how = "typical camera" if d.focal_typical else ("estimated" if d.focal_estimated else "given")
    print(
        f"fitted BVH: reprojection RMSE {d.rmse_px:.2f} px over {frames} frames, focal {d.focal_px:.0f} px "
        f"({how}), {100 * d.flagged_share:.1f}% of frames flagged"
    )
    stages = {k: min(o.result.diagnostics.timings[k] for _, o in warm) for k in d.timings}
    print("fit stages (warm, fastest round, s): " + ", ".join(f"{k} {v:.2f}" for k, v in stages.items()))
    if args.publish and args.video == VIDEO and args.model == MODEL and args.end is None:
        ratio, median_ratio = (
            best_warm / best_detect,
            statistics.median(t for t, _ in warm) / statistics.median(detect_s),
        )
        verdict = "met" if ratio <= 1.15 else "NOT met"
        fixed = ("load model + skeleton", "write BVH + sidecar")  # no per-frame rate: their cost is per clip
        rows = [[r["stage"], f"{r['seconds']:.2f}", "-" if str(r["stage"]).endswith(fixed) else
                 f"{frames / r['seconds']:.1f}", f"{r['median_s']:.2f}" if r["rounds"] > 1 else "-"]
                for r in table]  # fmt: skip
        headers = ["stage", "seconds (fastest)", "frames/s", "median s"]
        note = "\n".join([
            f"- {args.video.name}: {frames} frames {first.shape[1]}x{first.shape[0]}, {args.model.name}; "
            f"{len(warm)} rounds of detection alone and the warm pipeline, in turn.",
            f"- Warm pipeline / detection alone: **{ratio:.3f}x** between the fastest rounds, {median_ratio:.3f}x "
            f"between the medians, per round {statistics.median(per_round):.3f}x "
            f"({per_round[0]:.3f}-{per_round[-1]:.3f}); goal at most 1.15x: **{verdict}**.",
            "- Fit stages (warm, fastest round, s): " + ", ".join(f"{k} {v:.2f}" for k, v in stages.items()) + ".",
            f"- The fitted BVH: reprojection RMSE {d.rmse_px:.2f} px, focal {d.focal_px:.0f} px ({how}), "
            f"{100 * d.flagged_share:.1f}% of frames flagged.",
        ])  # fmt: skip
        results = {"frames": frames, "stages": table, "ratio_fastest": ratio, "ratio_medians": median_ratio,
                   "per_round": per_round, "fit_stages_s": stages, "rmse_px": d.rmse_px, "focal_px": d.focal_px,
                   "focal": how}  # fmt: skip
        run.publish("video_pipeline", "docs/performance.md", _report.markdown_table(headers, rows), results, note)


if __name__ == "__main__":
    main()
