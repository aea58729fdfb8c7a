"""Shared helpers of the solver benchmarks: noise settings, motions from files, one round-trip case, tables.

Units: every reported length is in millimetres (file units converted with `bvh.guess_units`), accelerations in
mm/frame^2, pixels for the image. Reprojection RMSE is the RMS 2D distance (not per-axis) between the fit's
projected keypoints and the observed ones; the injected noise level it is compared with is measured the same way
(the RMS 2D length of the Gaussian noise actually added to the same keypoints, which for isotropic per-axis sigma
is about ``sigma * sqrt(2)``).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import _report
import numpy as np
from _report import jsonable as jsonable

import bvh
import synthetic

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SHARED_BVH = SHARED / "data" / "bvh"
REAL_VIDEO = SHARED / "data" / "video" / "pose2sim_single_cam03.mp4"
"""The real clip (pose2sim, camera 3) of `accuracy/real_clip.py` and `accuracy/body.py`."""
REAL_REFERENCE = SHARED / "data" / "video" / "pose2sim_single_cam03_ref3d.npz"
"""Its 3D reference (``keypoints`` names, ``points_world [frames, keypoints, 3]``)."""
YOLO_MODEL = SHARED / "models" / "yolo11n-pose.onnx"
"""The pose model that detects the real clip's keypoints."""


@dataclass(frozen=True)
class Setting:
    """A noise setting of the round trip: its noise model and its MPJPE goal (mm, overall mean)."""

    name: str
    noise: synthetic.NoiseConfig
    goal_mm: float


SETTINGS: tuple[Setting, ...] = (
    Setting("clean", synthetic.NoiseConfig(occlusion=False), 10.0),
    Setting("realistic", synthetic.NoiseConfig(pixel_sigma=2.0, dropout=0.02), 30.0),
    Setting("hard", synthetic.NoiseConfig(pixel_sigma=4.0, dropout=0.05, outliers=0.01, limb_swaps=0.01), 60.0),
)
# not in the default runs (`--noise detector`): realistic noise plus drift, the slow, frame-to-frame correlated error
# of a real detector (`synthetic.NoiseConfig.drift_sigma`: 4 px over 0.5 s; on the real pose2sim clip yolo11n-pose's
# ankles wander by 10-20 px, 1-2% of the body's height, at frequencies that the 8 Hz prefilter keeps); its goal is
# hard's, no issue's
EXTRA_SETTINGS: tuple[Setting, ...] = (
    Setting("detector", synthetic.NoiseConfig(pixel_sigma=2.0, dropout=0.02, drift_sigma=4.0, drift_seconds=0.5), 60.0),
)
ALL_SETTINGS = SETTINGS + EXTRA_SETTINGS
REPROJ_RATIO_GOAL = 1.2
JITTER_GOAL = 1.5
CASE_FACTOR = 2.0
CLEAN_REPROJ_FLOOR_PX = 1.0  # no noise is injected in "clean": the RMSE goal is this floor instead


def setting(name: str) -> Setting:
    """The setting called ``name``."""
    for s in ALL_SETTINGS:
        if s.name == name:
            return s
    raise SystemExit(f"unknown noise setting {name!r}; valid: {', '.join(s.name for s in ALL_SETTINGS)}")


def file_motion(rel: str, seconds: float, max_fps: float = 30.0) -> bvh.Motion:
    """``seconds`` of a shared BVH file (path relative to ../shared/data/bvh), subsampled to at most ~``max_fps``.

    The window starts a quarter of a second in (some files open on a calibration pose at frame 0).
    """
    motion = bvh.load(SHARED_BVH / rel)
    step = max(1, round(motion.fps / max_fps))
    skip = min(int(0.25 * motion.fps), max(motion.num_frames - int(seconds * motion.fps), 0))
    stop = skip + round(seconds * motion.fps)
    return motion.slice(skip, stop, step)


