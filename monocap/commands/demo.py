"""`monocap demo [-o DIR] [--force]`: the whole product on a synthetic walk, with an accuracy table against the truth.

Makes a synthetic capture of the built-in ``walk`` (``DIR/capture/``: video, truth BVH, camera, ...), converts its
video to BVH through the same pipeline as `monocap video` (built-in colour-marker detector, the capture's camera
given, so the result is in the truth's world frame), then writes a knee-angle plot (result vs truth) and prints
MPJPE, PA-MPJPE (mm), the reprojection RMSE (px), the acceleration of the result and of the truth and the foot
slide, each with what a good value is. Needs nothing of the user's and no network. The folder follows the rule of
`monocap.outputs`: new or empty, or (``--force``) an earlier demo folder; never a folder holding anything else.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from ..fit_outputs import fit_sidecar_path
from ..fit_setup import FitSetup
from ..options import force_option
from ..outputs import check_output_folder
from ..progress import Bars, quiet_bars
from ..video_job import VideoJob, run_video

MOTION = "walk"
DURATION_S = 3.5
FPS = 30.0
SIZE = (640, 480)
KNEES = ("LeftKnee", "RightKnee")
FILES = (
    "result.bvh",
    "result.fit.json",
    "result.actor.json",
    "preview.mp4",
    "knee_angles.png",
    "keypoints.csv",
    "keypoints.json",
)
"""What the demo writes into its folder, besides the capture folder ``capture/``."""
MARKER = "result.fit.json"  # a demo folder holds it (a demo that fails removes what it created)


@dataclass(frozen=True)
class DemoResult:
    """What the demo wrote and measured.

    Attributes:
        folder: the demo folder.
        files: label -> path of everything written (BVH, sidecar, preview, plot, keypoints, capture folder).
        comparison: `synthetic.MotionComparison` of the result against the truth (mm).
        rmse_px: the fit's reprojection RMSE against the detected keypoints (pixels).
        seconds: wall time of the whole demo.
    """

    folder: Path
    files: dict[str, Path]
    comparison: Any
    rmse_px: float
    seconds: float


def _check_folder(out: Path, force: bool) -> bool:
    """True when ``out`` is to be created; MonocapError unless it is new, empty or (with ``force``) a demo folder."""
    check_output_folder(out, (*FILES, "capture"), command="demo", marker=MARKER, force=force)
    return not out.exists()


def run_demo(out: Path, *, force: bool = False, bars: Bars = quiet_bars) -> DemoResult:
    """Run the demo into ``out``; on any failure (or Ctrl-C) what this run created is removed again."""
    import synthetic

    from .plot import write_plot

    t0 = time.perf_counter()
    created = _check_folder(out, force)
    capture_dir = out / "capture"
    fresh_capture = not capture_dir.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        motion = synthetic.builtin_motion(MOTION, duration=DURATION_S, fps=FPS)
        cap = synthetic.make_capture(
            motion, placement=synthetic.CameraPlacement(width=SIZE[0], height=SIZE[1]), name=MOTION
        )
        with bars("render", motion.num_frames) as advance:
            synthetic.write_capture(cap, capture_dir, video=True, progress=advance)
        job = VideoJob(
            input=capture_dir / "video.mp4",
            output=out / "result.bvh",
            model="markers",
            # the demo's person is the built-in skeleton, given like its camera (a user's video measures its own)
            setup=FitSetup(camera=capture_dir / "camera.json", fit_proportions=False),
            keypoints_out=out / "keypoints.csv",
            preview=out / "preview.mp4",
            overwrite=force,
        )
        outcome = run_video(job, bars)
        plot = out / "knee_angles.png"
        stance = fit_sidecar_path(job.output)  # the planted feet shaded: stance and swing beside the knee angles
        write_plot([job.output, capture_dir / "truth.bvh"], plot, list(KNEES), "angles", stance=stance, force=force)
        import bvh

        comparison = synthetic.compare_motions(bvh.load(job.output), bvh.load(capture_dir / "truth.bvh"))
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        elif fresh_capture:
            shutil.rmtree(capture_dir, ignore_errors=True)
        raise
    files = {
        "BVH": job.output,
        "diagnostics": out / "result.fit.json",
        "actor profile": out / "result.actor.json",
        "preview": out / "preview.mp4",
        "knee plot": plot,
        "keypoints": out / "keypoints.csv",
        "capture": capture_dir,
    }
    return DemoResult(out, files, comparison, outcome.result.diagnostics.rmse_px, time.perf_counter() - t0)


def format_demo(result: DemoResult) -> list[str]:
    """The table (each figure with what a good value is) and the file list, one string per line."""
    c = result.comparison
    u = c.units
    per = f"{u}/frame"
    rows = [
        ("MPJPE", f"{c.mpjpe:9.2f} {u}", "mean 3D joint error, lower is better (goals: 15 mm clean, 25 mm realistic)"),
        ("PA-MPJPE", f"{c.pa_mpjpe:9.2f} {u}", "the same, each frame aligned first: the pose alone"),
        ("reprojection RMSE", f"{result.rmse_px:9.2f} px", "fit vs detected keypoints: under 2 px matches the image"),
        ("acceleration, result", f"{c.result_accel:9.3f} {per}^2", "jitter: near the truth's figure is right"),
        ("acceleration, truth", f"{c.truth_accel:9.3f} {per}^2", "the truth's own"),
        ("acceleration error", f"{c.accel_error:9.3f} {per}^2", "lower is better; 0: the truth's motion exactly"),
    ]
    if math.isfinite(c.jitter):
        rows.append(("jitter", f"{c.jitter:9.2f} x10 m/s^3", f"WHAM's mean jerk; the truth's {c.truth_jitter:.2f}"))
    lines = [
        f"monocap demo: a synthetic {MOTION} ({c.frames} frames, {SIZE[0]}x{SIZE[1]}) filmed, detected with the "
        f"colour-marker model and fitted (camera known), against the truth ({len(c.joints)} joints):",
        *(f"  {label:<22} {value:<20} {good}" for label, value, good in rows),
    ]
    if math.isfinite(c.foot_slide):
        value = f"{c.foot_slide:9.2f} {per} (truth {c.truth_foot_slide:.2f})"
        lines += [
            f"  {'foot slide':<22} {value}  at or below the truth's own figure: no foot skating",
            "    (WHAM's foot sliding: how far the ankles move per frame where the truth's move under 1 cm: the",
            f"    truth's own creep there, {c.truth_foot_slide:.2f} on average, while the fit holds a planted foot "
            "still, so it can score less)",
        ]
    lines.append("wrote:")
    width = max(len(k) for k in result.files)
    lines += [f"  {label:<{width}}  {path}" for label, path in result.files.items()]
    lines.append(f"done in {result.seconds:.1f} s; open the BVH in Blender, or run: monocap view {result.files['BVH']}")
    return lines


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        output: Path | None = typer.Option(
            None, "-o", "--output", help="Folder to write the demo into: new or empty (default: ./monocap-demo)."
        ),
        out_alias: Path | None = typer.Option(None, "--out", hidden=True),
        force: bool = force_option("Replace an earlier demo folder (never a folder holding anything else)."),
    ) -> None:
        """Film a synthetic walk, convert its video to BVH, and show how close the result is to the truth."""
        from ..progress import progress_bar
        from .synth import output_folder

        out = output_folder(output, out_alias, "monocap demo -o DIR") if output or out_alias else Path("monocap-demo")
        result = run_demo(out, force=force, bars=lambda d, t: progress_bar(d, t))
        for line in format_demo(result):
            typer.echo(line)
