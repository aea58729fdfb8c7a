"""Several people in one video, measured on truth: synthetic captures of two people crossing in front of each other
(`monocap synth --motion A,B`: `synthetic.people`), converted as ``monocap video --people all`` converts them
(the built-in marker model finds every body, the tracker follows them, the fits share one camera), against the
same people filmed alone by the same camera (a one-person render each, converted by ``monocap video``).

Cases (1280x720, 30 fps, 4 s; the scene's camera at azimuth 30 degrees, see `synthetic.people`): two walkers in
lanes 1.5 m apart crossing halfway (the far one hidden for about a third of a second); a walker crossing in front of
a person doing jumping jacks; with ``--all`` also three walkers, and two people side by side (no crossing). Each
with the camera estimated (as a user's run: focal and world from the person with the most evidence, the others
fitted in that camera) and with the capture's calibrated camera given.

Measured (on the 17 keypoints' 3D points, mm; the people matched to the truth by their 2D keypoints):
- identity switches: per frame the tracked people are matched to the truth people (most keypoints within 3 px of
  a truth's visible marker, one to one); a switch is a truth person's match changing from one identity to another
  (frames where it is unmatched are skipped); also the share of frames each truth person is matched;
- MPJPE per person, measured as the same person's one-person fit ("alone") is: camera given, no alignment (the
  truth's world); camera estimated, after a rigid alignment (rotation and translation, no scale) of that person
  alone; goal: within 1.2x of alone. Also, camera estimated, "scene": after ONE rigid alignment of everyone
  together, so that where the people stand relative to each other counts too (a focal length a few percent off
  moves everyone in depth by as much, which no rigid alignment of the whole scene undoes, and which a person's
  own alignment does; the distance error below measures that part);
- distance between two people (mid-hips, 3D): the mean over frames of |fitted - true| / true (of three people, the
  worst pair); goal: within 5%;
- floor: each person's median over frames of their lowest ankle's height against the truth's (mm; in one world
  the feet of everyone stand on one floor).

A real two-person clip: there is none in ../shared/data/video (only one person, pose2sim_single_cam03.mp4), so the
real-clip goal is not measured here.

Run: ``python benchmarks/accuracy/people.py [--all] [--frames N] [--json out.json] [--no-publish]`` (``--all`` at
the default 120 frames publishes its table into docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
from _common import fmt, jsonable, table

import synthetic
from monocap.fit_setup import FitSetup
from monocap.people import PeopleJob, run_people
from monocap.video_job import VideoJob, run_video

MATCH_PX = 3.0  # a tracked keypoint within this of a truth marker counts for that truth person
GOAL_MPJPE_RATIO = 1.2
GOAL_DISTANCE = 0.05
CASES = {
    "two walkers crossing": ("cross", ["walk", "walk"]),
    "walker passing jumping jacks": ("cross", ["walk", "jumping_jacks"]),
}
MORE_CASES = {
    "three walkers crossing": ("cross", ["walk", "walk", "walk"]),
    "two side by side": ("apart", ["walk", "squat"]),
}


def header() -> str:
    versions = ", ".join(
        f"{n} {metadata.version(n)}" for n in ("numpy", "jax", "onnxruntime", "opencv-contrib-python-headless")
    )
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"{time.strftime('%Y-%m-%d %H:%M')}; load average {load}; {os.cpu_count()} CPUs ({platform.machine()}); "
            f"python {sys.version.split()[0]}, {versions}")  # fmt: skip


def votes(track_xy: np.ndarray, truth: dict) -> np.ndarray:
    """``[frames]`` keypoints of a tracked person within `MATCH_PX` of a truth person's visible markers."""
    d = np.linalg.norm(track_xy - truth["keypoints_clean"], axis=-1)
    return np.sum(truth["marker_visible"] & (d < MATCH_PX), axis=1)


def identity(people: list, truths: list[dict]) -> tuple[int, list[float], dict[int, int]]:
    """``(identity switches, share of frames each truth person is matched, tracked id -> truth index)``."""
    from scipy.optimize import linear_sum_assignment

    v = np.array([[votes(p.track.xy, t) for t in truths] for p in people])  # [tracked, truth, frames]
    frames = v.shape[2]
    matched = np.full((len(truths), frames), -1)
    for f in range(frames):
        rows, cols = linear_sum_assignment(-v[:, :, f])
        for r, c in zip(rows, cols, strict=True):
            if v[r, c, f] > 0:
                matched[c, f] = people[r].id
    switches = 0
    for seq in matched:
        ids = seq[seq >= 0]
        switches += int(np.sum(ids[1:] != ids[:-1]))
    overall = v.sum(axis=2)
    rows, cols = linear_sum_assignment(-overall)
    mapping = {people[r].id: int(c) for r, c in zip(rows, cols, strict=True)}
    return switches, [float(np.mean(m >= 0)) for m in matched], mapping


