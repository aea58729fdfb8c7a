"""Solver speed: `solver.fit` against a plain per-frame scipy baseline of the same objective, in one run.

The capture: 1,000 frames of the built-in walk at 30 fps on the default skeleton, walked on a treadmill (its
forward travel, 28 m over 1,000 frames, removed from the root's position channels so that the camera stays at the
usual 4-5 m instead of 27-46 m), COCO-17, 1280x720, azimuth 45, realistic noise (2 px Gaussian per axis, 2%
dropout, torso occlusion), camera known.

- ``solver.fit``: the first call runs in a fresh, empty persistent cache (a temporary ``MONOCAP_CACHE_DIR``), so
  it compiles; then two more calls; steady = the faster of those two; compile = first call - steady.
- Baseline (BLAS held to one thread while it runs: with JAX's thread pool alive, two OpenBLAS threads made scipy's
  small SVDs, its trf steps, about 20x slower on this 2-core machine, 0.5 ms -> 20-80 ms for 100x60): per frame,
  ``scipy.optimize.least_squares`` (trf) on ``solver.objective.Objective(model, FitConfig()).residuals`` of that
  frame, with a jitted ``jax.jacfwd`` Jacobian, the same observations (`solver.observations.prepare`: the fit's
  cleaned, low-passed, noise-weighed keypoints; the learned prior's directions, `solver.prior_term`), warm-started
  from the previous frame's solution and pulled toward it with the tracking weight (``velocity_weight``); the root
  rotation is re-anchored after each frame as the solver does. Its first frame starts at the TRUE pose (an advantage the
  solver does not get). It runs on the first ``--baseline-frames`` frames (frames/s is per frame); both MPJPEs are
  also given on that subset.
- Second process: this script is run twice as a child (``--child``: import, make a short capture, fit it) with one
  new temporary cache: first run cold, second warm; the time is from process start to the end of the fit.

Goals: >= 500 frames/s steady, >= 10x the baseline's frames/s at equal or better MPJPE, cold compile < 20 s,
second process < 5 s to its first fitted frame. MPJPE: mm on the keypoints' 3D points, no alignment.

Both this process and the children call `solver.configure()` first, as the `monocap` command line does (the
persistent cache, the CPU as two JAX devices, BLAS on one thread), so that the fits run as in a user's process.

Run: ``python benchmarks/speed/solver_speed.py [--frames 1000] [--baseline-frames 200] [--set FIELD=VALUE]
[--markdown] [--json out.json]`` (``--set``: a `solver.FitConfig` field for every fit, the children's too;
repeatable). A full run without ``--set`` writes ``benchmarks/results/solver_speed.json`` and its tables in
docs/performance.md (``--no-publish``: neither).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")  # before JAX is imported (below, through bvh)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers

import _report
import numpy as np
from _common import add_set_option, fit_config, fmt, jsonable, set_config, setting, table, told

import bvh
import synthetic

_STARTED = time.perf_counter()  # the child's clock starts once the light imports are done
GOAL_FPS = 500.0
GOAL_SPEEDUP = 10.0
GOAL_COMPILE_S = 20.0
GOAL_SECOND_PROCESS_S = 5.0


def _treadmill(motion: bvh.Motion) -> bvh.Motion:
    """``motion`` with the straight-line drift of its root's horizontal position channels (x and z) removed."""
    sk = motion.skeleton
    root = sk.roots[0]
    values = np.array(motion.values)
    t = np.arange(motion.num_frames, dtype=np.float64)
    for axis in ("Xposition", "Zposition"):
        if axis in sk.channels[root]:
            c = sk.channel_start[root] + sk.channels[root].index(axis)
            slope, icpt = np.polyfit(t, values[:, c], 1)
            values[:, c] -= slope * t + icpt - values[0, c]
    return bvh.Motion(sk, motion.frame_time, values)


