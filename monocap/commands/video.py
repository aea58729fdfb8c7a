"""`monocap video INPUT -o OUT.bvh`: a video -> one person's keypoints -> BVH on the target skeleton.

Detection (with a progress bar), optional 2D filtering, the fit (a second bar), then every output at once: the BVH,
``OUT.fit.json``, the keypoints (``--keypoints-out``) and the preview (``--preview``); see `monocap.pipeline`.

`video` is declared at module level so that `monocap batch` takes its options from this declaration
(`monocap.commands.batch`), and `video_job` turns the option values into the `VideoJob` that both run.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from .. import options as opt
from ..pipeline import VideoJob, detection_summary, run_video, summary
from ..progress import progress_bar

JOB_OPTIONS = ("model", "model_type", "detector", "person", "start", "end", "step", "filter", "threads")
"""The parameters of `video` that are `VideoJob` fields of the same name."""


def _bars(description: str, total: int | None):  # -> context manager of a progress callback
    return progress_bar(description, total)


def video_job(values: Mapping[str, Any]) -> VideoJob:
    """The `VideoJob` of `video`'s option values (by parameter name; ``force`` is the job's ``overwrite``)."""
    return VideoJob(
        input=values["input"],
        output=values["output"],
        setup=opt.fit_setup(values),
        keypoints_out=values["keypoints_out"],
        preview=values["preview"],
        overwrite=values["force"],
        **{name: values[name] for name in JOB_OPTIONS},
    )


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
    fit_proportions: bool = opt.fit_proportions_option(),
    actor: Path | None = opt.actor_option(),
    retarget: bool = opt.retarget_option(),
    keypoints_out: Path | None = typer.Option(
        None, "--keypoints-out", help="Also save the detected keypoints (long CSV + .json sidecar)."
    ),
    preview: Path | None = typer.Option(
        None, "--preview", help="Also write a preview .mp4: keypoints and fit on the video, and a side view."
    ),
    force: bool = opt.force_option(),
) -> None:
    """Convert a video of one person to a BVH animation (detection, then the fit), with a .fit.json sidecar."""
    job = video_job(locals())
    outcome = run_video(job, _bars, warn=lambda text: typer.echo(f"monocap: warning: {text}", err=True))
    typer.echo(detection_summary(outcome.report, outcome.model))
    typer.echo(summary(outcome.result, list(outcome.written)))


def register(app: typer.Typer) -> None:
    app.command("video")(video)