def rigid(pred: list[np.ndarray], truth: list[np.ndarray]) -> list[np.ndarray]:
    """``pred`` (a list of ``[F, K, 3]``) moved by ONE rotation and translation fitting ``truth`` over all."""
    p, t = np.concatenate([a.reshape(-1, 3) for a in pred]), np.concatenate([a.reshape(-1, 3) for a in truth])
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(t), axis=1)
    mp, mt = p[ok].mean(axis=0), t[ok].mean(axis=0)
    u, _, vt = np.linalg.svd((t[ok] - mt).T @ (p[ok] - mp))
    rot = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0]) @ vt
    return [(a - mp) @ rot.T + mt for a in pred]


def mid_hips(points: np.ndarray, layout: Any) -> np.ndarray:
    return points[:, [layout.index("left_hip"), layout.index("right_hip")]].mean(axis=1)


def lowest_ankle(points: np.ndarray, layout: Any) -> float:
    ankles = points[:, [layout.index("left_ankle"), layout.index("right_ankle")], 1]
    return float(np.median(np.nanmin(ankles, axis=1)))


def run_case(name: str, scene: str, motions: list[str], frames: int, work: Path) -> list[dict[str, Any]]:
    from synthetic.people import make_people_capture
    from synthetic.people_files import write_people_capture

    ms = [synthetic.builtin_motion(m, duration=frames / 30.0, fps=30.0, seed=i).slice(0, frames)
          for i, m in enumerate(motions)]  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", synthetic.SyntheticWarning)
        cap = make_people_capture(
            ms,
            names=motions,
            scene=scene,
            placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=1280, height=720),
        )
    folder = work / name.replace(" ", "_")
    write_people_capture(cap, folder)
    truths = [dict(np.load(folder / f"truth_joints_{i}.npz")) for i in range(1, len(ms) + 1)]
    layout = cap.people[0].layout
    truth_pts = [synthetic.keypoint_positions(p.motion, p.joint_map) * 1000.0 for p in cap.people]
    alone: dict[tuple[int, bool], np.ndarray] = {}
    for i, person in enumerate(cap.people):
        sub = work / f"{folder.name}_alone_{i + 1}"
        synthetic.write_capture(person, sub)
        for known in (False, True):
            # the built-in lengths, as the people fit has them (and the render's person is the built-in skeleton)
            setup = FitSetup(camera=sub / "camera.json" if known else None, fit_proportions=False)
            job = VideoJob(sub / "video.mp4", sub / f"fit_{known}.bvh", model="markers", setup=setup)
            res = run_video(job).result
            alone[i, known] = synthetic.keypoint_positions(res.motion, person.joint_map) * 1000.0
    rows = []
    for known in (False, True):
        out = work / f"{folder.name}_out_{known}"
        setup = FitSetup(camera=folder / "camera.json" if known else None)
        t0 = time.perf_counter()
        outcome = run_people(PeopleJob(folder / "video.mp4", out, "all", model="markers", setup=setup))
        seconds = time.perf_counter() - t0
        switches, coverage, mapping = identity(list(outcome.people), truths)
        pred = {
            mapping[p.id]: synthetic.keypoint_positions(
                outcome.results[p.id].motion, cap.people[mapping[p.id]].joint_map
            )
            * 1000.0
            for p in outcome.people
            if p.id in mapping
        }
        order = sorted(pred)
        if known:
            aligned = each = [pred[i] for i in order]
            alone_aligned = [alone[i, True] for i in order]
        else:
            aligned = rigid([pred[i] for i in order], [truth_pts[i] for i in order])
            each = [rigid([pred[i]], [truth_pts[i]])[0] for i in order]
            alone_aligned = [rigid([alone[i, False]], [truth_pts[i]])[0] for i in order]
        mpjpe = [synthetic.mpjpe(a, truth_pts[i]) for a, i in zip(each, order, strict=True)]
        scene_mpjpe = [synthetic.mpjpe(a, truth_pts[i]) for a, i in zip(aligned, order, strict=True)]
        solo = [synthetic.mpjpe(a, truth_pts[i]) for a, i in zip(alone_aligned, order, strict=True)]
        errors = []  # every pair of people
        for x in range(len(order)):
            for y in range(x + 1, len(order)):
                a, b = order[x], order[y]
                d_true = np.linalg.norm(mid_hips(truth_pts[a], layout) - mid_hips(truth_pts[b], layout), axis=-1)
                d_fit = np.linalg.norm(mid_hips(aligned[x], layout) - mid_hips(aligned[y], layout), axis=-1)
                errors.append(float(np.nanmean(np.abs(d_fit - d_true) / d_true)))
        dist_err = max(errors, default=float("nan"))
        floor = [
            lowest_ankle(a, layout) - lowest_ankle(truth_pts[i], layout) for a, i in zip(aligned, order, strict=True)
        ]
        rows.append({
            "case": name, "camera": "given" if known else "estimated", "people_tracked": len(outcome.people),
            "switches": switches, "coverage": coverage, "mpjpe_mm": mpjpe, "scene_mpjpe_mm": scene_mpjpe,
            "alone_mpjpe_mm": solo,
            "ratio": [m / s for m, s in zip(mpjpe, solo, strict=True)], "distance_error": dist_err,
            "floor_mm": floor, "camera_from": outcome.camera_from,
            "focal_px": outcome.results[outcome.camera_from].camera.fx, "true_focal_px": cap.camera.fx,
            "seconds": seconds,
        })  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--all", action="store_true", help="also three walkers and two side by side")
    parser.add_argument("--frames", type=int, default=120, help="frames per capture (30 fps)")
    parser.add_argument("--json", type=Path, help="write every figure to this JSON file")
    parser.add_argument("--work", type=Path, help="keep the captures and outputs in this folder")
    _report.add_publish_option(parser)
    args = parser.parse_args()
    run = _report.Run(__file__, sys.argv[1:])
    print(f"several people on synthetic truth; {header()}")
    work = args.work or Path(tempfile.mkdtemp(prefix="monocap-people-"))
    cases = {**CASES, **(MORE_CASES if args.all else {})}
    rows = []
    try:
        for name, (scene, motions) in cases.items():
            rows += run_case(name, scene, motions, args.frames, work)
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    heads = ["case", "camera", "tracked", "switches", "matched", "MPJPE mm", "alone mm", "ratio", "scene mm"]
    heads += ["dist err", "floor mm", "focal", "true focal", "s"]

    def joined(values: list[float], spec: str) -> str:
        return " ".join(format(v, spec) for v in values)

    body = [
        [r["case"], r["camera"], f"{r['people_tracked']}/{len(r['coverage'])}", r["switches"]]
        + [joined(r["coverage"], ".2f"), joined(r["mpjpe_mm"], ".1f"), joined(r["alone_mpjpe_mm"], ".1f")]
        + [joined(r["ratio"], ".2f"), joined(r["scene_mpjpe_mm"], ".1f"), f"{100 * r['distance_error']:.1f}%"]
        + [joined(r["floor_mm"], "+.0f"), r["focal_px"], r["true_focal_px"], r["seconds"]]
        for r in rows
    ]
    print(table(heads, body, markdown=False))
    switches_ok = all(r["switches"] == 0 and r["people_tracked"] == len(r["coverage"]) for r in rows)
    ratio_ok = all(max(r["ratio"]) <= GOAL_MPJPE_RATIO for r in rows)
    dist_ok = all(r["distance_error"] <= GOAL_DISTANCE for r in rows if np.isfinite(r["distance_error"]))
    goals = (
        f"goals: everyone tracked, no identity switch {fmt(switches_ok)}; per-person MPJPE within "
        f"{GOAL_MPJPE_RATIO}x of alone {fmt(ratio_ok)}; distance within {GOAL_DISTANCE:.0%} {fmt(dist_ok)}; a real "
        "two-person clip: none in ../shared (not measured)"
    )
    print(goals)
    if args.publish and args.all and args.frames == 120:
        run.publish("people", "docs/accuracy.md", table(heads, body, markdown=True) + f"\n\n{goals}.", {"rows": rows})
    if args.json:
        args.json.write_text(json.dumps(jsonable({"header": header(), "rows": rows}), indent=2))


if __name__ == "__main__":
    main()
