"""`monocap batch` against one `monocap video` after another, on the same synthetic clips, in one run.

Goals (issue 29): 8 clips through ``monocap batch --workers 2`` on this 2-core machine take at most 0.6x the time of
8 sequential ``monocap video`` runs; the engine's overhead per clip (scheduling and transfer: the time from sending
a clip to a worker to receiving its result, less the worker's own time on it, from summary.json) under 5% of a
clip's time; each worker's memory flat over the batch (its resident memory after each clip, from summary.json:
a worker's first clips load what it keeps, the pose model's sessions and the solver's compiled programs, for the
shapes they meet; "flat" is then no growth over the second half of its clips, at most 5%, with the growth from the
first clip printed beside it; ``--clips 16`` gives each worker a longer series).

Both sides run as a user runs them: whole processes (``python -m monocap ...``), the batch's time including Ray's
start and its workers' start-up. Both start from the same persistent cache (a new temporary ``MONOCAP_CACHE_DIR``,
warmed before timing by one untimed ``monocap video`` with the solver on two CPU devices, as a lone run uses, and
one on one device, as each batch worker uses), so neither side compiles. The clips: built-in motions from several
azimuths (``monocap synth``, ``--frames`` frames of ``--size``), all the same length so that one warm-up covers
every compiled shape. Prints the date, the machine's load, the package versions, the timings and the ratios, and
whether every batch BVH is byte for byte the lone run's.

Run: ``python benchmarks/batch.py [--clips 8] [--frames 60] [--size 320x240] [--workers 2] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

MOTIONS = ("walk", "jumping_jacks", "golf_swing", "squat", "arm_raises", "turn")
AZIMUTHS = (0, 45, 90, 30)
PACKAGES = ("monocap", "ray", "jax", "jaxlib", "optimistix", "onnxruntime", "numpy", "opencv-contrib-python-headless")
RATIO_GOAL = 0.6
OVERHEAD_GOAL = 0.05
MEMORY_GROWTH_GOAL = 0.05  # "flat": at most 5% more resident memory after the last clip than after the first


def _monocap(*args: object, env: dict[str, str], quiet: bool = True) -> float:
    """Run ``python -m monocap ARGS`` (a whole process); its wall time in seconds. Exits on a failure."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "monocap", *map(str, args)], env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"monocap {' '.join(map(str, args))} failed ({done.returncode}):\n{done.stderr}")
    if not quiet:
        print(done.stdout.strip())
    return seconds


def _versions() -> str:
    found = []
    for name in PACKAGES:
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            found.append(f"{name} -")
    return ", ".join(found)