def named_motion(name: str, seconds: float) -> bvh.Motion:
    """A built-in motion (`synthetic.BUILTIN_MOTIONS`, 30 fps, ``seconds`` long) or ``seconds`` of a shared BVH
    file (a path relative to ../shared/data/bvh, as `file_motion` takes it)."""
    if name in synthetic.BUILTIN_MOTIONS:
        return synthetic.builtin_motion(name, duration=seconds, fps=30.0)
    return file_motion(name, seconds)


def film(motion: bvh.Motion, name: str, azimuth: float, noise: synthetic.NoiseConfig) -> synthetic.SyntheticCapture:
    """``motion`` filmed at 1280x720 from ``azimuth`` degrees with ``noise`` (`synthetic.make_capture`, its
    placement warnings silenced): the capture every solver benchmark fits."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", synthetic.SyntheticWarning)
        return synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=azimuth, width=1280, height=720),
            noise=noise,
            name=name,
        )


def mm_per_unit(motion: bvh.Motion) -> float:
    """Millimetres per file unit (from `bvh.guess_units`; 1.0 when the unit is unknown)."""
    g = bvh.guess_units(motion)
    return 1000.0 * g.metres_per_unit if math.isfinite(g.metres_per_unit) else 1.0


def rigid_align(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``pred [F, N, 3]`` moved by ONE rotation and translation (no scale) that best fits ``truth`` over all frames.

    Kabsch over every (frame, point) pair finite on both sides; reflections excluded.
    """
    p, t = pred.reshape(-1, 3), truth.reshape(-1, 3)
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(t), axis=1)
    mp, mt = p[ok].mean(axis=0), t[ok].mean(axis=0)
    cov = (t[ok] - mt).T @ (p[ok] - mp)
    u, _, vt = np.linalg.svd(cov)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rot = u @ d @ vt
    return (pred - mp) @ rot.T + mt


def _inliers(cap: synthetic.SyntheticCapture) -> np.ndarray:
    """``[F, K]`` keypoints that hold their own (noisy) position: present, no outlier, no swap."""
    nt = cap.noise_truth
    own = nt.source == np.arange(cap.noisy.num_keypoints)[None]
    return np.isfinite(cap.noisy.xy[..., 0]) & ~nt.outlier & own


# the `solver.FitConfig` fields that `run_case` sets when given no config (`--set FIELD=VALUE` of the scripts):
# ablations of one option on the same cases, e.g. ``--set keyframe_flips=false``
CONFIG_OVERRIDES: dict[str, Any] = {}


def add_set_option(parser: Any) -> None:
    """The scripts' ``--set FIELD=VALUE`` option (repeatable) on an `argparse.ArgumentParser`; pass its list to
    `set_config`."""
    parser.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="a solver.FitConfig field (repeatable)"
    )


_CONFIGURED: list[bool] = []


def configure_solver() -> None:
    """`solver.configure()` once per process, as the `monocap` command line does (the persistent compilation cache,
    the CPU as two JAX devices, BLAS on one thread), so that a benchmark's fits run as a user's do."""
    if not _CONFIGURED:
        import solver

        solver.configure()
        _CONFIGURED.append(True)


def fit_config() -> Any:
    """The `solver.FitConfig` of a benchmark fit: the defaults with `CONFIG_OVERRIDES`."""
    import solver

    return solver.FitConfig(**CONFIG_OVERRIDES)


def told(cap: synthetic.SyntheticCapture, config: Any) -> Any:
    """``config`` told what the capture's keypoints are, as a user knows where theirs come from: without drift
    (clean, white noise, outliers: projections, not a detector's output) they carry no detector's slow error
    (`solver.FitConfig.slow_error` 0); with drift, and a real clip's detection (no noise model), the default's (a
    learned detector's)."""
    noise = getattr(cap, "noise", None)
    return config if noise is None or noise.drift_sigma > 0 else replace(config, slow_error=0.0)


