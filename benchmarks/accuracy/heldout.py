"""Round trips of held-out motions on their own skeletons, with the learned prior and without it, side by side.

Motions: the files the prior never saw and no setting was chosen on (`solver.prior.data.split_files`'s test split):
CMU subject 7's trials (``../shared/data/mocap``) and every file of ``../shared/data/bvh`` that a COCO-17 joint map
reaches and that has at least ``--seconds`` of motion (other tools, other people; CMU subject 1's trial there is not
held out and is left out). Each: ``--seconds`` from a quarter second in, at most 30 fps, filmed at 1280x720 from
``--views`` azimuths (degrees; the camera known to the fit) under three noise settings: clean, realistic (2 px, 2%
dropout, torso occlusion) and detector (realistic plus 4 px of drift over 0.5 s), fitted with the defaults and with
``learned_prior_weight=0``.

Per setting: mean and worst MPJPE (mm; goals clean <= 15, realistic <= 25, detector <= 45, no case above twice its
goal), PA-MPJPE, the worst frame's root (mid-hip) error as a share of the camera distance (goal <= 5%), jitter
(10 m/s^3, WHAM/GVHMR) beside the truth's and foot sliding (mm per frame where the truth's feet move under 1 cm).

Run: ``python benchmarks/accuracy/heldout.py [--quick] [--settings clean,realistic,detector] [--set FIELD=VALUE]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

from _common import ROOT, film, fit_config, jsonable, parse_with_set, run_case, setting, table

import bvh

DATA = ROOT.parent / "shared" / "data"
GOALS = {"clean": 15.0, "realistic": 25.0, "detector": 45.0}
ROOT_GOAL = 0.05


def motions(seconds: float, quick: bool, split: str = "test") -> list[tuple[str, bvh.Motion]]:
    """The motions of ``split`` (held out: "test"; for choosing settings: "validation") that can be filmed: (name,
    motion) each."""
    import synthetic
    from solver.prior.data import split_files

    out = []
    for path in split_files(DATA)[split]:
        try:
            motion = bvh.load(path)
            synthetic.default_joint_map(motion)
        except Exception:  # not a human the rules map (an elephant), or a template without frames
            continue
        step = max(1, round(motion.fps / 30.0))
        skip = int(0.25 * motion.fps) + (1 if path.parent.name == "cmu_iclone" else 0)  # iClone files: a T-pose first
        stop = skip + round(seconds * motion.fps)
        if motion.num_frames < stop:
            continue
        out.append((path.relative_to(DATA).as_posix(), motion.slice(skip, stop, step)))
    return out[::4] if quick else out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="A quarter of the motions, one view.")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--views", default="0,60,135")
    parser.add_argument("--settings", default="clean,realistic,detector")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--split",
        choices=("test", "validation"),
        default="test",
        help="test: the held-out files (results); validation: CMU subject 6 (for choosing settings)",
    )
    parser.add_argument(
        "--prior-weights",
        default="default,0",
        help="the learned prior's weights to compare (default: the FitConfig default; 0: off)",
    )
    args, run = parse_with_set(parser, argv, __file__)
    views = [float(v) for v in args.views.split(",")][: 1 if args.quick else None]
    cases = motions(args.seconds, args.quick, args.split)
    print(f"{len(cases)} {args.split} motions x {len(views)} views; {time.strftime('%Y-%m-%d %H:%M')}, "
          f"load {os.getloadavg()[0]:.2f}", flush=True)  # fmt: skip
    base = fit_config()
    variants = {}
    for w in args.prior_weights.split(","):
        weight = base.learned_prior_weight if w == "default" else float(w)
        variants["no prior" if weight == 0 else f"prior {weight:g}"] = replace(base, learned_prior_weight=weight)
    results: dict[str, Any] = {}
    for name, motion in cases:
        for s in args.settings.split(","):
            for az in views:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cap = film(motion, name, az, setting(s).noise)
                line = f"{name:58s} {s:9s} {az:5.0f}"
                for label, config in variants.items():
                    r = run_case(cap, config=config)
                    results[f"{label}|{name}|{s}|{az:g}"] = r
                    line += f"  {label}: {r['mpjpe_mm']:6.1f} mm"
                print(line, flush=True)
    rows = []
    for s in args.settings.split(","):
        for label in variants:
            rs = [r for k, r in results.items() if k.startswith(f"{label}|") and k.split("|")[2] == s]
            mp = np.array([r["mpjpe_mm"] for r in rs])
            rows.append([s, label, float(np.mean(mp)), float(np.median(mp)), float(np.max(mp)),
                         int(np.sum(mp > 2 * GOALS[s])), float(np.mean([r["pa_mpjpe_mm"] for r in rs])),
                         100 * float(np.max([r["root_error_share_max"] for r in rs])),
                         float(np.mean([r["jitter"] for r in rs])), float(np.mean([r["truth_jitter"] for r in rs])),
                         float(np.nanmean([r["foot_sliding_mm"] for r in rs])), GOALS[s]])  # fmt: skip
    heads = ["setting", "fit", "MPJPE mean", "median", "worst", "> 2x goal", "PA-MPJPE", "root max %",
             "jitter", "truth jitter", "foot slide", "goal"]  # fmt: skip
    print(table(heads, rows, markdown=False))
    if args.json:
        args.json.write_text(json.dumps(jsonable(results), indent=1))
    default = args.seconds == 5.0 and args.views == "0,60,135" and args.settings == "clean,realistic,detector"
    default = default and args.split == "test"  # the validation split chooses settings: never the published table
    if args.publish and default and not args.quick and not args.set:
        note = f"{len(cases)} held-out motions x {len(views)} views (azimuths {args.views}), {args.seconds:g} s each."
        run.publish("heldout", "docs/accuracy.md", table(heads, rows, markdown=True), results, note)


if __name__ == "__main__":
    main()
