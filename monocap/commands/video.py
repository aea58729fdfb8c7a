"""`monocap video INPUT -o OUT.bvh`: a video -> one person's keypoints -> BVH on the target skeleton.

Detection (with a progress bar), optional 2D filtering, the fit (a second bar), then every output at once: the BVH,
``OUT.fit.json``, the keypoints (``--keypoints-out``) and the preview (``--preview``); see `monocap.pipeline`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from .. import options as opt
from ..pipeline import FitSetup, VideoJob, detection_summary, run_video, summary
from ..progress import progress_bar


def _bars(description: str, total: int | None):  # -> context manager of a progress callback
    return progress_bar(description, total)


def register(app: typer.Typer) -> None:
    @app.command("video")
    def video(
        input: Path = typer.Argument(..., metavar="VIDEO", help="A video file (MP4, MOV, AVI, WebM, ...)."),
        output: Path = typer.Option(..., "-o", "--output", help="BVH to write (+ OUT.fit.json diagnostics)."),
        model: str = opt.model_option(),
        model_type: str | None = opt.model_type_option(),
        detector: Path | None = opt.detector_option(),
        person: str | None = opt.person_option(),
        start: str | None = opt.start_option(),
        end: str | None = opt.end_option(),
        step: int = opt.step_option(),
        filter: str = opt.filter_option(),
        threads: int | None = opt.threads_option(),
        skeleton: Path | None = opt.skeleton_option(),
        map_file: Path | None = opt.map_option(),
        camera: Path | None = opt.camera_option(),
        fov: float | None = opt.fov_option(),
        fov_h: float | None = opt.fov_h_option(),
        fov_v: float | None = opt.fov_v_option(),
        focal: float | None = opt.focal_option(),
        focal_35mm: float | None = opt.focal_35mm_option(),
        height: float | None = opt.height_option(),
        smooth: float = opt.smooth_option(),
        contacts: bool = opt.contacts_option(),
        keypoints_out: Path | None = typer.Option(
            None, "--keypoints-out", help="Also save the detected keypoints (long CSV + .json sidecar)."
        ),
        preview: Path | None = typer.Option(
            None, "--preview", help="Also write a preview .mp4: keypoints and fit on the video, and a side view."
        ),
        force: bool = opt.force_option(),
    ) -> None:
        """Convert a video of one person to a BVH animation (detection, then the fit), with a .fit.json sidecar."""
        job = VideoJob(
            input=input,
            output=output,
            model=model,
            model_type=model_type,
            detector=detector,
            person=person,
            start=start,
            end=end,
            step=step,
            filter=filter,
            threads=threads,
            setup=FitSetup(
                skeleton=skeleton,
                joint_map=map_file,
                camera=camera,
                fov_deg=fov,
                focal_px=focal,
                height_m=height,
                smooth=smooth,
                contacts=contacts,
                fov_h_deg=fov_h,
                fov_v_deg=fov_v,
                focal_35mm=focal_35mm,
            ),
            keypoints_out=keypoints_out,
            preview=preview,
            overwrite=force,
        )
        outcome = run_video(job, _bars, warn=lambda text: typer.echo(f"monocap: warning: {text}", err=True))
        typer.echo(detection_summary(outcome.report, outcome.model))
        typer.echo(summary(outcome.result, list(outcome.written)))