def parse_with_set(parser: Any, argv: Sequence[str] | None, script: str) -> tuple[Any, _report.Run]:
    """Add ``--set`` (`add_set_option`) and ``--no-publish`` (`_report.add_publish_option`) to ``parser``, parse
    ``argv``, apply ``--set`` (`set_config`) and start the results of ``script`` (its ``__file__``); returns ``(args,
    the _report.Run)``."""
    add_set_option(parser)
    _report.add_publish_option(parser)
    args = parser.parse_args(argv)
    set_config(args.set)
    return args, _report.Run(script, argv)


def real_clip_track(work: Path) -> Any:
    """The real clip's YOLO11n-pose keypoints (`REAL_VIDEO`, `YOLO_MODEL`; detected once, then read from ``work``)."""
    from capture import detect_video, load_model, open_video, read_keypoints, write_keypoints

    csv = work / "pose2sim_cam03.csv"
    if not csv.exists():
        work.mkdir(parents=True, exist_ok=True)
        track, _ = detect_video(open_video(REAL_VIDEO), load_model(str(YOLO_MODEL)))
        write_keypoints(track, csv)
    return read_keypoints(csv)


def set_config(pairs: Sequence[str]) -> None:
    """Parse ``FIELD=VALUE`` pairs (a `solver.FitConfig` field; a bool as true/false, else the field's type) into
    `CONFIG_OVERRIDES`; an unknown field or bad value exits with the valid choices."""
    import dataclasses

    import solver

    fields = {f.name: f for f in dataclasses.fields(solver.FitConfig)}
    for pair in pairs:
        name, _, text = pair.partition("=")
        if name not in fields or not text:
            raise SystemExit(f"--set {pair}: expected FIELD=VALUE with FIELD one of {', '.join(fields)}")
        default = getattr(solver.FitConfig(), name)
        if isinstance(default, bool):
            if text.lower() not in ("true", "false"):
                raise SystemExit(f"--set {pair}: {name} is true or false")
            CONFIG_OVERRIDES[name] = text.lower() == "true"
        else:
            try:
                CONFIG_OVERRIDES[name] = type(default)(text) if default is not None else float(text)
            except ValueError:
                raise SystemExit(f"--set {pair}: {name} takes a {type(default).__name__}") from None