def _capture(frames: int) -> synthetic.SyntheticCapture:
    motion = _treadmill(synthetic.builtin_motion("walk", duration=frames / 30.0, fps=30.0))
    return synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=45.0), noise=setting("realistic").noise, name="walk"
    )


def _mpjpe_mm(motion: bvh.Motion, cap: synthetic.SyntheticCapture, frames: int | None = None) -> float:
    pred = synthetic.keypoint_positions(motion, cap.joint_map)[:frames]
    return 1000.0 * synthetic.mpjpe(pred, cap.points_world[: pred.shape[0]])


def _baseline(cap: synthetic.SyntheticCapture, frames: int) -> dict[str, Any]:
    """The per-frame scipy baseline on the first ``frames`` frames (see the module docstring)."""
    import jax
    import jax.numpy as jnp
    from scipy.optimize import least_squares

    import solver
    from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle
    from solver.objective import FrameData, Objective, Observed, camera_arrays
    from solver.observations import prepare
    from solver.prior_term import prior_directions, slow_error_px, slow_gain

    config = told(cap, solver.FitConfig())
    track, truth = cap.noisy.slice(0, frames), cap.motion.slice(0, frames)
    skeleton = truth.skeleton
    model = solver.build_model(skeleton, track.layout)
    obj = Objective(model, config)
    prep = prepare(track, model, config)  # what the fit fits: the track cleaned, low-passed, weighed
    xy = prep.xy.astype(np.float32)
    w = prep.w_track.astype(np.float32)
    gain = slow_gain(prep.noise_px, slow_error_px(prep.fit_xy, prep.cleaned.weight, config))
    dirs, dir_w = prior_directions(obj, track, prep.fit_xy, prep.cleaned.weight, cap.camera, config, gain)
    dirs, dir_w = dirs.astype(np.float32), np.where(prep.usable[:, None], dir_w, 0.0).astype(np.float32)
    cam = camera_arrays(cap.camera)
    pull = jnp.full(obj.dim, np.sqrt(config.velocity_weight), jnp.float32)

    fun = jax.jit(lambda x, d: obj.residuals(x, (d, cam)))
    jac = jax.jit(jax.jacfwd(lambda x, d: obj.residuals(x, (d, cam))))

    # first frame: the true pose (root position and rotation, free joints' local rotations)
    pos, rot = truth.slice(0, 1).world_transforms()
    local = truth.slice(0, 1).local_rotations()[0]
    anchor = rot[0, model.root]
    x = np.zeros(obj.dim)
    x[:3] = pos[0, model.root]
    x[6:] = matrix_to_axis_angle(local[model.free]).reshape(-1)

    def frame_data(t: int, target: np.ndarray, anchor: np.ndarray) -> FrameData:
        return FrameData(
            Observed(jnp.asarray(xy[t]), jnp.asarray(w[t]), jnp.asarray(dirs[t]), jnp.asarray(dir_w[t])),
            jnp.asarray(anchor, jnp.float32),
            jnp.asarray(target, jnp.float32),
            pull,
        )

    t0 = time.perf_counter()
    d = frame_data(0, x, anchor)
    np.asarray(fun(x, d))
    np.asarray(jac(x, d))
    compile_s = time.perf_counter() - t0

    xs, anchors, nfev = np.zeros((frames, obj.dim)), np.zeros((frames, 3, 3)), 0
    t0 = time.perf_counter()
    for t in range(frames):
        d = frame_data(t, x, anchor)
        sol = least_squares(
            lambda v, d=d: np.asarray(fun(v, d), dtype=np.float64),
            x,
            jac=lambda v, d=d: np.asarray(jac(v, d), dtype=np.float64),
            method="trf",
        )
        nfev += sol.nfev
        x = sol.x.copy()
        anchor = np.asarray(axis_angle_to_matrix(x[3:6])) @ anchor
        x[3:6] = 0.0
        xs[t], anchors[t] = x, anchor
    seconds = time.perf_counter() - t0

    rotations = np.broadcast_to(np.eye(3), (frames, skeleton.num_joints, 3, 3)).copy()
    rotations[:, model.root] = anchors
    rotations[:, model.free] = axis_angle_to_matrix(xs[:, 6:].reshape(frames, -1, 3))
    motion = bvh.Motion.from_rotations(skeleton, xs[:, :3], rotations, truth.frame_time)
    return {
        "frames": frames,
        "seconds": seconds,
        "fps": frames / seconds,
        "compile_s": compile_s,
        "mpjpe_mm": _mpjpe_mm(motion, cap, frames),
        "mean_evaluations": nfev / frames,
    }


