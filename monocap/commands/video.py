"""`monocap video INPUT -o OUT.bvh`: a video -> one person's keypoints -> BVH on the target skeleton.

Detection (with a progress bar), optional 2D filtering, the fit (a second bar), then every output at once: the BVH,
``OUT.fit.json``, the keypoints (``--keypoints-out``) and the preview (``--preview``); see `monocap.video_job`.
With ``--people`` (other than 1), everyone is tracked and fitted in one camera and world, one set of files per
person in the folder ``-o DIR`` (`monocap.people`).

`video` is declared at module level so that `monocap batch` takes its options from this declaration
(`monocap.commands.batch`), and `video_job` turns the option values into the `VideoJob` that both run.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from .. import options as opt
from ..errors import MonocapError
from ..people import PeopleJob, PeopleOutcome, run_people
from ..progress import progress_bar
from ..summaries import detection_summary, plural, summary
from ..video_job import VideoJob, run_video

JOB_OPTIONS = ("model", "model_type", "detector", "person", "start", "end", "step", "filter", "threads")
"""The parameters of `video` that are `VideoJob` fields of the same name."""


def _bars(description: str, total: int | None):  # -> context manager of a progress callback
    return progress_bar(description, total)


def _warn(text: str) -> None:
    typer.echo(f"monocap: warning: {text}", err=True)


def several(people: str | None, person: str | None, keypoints_out: Path | None = None) -> bool:
    """Whether ``--people`` asks for several people (not None, not 1); MonocapError for options that only apply to
    one person."""
    from capture.people import parse_people

    if people is None or parse_people(people).single:
        return False
    if person is not None:
        raise MonocapError("--person picks one person; with --people, pick people by identity (--people ID,ID)")
    if keypoints_out is not None:
        raise MonocapError("--keypoints-out is for one person; with --people every person's keypoints go to -o DIR")
    return True


def report_people(outcome: PeopleOutcome) -> None:
    """What `run_people` did, for the user: who was tracked, each fit, the camera, the folder."""
    r = outcome.report
    why = f"; --model auto chose {outcome.model.spec} ({outcome.model.why})" if outcome.model.why else ""
    typer.echo(r.summary() + why)
    for p in outcome.people:
        res = outcome.results.get(p.id)
        fit = "" if res is None else (
            f"; reprojection RMSE {res.diagnostics.rmse_px:.2f} px, {100 * res.diagnostics.flagged_share:.0f}% of "
            "frames flagged"
        )  # fmt: skip
        typer.echo(f"person {p.id}: seen in {plural(p.rows_seen, 'frame')} of {r.frames}{fit}")
    if outcome.camera_from is not None:
        cam = outcome.results[outcome.camera_from]
        how = "estimated" if cam.diagnostics.focal_estimated else "given"
        typer.echo(f"one camera and world for everyone, from person {outcome.camera_from} (focal {cam.camera.fx:.1f} "
                   f"px, {how})")  # fmt: skip
    folder = outcome.written[0].parent
    typer.echo(f"wrote {folder}: {', '.join(p.name for p in outcome.written if p.parent == folder)}" + "".join(
        f"; {p}" for p in outcome.written if p.parent != folder))  # fmt: skip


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


def people_job(values: Mapping[str, Any]) -> PeopleJob:
    """The `PeopleJob` of `video`'s option values with ``--people`` (as `video_job`; ``person`` and
    ``keypoints_out`` are one person's, refused by `several`)."""
    return PeopleJob(
        input=values["input"],
        output=values["output"],
        people=values["people"],
        setup=opt.fit_setup(values),
        preview=values["preview"],
        overwrite=values["force"],
        **{name: values[name] for name in JOB_OPTIONS if name != "person"},
    )


@opt.with_lens_options(after="map_file")
def video(
    input: Path = typer.Argument(..., metavar="VIDEO", help="A video file (MP4, MOV, AVI, WebM, ...)."),
    output: Path = typer.Option(
        ..., "-o", "--output", help="BVH to write (+ OUT.fit.json diagnostics); with --people, a folder."
    ),
    model: str = opt.model_option(),
    model_type: str | None = opt.model_type_option(),
    detector: Path | None = opt.detector_option(),
    person: str | None = opt.person_option(),
    people: str | None = opt.people_option("keypoints, BVH, sidecar"),
    start: str | None = opt.start_option(),
    end: str | None = opt.end_option(),
    step: int = opt.step_option(),
    filter: str = opt.filter_option(),
    threads: int | None = opt.threads_option(),
    skeleton: Path | None = opt.skeleton_option(),
    map_file: Path | None = opt.map_option(),
    height: float | None = opt.height_option(),
    smooth: float = opt.smooth_option(),
    contacts: bool = opt.contacts_option(),
    fit_proportions: bool | None = opt.fit_proportions_option(),
    actor: Path | None = opt.actor_option(),
    retarget: bool = opt.retarget_option(),
    keypoints_out: Path | None = typer.Option(
        None, "--keypoints-out", help="Also save the detected keypoints (long CSV + .json sidecar)."
    ),
    preview: Path | None = typer.Option(
        None, "--preview", help="Also write a preview .mp4: keypoints and fit on the video, and a side view."
    ),
    force: bool = opt.force_option(),
    **lens: Any,
) -> None:
    """Convert a video of one person (or several, --people) to BVH (detection, then the fit), with sidecars."""
    values = {**locals(), **lens}
    if several(people, person, keypoints_out):
        report_people(run_people(people_job(values), _bars, warn=_warn))
        return
    job = video_job(values)
    outcome = run_video(job, _bars, warn=_warn)
    typer.echo(detection_summary(outcome.report, outcome.model))
    typer.echo(summary(outcome.result, list(outcome.written)))


def register(app: typer.Typer) -> None:
    app.command("video")(video)