def run_case(
    cap: synthetic.SyntheticCapture, *, camera_known: bool = True, same_map: bool = False, config: Any = None
) -> dict[str, Any]:
    """Fit ``cap.noisy`` on the truth's own skeleton and measure the result against the truth.

    The fit is given the truth file's content as its skeleton file (as ``monocap fit --skeleton truth.bvh`` does),
    so a skeleton with a degenerate rest pose gets the same reference pose as the capture's joint map.

    With ``camera_known`` the capture's camera is given to the fit (MPJPE with no alignment at all); without it the
    focal length and world frame are estimated, and the MPJPE is reported after one rigid alignment of the whole
    sequence (``mpjpe_rigid``) beside the unaligned figure. ``same_map`` gives the fit the capture's own joint map
    (by default the fit derives its own by name rules from the skeleton's rest pose). ``config``: the
    `solver.FitConfig` (None: the defaults with `CONFIG_OVERRIDES`).
    """
    import solver

    configure_solver()
    t0 = time.perf_counter()
    camera = cap.camera if camera_known else None
    config = told(cap, fit_config() if config is None else config)
    res = solver.fit(cap.noisy, cap.motion, camera, cap.joint_map if same_map else None, config)
    seconds = time.perf_counter() - t0
    scale = mm_per_unit(cap.motion)
    truth = cap.points_world * scale  # [F, K, 3] mm, NaN where unmapped
    pred = synthetic.keypoint_positions(res.motion, cap.joint_map) * scale
    inl = _inliers(cap)
    cam = res.camera
    reproj = synthetic.reprojection_rmse(pred / scale, cam, cap.noisy.xy, inl)
    err = cap.noise_truth.error  # [F, K, 2] the injected noise (Gaussian and drift), px
    sel = inl & np.isfinite(truth[..., 0])
    injected = float(np.sqrt(np.mean(np.sum(err[sel] ** 2, axis=-1)))) if sel.any() else float("nan")
    acc_fit, acc_truth = synthetic.mean_acceleration(pred), synthetic.mean_acceleration(truth)
    out: dict[str, Any] = {
        "frames": cap.noisy.num_frames,
        "fps": round(cap.noisy.fps, 3),
        "camera_known": camera_known,
        "mpjpe_mm": synthetic.mpjpe(pred, truth),
        "pa_mpjpe_mm": synthetic.pa_mpjpe(pred, truth),
        "reproj_rmse_px": reproj,
        "injected_rmse_px": injected,
        "accel_error_mm": synthetic.acceleration_error(pred, truth),
        "jitter_ratio": acc_fit / acc_truth if acc_truth > 0 else float("nan"),
        "flagged_share": res.diagnostics.flagged_share,
        "fit_rmse_px": res.diagnostics.rmse_px,
        "focal_px": res.diagnostics.focal_px,
        "true_focal_px": float(cap.camera.fx),
        "fit_s": seconds,
        "timings_s": dict(res.diagnostics.timings),
    }
    # where the error is: along the camera's viewing axis (depth) or across it, per keypoint, per frame
    diff = (pred - truth) @ np.asarray(cap.camera.R_cam_world).T  # [F, K, 3] mm in camera axes
    out["depth_error_mm"] = float(np.nanmean(np.abs(diff[..., 2])))
    out["lateral_error_mm"] = float(np.nanmean(np.linalg.norm(diff[..., :2], axis=-1)))
    names = cap.layout.keypoints
    per_kp = synthetic.mpjpe_per_joint(pred, truth)
    # as WHAM and GVHMR report them (and `monocap eval`): jitter (10 m/s^3) and foot sliding (mm per frame where the
    # truth's feet move under 1 cm), the truth's own figures beside them
    feet = [cap.layout.index(k) for k in ("left_ankle", "right_ankle")]
    fps = cap.noisy.fps
    out["jitter"] = synthetic.jitter(pred / 1000.0, fps)
    out["truth_jitter"] = synthetic.jitter(truth / 1000.0, fps)
    out["foot_sliding_mm"] = synthetic.foot_sliding(pred[:, feet], truth[:, feet])
    out["truth_foot_sliding_mm"] = synthetic.foot_sliding(truth[:, feet], truth[:, feet])
    out["slide_mm"], out["truth_slide_mm"] = out["foot_sliding_mm"], out["truth_foot_sliding_mm"]
    # the root (mid-hip) against the truth's, as a share of the camera's distance, at the worst frame
    hips = [cap.layout.index(k) for k in ("left_hip", "right_hip")]
    root_p, root_t = pred[:, hips].mean(axis=1), truth[:, hips].mean(axis=1)
    distance = np.linalg.norm(root_t - np.asarray(cap.camera.position) * scale, axis=-1)
    out["root_error_share_max"] = float(np.nanmax(np.linalg.norm(root_p - root_t, axis=-1) / distance))
    out["per_keypoint_mm"] = {n: float(v) for n, v in zip(names, per_kp, strict=True) if np.isfinite(v)}
    out["per_frame_mm"] = [round(float(v), 1) for v in synthetic.mpjpe_per_frame(pred, truth)]
    if not camera_known:
        out["mpjpe_rigid_mm"] = synthetic.mpjpe(rigid_align(pred, truth), truth)
        out["focal_error"] = abs(out["focal_px"] / out["true_focal_px"] - 1.0)
        out["focal_typical"] = bool(res.diagnostics.focal_typical)
    return out


def nanmean(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    return float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan")


def fmt(v: Any, digits: int = 1) -> str:
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]], markdown: bool) -> str:
    """A plain fixed-width table, or a Markdown one."""
    cells = [[str(h) for h in headers]] + [[c if isinstance(c, str) else fmt(c) for c in r] for r in rows]
    if markdown:
        lines = ["| " + " | ".join(cells[0]) + " |", "|" + "|".join("---" for _ in headers) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in cells[1:]]
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = [
        "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
        for r in cells
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