def _load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=8)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", type=Path, default=None, help="Work in this (new) folder and keep it.")
    args = parser.parse_args()

    work = args.keep or Path(tempfile.mkdtemp(prefix="monocap-batch-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MONOCAP_CACHE_DIR": str(work / "cache")}
    env.pop("MONOCAP_CPU_DEVICES", None)
    print(f"{time.strftime('%Y-%m-%d %H:%M')}; {platform.machine()}, {os.cpu_count()} CPUs, load {_load()}")
    print(f"python {platform.python_version()}; {_versions()}")
    try:
        clips = []
        for i in range(args.clips):
            motion, azimuth = MOTIONS[i % len(MOTIONS)], AZIMUTHS[(i // len(MOTIONS)) % len(AZIMUTHS)]
            folder = work / "clips" / f"{i:02d}_{motion}_az{azimuth}"
            _monocap("synth", "--motion", motion, "--azimuth", azimuth, "--frames", args.frames, "--size",
                     args.size, "--seed", i, "-o", folder, env=env)  # fmt: skip
            clips.append(folder / "video.mp4")
        print(f"{len(clips)} clips of {args.frames} frames, {args.size}, built-in motions")

        warm = work / "warm"
        t_cold = _monocap("video", clips[0], "-o", warm / "two.bvh", env=env)
        _monocap("video", clips[0], "-o", warm / "one.bvh", env={**env, "MONOCAP_CPU_DEVICES": "1"})
        print(f"warm-up (untimed in the comparison): first monocap video in a new cache {t_cold:.1f} s")

        print(f"load before the timed runs: {_load()}")
        lone = []
        for clip in clips:
            name = clip.parent.name
            lone.append(_monocap("video", clip, "-o", work / "lone" / f"{name}.bvh", env=env))
        sequential = sum(lone)
        videos = str(work / "clips" / "*" / "video.mp4")  # a glob, as a user passes one (not the keypoint files)
        t_batch = _monocap("batch", videos, "-o", work / "batch", "--workers", args.workers, env=env, quiet=False)
        print(f"load after the timed runs: {_load()}")

        summary = json.loads((work / "batch" / "summary.json").read_text())
        rows = summary["clips"]
        same = sum(
            (work / "batch" / row["output"]).read_bytes()
            == (work / "lone" / f"{Path(row['input']).parent.name}.bvh").read_bytes()
            for row in rows
            if row["status"] == "done"
        )
        clip_s = [row["seconds"] for row in rows]
        overhead = [row["overhead_s"] for row in rows]
        by_worker: dict[int, list[float]] = {}
        for row in rows:
            by_worker.setdefault(row["worker"]["pid"], []).append(row["worker_rss_mb"])

        ratio = t_batch / sequential
        share = statistics.mean(overhead) / statistics.mean(clip_s)
        print()
        verdict = {True: "met", False: "NOT met"}
        lone_text = f"median {statistics.median(lone):.1f} s, min {min(lone):.1f}, max {max(lone):.1f}"
        print(f"sequential monocap video x{len(clips)}: {sequential:.1f} s (per clip: {lone_text})")
        firsts = ", ".join(f"{s:.2f}" for s in _firsts(rows))
        print(
            f"monocap batch --workers {args.workers}: {t_batch:.1f} s, the whole process (Ray and its workers "
            f"started in it); clips on the workers: median {statistics.median(clip_s):.2f} s, the first of each "
            f"worker {firsts} s"
        )
        print(f"batch / sequential: {ratio:.2f}x (goal <= {RATIO_GOAL}x): {verdict[ratio <= RATIO_GOAL]}")
        print(
            f"engine overhead per clip: mean {1000 * statistics.mean(overhead):.1f} ms, max "
            f"{1000 * max(overhead):.1f} ms = {100 * share:.2f}% of a clip's mean {statistics.mean(clip_s):.2f} s on "
            f"its worker (goal < {100 * OVERHEAD_GOAL:.0f}%): {verdict[share < OVERHEAD_GOAL]}"
        )
        growth = []
        for pid, rss in by_worker.items():
            half = rss[(len(rss) - 1) // 2]
            grew, later = (rss[-1] - rss[0]) / rss[0], (rss[-1] - half) / half
            growth.append(later)
            print(f"worker {pid}: resident memory after each of its {len(rss)} clips "
                  f"{', '.join(f'{r:.0f}' for r in rss)} MB ({100 * grew:+.1f}% first to last, "
                  f"{100 * later:+.1f}% over its second half)")  # fmt: skip
        flat = max(growth) <= MEMORY_GROWTH_GOAL
        print(f"memory per worker flat (at most +{100 * MEMORY_GROWTH_GOAL:.0f}% over each worker's second half of "
              f"clips, once its first clips have loaded what they load once): {verdict[flat]}")  # fmt: skip
        print(f"batch BVHs byte for byte the lone runs': {same} of {len(rows)}")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


def _firsts(rows: list[dict]) -> list[float]:
    """Each worker's first clip's time (it loads the model and the compiled solver)."""
    seen: dict[int, float] = {}
    for row in rows:
        seen.setdefault(row["worker"]["pid"], row["seconds"])
    return list(seen.values())


if __name__ == "__main__":
    main()
