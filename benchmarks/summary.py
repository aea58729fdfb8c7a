"""The README's "What to expect" table, from the benchmarks' last results (``benchmarks/results/*.json``).

Runs nothing itself: each row is one figure of a benchmark's last full run, linked to the docs page that shows the
whole table and to the command that measures it; a benchmark that has not run yet shows its command instead. Run it
after the benchmarks: ``python benchmarks/summary.py`` (``--no-publish`` prints the table only).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/: the shared helpers

import _report


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def roundtrip(r: dict[str, Any], setting: str) -> str:
    row = next(s for s in r["summary"] if s["setting"] == setting)
    return f"{row['mpjpe_mm']:.1f} mm MPJPE, {row['pa_mpjpe_mm']:.1f} mm PA-MPJPE (goal {row['goal_mm']:.0f})"


def heldout(r: dict[str, Any], setting: str) -> str:
    # keys: "<fit>|<motion>|<setting>|<azimuth>", the fit "prior <weight>" or "no prior"
    prior = [v["mpjpe_mm"] for k, v in r.items() if k.startswith("prior") and k.split("|")[2] == setting]
    bare = [v["mpjpe_mm"] for k, v in r.items() if k.startswith("no prior|") and k.split("|")[2] == setting]
    return f"{_mean(prior):.1f} mm MPJPE ({_mean(bare):.1f} without the learned prior)"


def real_clip(r: dict[str, Any]) -> str:
    s = r["proportions measured, camera estimated"]  # `monocap video`'s default fit
    return f"{s['pa_mpjpe_mm']:.1f} mm PA-MPJPE, camera estimated (MediaPipe BlazePose: 109.5)"


def solver_speed(r: dict[str, Any]) -> str:
    f = r["fit"]
    return (
        f"{f['fps']:.0f} frames/s steady ({r['speedup']:.1f}x a per-frame SciPy fit), {f['compile_s']:.0f} s "
        "cold compile"
    )


def video_pipeline(r: dict[str, Any]) -> str:
    fit = next(s["seconds"] for s in r["stages"] if str(s["stage"]).startswith("pipeline (warm") and
               str(s["stage"]).endswith(": fit"))  # fmt: skip
    return f"{r['ratio_fastest']:.2f}x detection alone; the fit {fit:.2f} s for {r.get('frames', 100)} frames"


def bvh_io(r: dict[str, Any]) -> str:
    case = next(c for c in r["cases"] if c["case"].startswith("load 01_01.bvh"))
    ours, pybvh, bvhio = case["ms"]["monocap bvh"], case["ms"]["pybvh"], case["ms"]["bvhio"]
    return f"{ours:.0f} ms ({pybvh / ours:.1f}x faster than pybvh, {bvhio / ours:.0f}x bvhio)"


def batch(r: dict[str, Any]) -> str:
    clips, workers = r.get("clips", 8), r.get("workers", 2)
    return f"{r['ratio']:.2f}x the time of one `monocap video` after another ({clips} clips, {workers} workers)"


# (what, results file, docs page and section, the figure from the results)
ROWS: list[tuple[str, str, str, Callable[[Any], str]]] = [
    ("Synthetic round trip, realistic noise, camera known", "roundtrip", "docs/accuracy.md#the-solver-round-trip",
     lambda r: roundtrip(r, "realistic")),
    ("Synthetic round trip, clean", "roundtrip", "docs/accuracy.md#the-solver-round-trip",
     lambda r: roundtrip(r, "clean")),
    ("Held-out motions, detector-like noise", "heldout",
     "docs/accuracy.md#held-out-motions-with-the-learned-prior-and-without-it", lambda r: heldout(r, "detector")),
    ("A real clip (YOLO11n-pose) against its 3D reference", "real_clip",
     "docs/accuracy.md#a-real-clip-against-its-3d-reference", real_clip),
    ("Solver speed, 1,000 frames, CPU", "solver_speed", "docs/performance.md#the-solver", solver_speed),
    ("`monocap video` on a 100-frame clip (YOLO11n-pose)", "video_pipeline", "docs/performance.md#the-video-pipeline",
     video_pipeline),
    ("Many clips: `monocap batch`", "batch", "docs/performance.md#many-clips-monocap-batch", batch),
    ("Loading a 2,752-frame CMU BVH", "bvh_io", "docs/performance.md#bvh-reading-and-writing", bvh_io),
]  # fmt: skip


def rows() -> list[list[str]]:
    """The table's rows (``what``, the figure with its date, the page, the command); README-relative links."""
    out = []
    for what, name, page, figure in ROWS:
        path = _report.RESULTS / f"{name}.json"
        page_link = f"[{page.split('#')[0].removeprefix('docs/')}]({page})"
        if path.is_file():
            data = json.loads(path.read_text())
            try:
                value = f"{figure(data['results'])} ({data['run']['date'][:10]})"
            except (KeyError, StopIteration, TypeError, ZeroDivisionError):  # a case its last run left out
                value = "not in the last run"
            command = f"`{data['command']}`"
        else:
            script = next((p for p in Path(_report.ROOT, "benchmarks").glob(f"*/{name}.py")), None)
            command = f"`python {_report.relative(script)}`" if script else "-"
            value = "not yet measured"
        out.append([what, value, page_link, command])
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    run = _report.Run(__file__, argv)
    table = _report.markdown_table(["", "current figure", "the whole table", "measured by"], rows())
    print(table)
    if args.publish:
        note = "Each figure is its benchmark's last full run on the project's shared 2-core CPU machine."
        run.publish("expect", "README.md", table, {"rows": rows()}, note)


if __name__ == "__main__":
    main()