def _child(frames: int, started: float) -> None:
    """Import, make a short capture, fit it; print one JSON line of where the time went (seconds)."""
    import jax  # noqa: F401 - imported here to time it apart from the fit

    import solver

    solver.configure()  # as the command line does: the persistent cache, two CPU devices, one BLAS thread
    imported = time.perf_counter()
    cap = _capture(frames)
    t0 = time.perf_counter()
    res = solver.fit(cap.noisy, cap.motion.skeleton, camera=cap.camera, config=told(cap, fit_config()))
    done = time.perf_counter()
    stages = {"imports": imported - started, "capture": t0 - imported, "fit": done - t0}
    print(json.dumps({**stages, **{f"fit.{k}": v for k, v in res.diagnostics.timings.items()}}), flush=True)


def _second_process(frames: int, overrides: list[str]) -> list[dict[str, float]]:
    """Two child processes sharing one new cache directory (cold, then warm): wall seconds and their stages."""
    out = []
    with tempfile.TemporaryDirectory(prefix="monocap-cache-") as cache:
        env = {**os.environ, "MONOCAP_CACHE_DIR": cache, "JAX_PLATFORMS": "cpu"}
        for _ in range(2):
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, os.path.abspath(__file__), "--child", "--frames", str(frames)]
                + [f"--set={pair}" for pair in overrides],
                env=env,
                check=True,
                stdout=subprocess.PIPE,
                text=True,
            )
            wall = time.perf_counter() - t0
            out.append({"wall": wall, **json.loads(proc.stdout.strip().splitlines()[-1])})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--baseline-frames", type=int, default=200)
    parser.add_argument("--child-frames", type=int, default=60, help="frames of the second-process fit")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--json", help="also write the numbers to this JSON file")
    add_set_option(parser)
    _report.add_publish_option(parser)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    set_config(args.set)
    if args.child:
        _child(args.frames, _STARTED)
        return 0
    run = _report.Run(__file__, argv)

    try:
        with open("/proc/loadavg", encoding="ascii") as fh:
            load = fh.read().split()[:3]
    except OSError:
        load = ["?"]
    print(f"load average at start: {' '.join(load)} (2 shared cores; timings are noisy)", flush=True)
    cap = _capture(args.frames)
    n_base = min(args.baseline_frames, args.frames)

    cache = tempfile.mkdtemp(prefix="monocap-cache-")
    os.environ["MONOCAP_CACHE_DIR"] = cache  # read by the first fit: an empty cache, so it compiles
    try:
        return _measure(args, cap, n_base, load, run)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def _measure(
    args: argparse.Namespace, cap: synthetic.SyntheticCapture, n_base: int, load: list[str], run: _report.Run
) -> int:
    import solver

    solver.configure()  # as the command line does (after MONOCAP_CACHE_DIR is set: the first fit compiles)

    runs, results = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        results.append(solver.fit(cap.noisy, cap.motion.skeleton, camera=cap.camera, config=told(cap, fit_config())))
        runs.append(time.perf_counter() - t0)
    steady = min(runs[1:])
    res = results[-1]
    fit_row = {
        "frames": args.frames,
        "first_call_s": runs[0],
        "steady_s": steady,
        "fps": args.frames / steady,
        "compile_s": runs[0] - steady,
        "mpjpe_mm": _mpjpe_mm(res.motion, cap),
        "mpjpe_subset_mm": _mpjpe_mm(res.motion, cap, n_base),
        "timings_s": dict(res.diagnostics.timings),
    }
    print(f"solver.fit: {runs[0]:.1f} s first call, {steady:.2f} s steady", file=sys.stderr, flush=True)
    from solver.devices import one_blas_thread

    with one_blas_thread():
        base = _baseline(cap, n_base)
    print(f"baseline: {base['seconds']:.1f} s for {n_base} frames", file=sys.stderr, flush=True)
    second = _second_process(args.child_frames, args.set)

    md = args.markdown
    headers = ["method", "frames timed", "frames/s", "compile s", f"MPJPE mm (first {n_base})", "MPJPE mm (all)"]
    rows = [
        [
            "solver.fit",
            str(args.frames),
            fit_row["fps"],
            fit_row["compile_s"],
            fit_row["mpjpe_subset_mm"],
            fit_row["mpjpe_mm"],
        ],
        [
            f"scipy least_squares per frame (first {n_base} frames; starts at the true pose)",
            str(n_base),
            base["fps"],
            base["compile_s"],
            base["mpjpe_mm"],
            "-",
        ],
    ]
    print("\n### Solver speed\n" if md else "\n== Solver speed ==")
    print(table(headers, rows, md))
    speedup = fit_row["fps"] / base["fps"]
    goals = [
        ["steady frames/s", fmt(fit_row["fps"]), f">= {GOAL_FPS:.0f}", fit_row["fps"] >= GOAL_FPS],
        ["speed-up over the baseline", fmt(speedup), f">= {GOAL_SPEEDUP:.0f}x", speedup >= GOAL_SPEEDUP],
        [
            "MPJPE vs baseline (same frames)",
            f"{fit_row['mpjpe_subset_mm']:.1f} vs {base['mpjpe_mm']:.1f} mm",
            "equal or better",
            fit_row["mpjpe_subset_mm"] <= base["mpjpe_mm"],
        ],
        ["cold compile s", fmt(fit_row["compile_s"]), f"< {GOAL_COMPILE_S:.0f}", fit_row["compile_s"] < GOAL_COMPILE_S],
        [
            f"second process s (start to end of a {args.child_frames}-frame fit; first {second[0]['wall']:.1f} s)",
            fmt(second[1]["wall"]),
            f"< {GOAL_SECOND_PROCESS_S:.0f}",
            second[1]["wall"] < GOAL_SECOND_PROCESS_S,
        ],
    ]
    print("\n### Goals\n" if md else "\n== Goals ==")
    print(table(["measure", "value", "goal", "met"], goals, md))
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in fit_row["timings_s"].items())
    print(f"\nsteady solver.fit stages: {stages}")
    print(f"baseline: {base['mean_evaluations']:.1f} residual evaluations per frame on average")
    for label, child in zip(("first (cold) process", "second (warm) process"), second, strict=True):
        parts = ", ".join(f"{k} {v:.2f}" for k, v in child.items() if k != "wall")
        print(f"{label}: {child['wall']:.2f} s wall = interpreter start + {parts} (s)")
    data = {"fit": fit_row, "baseline": base, "processes": second, "speedup": speedup, "load": load}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(jsonable(data), fh, indent=1)
    if args.publish and not args.set:
        lines = [
            f"Steady `solver.fit` stages: {stages}.",
            f"The baseline: {base['mean_evaluations']:.1f} residual evaluations per frame on average.",
        ]
        for label, child in zip(("First (cold) process", "Second (warm) process"), second, strict=True):
            parts = ", ".join(f"{k} {v:.2f}" for k, v in child.items() if k != "wall")
            lines.append(f"{label}: {child['wall']:.2f} s wall = interpreter start + {parts} (s).")
        body = table(headers, rows, True) + "\n\n" + table(["measure", "value", "goal", "met"], goals, True)
        run.publish("solver_speed", "docs/performance.md", body, data, "\n".join(f"- {x}" for x in lines))
    elif args.publish:
        print("--set given: the docs' table and benchmarks/results/ are left as they are")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
