"""`monocap demo [-o DIR]`: the whole product on a synthetic walk, with an accuracy table against the truth.

Makes a synthetic capture of the built-in ``walk`` (``DIR/capture/``: video, truth BVH, camera, ...), converts its
video to BVH through the same pipeline as `monocap video` (built-in colour-marker detector, the capture's camera
given, so the result is in the truth's world frame), then writes a knee-angle plot (result vs truth) and prints
MPJPE, PA-MPJPE (mm), the reprojection RMSE (px) and the acceleration of the result and of the truth. Needs nothing
of the user's and no network.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import typer

from ..errors import MonocapError
from ..pipeline import Bars, FitSetup, VideoJob, fit_sidecar_path, quiet_bars, run_video

MOTION = "walk"
DURATION_S = 3.5
FPS = 30.0
SIZE = (640, 480)
KNEES = ("LeftKnee", "RightKnee")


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
    """True when ``out`` is to be created; MonocapError when it holds files and ``force`` is not set."""
    if out.exists() and not out.is_dir():
        raise MonocapError(f"{out}: exists and is not a folder; choose another demo folder with -o DIR")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise MonocapError(f"{out}: the folder is not empty; choose another with -o DIR, or pass --force to overwrite")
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
        cap = synthetic.make_capture(motion, width=SIZE[0], height=SIZE[1], name=MOTION)
        with bars("render", motion.num_frames) as advance:
            synthetic.write_capture(cap, capture_dir, video=True, progress=advance)
        job = VideoJob(
            input=capture_dir / "video.mp4",
            output=out / "result.bvh",
            model="markers",
            setup=FitSetup(camera=capture_dir / "camera.json"),
            keypoints_out=out / "keypoints.csv",
            preview=out / "preview.mp4",
        )
        outcome = run_video(job, bars)
        plot = out / "knee_angles.png"
        stance = fit_sidecar_path(job.output)  # the planted feet shaded: stance and swing beside the knee angles
        write_plot([job.output, capture_dir / "truth.bvh"], plot, list(KNEES), "angles", stance=stance)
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
        "preview": out / "preview.mp4",
        "knee plot": plot,
        "keypoints": out / "keypoints.csv",
        "capture": capture_dir,
    }
    return DemoResult(out, files, comparison, outcome.result.diagnostics.rmse_px, time.perf_counter() - t0)


def format_demo(result: DemoResult) -> list[str]:
    """The table and the file list, one string per line."""
    c = result.comparison
    u = c.units
    lines = [
        f"monocap demo: a synthetic {MOTION} ({c.frames} frames, {SIZE[0]}x{SIZE[1]}) filmed, detected with the "
        f"colour-marker model and fitted (camera known), against the truth ({len(c.joints)} joints):",
        f"  MPJPE                  {c.mpjpe:9.2f} {u}",
        f"  PA-MPJPE               {c.pa_mpjpe:9.2f} {u}",
        f"  reprojection RMSE      {result.rmse_px:9.2f} px",
        f"  acceleration, result   {c.result_accel:9.3f} {u}/frame^2",
        f"  acceleration, truth    {c.truth_accel:9.3f} {u}/frame^2",
        f"  acceleration error     {c.accel_error:9.3f} {u}/frame^2",
    ]
    if np.isfinite(c.foot_slide):
        lines.append(f"  foot slide             {c.foot_slide:9.2f} {u}/frame (truth {c.truth_foot_slide:.2f})")
    lines.append("wrote:")
    width = max(len(k) for k in result.files)
    lines += [f"  {label:<{width}}  {path}" for label, path in result.files.items()]
    lines.append(f"done in {result.seconds:.1f} s; open the BVH in Blender, or run: monocap view {result.files['BVH']}")
    return lines


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        out: Path = typer.Option(Path("monocap-demo"), "-o", "--out", help="Folder to write the demo into."),
        force: bool = typer.Option(False, "--force", help="Write into a folder that is not empty."),
    ) -> None:
        """Film a synthetic walk, convert its video to BVH, and show how close the result is to the truth."""
        from ..progress import progress_bar

        result = run_demo(out, force=force, bars=lambda d, t: progress_bar(d, t))
        for line in format_demo(result):
            typer.echo(line)
