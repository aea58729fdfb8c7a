"""`monocap detect INPUT -o K.csv`: only the 2D keypoints of one person in a video (long CSV + sidecar); with
``--people``, of everyone, one CSV per person in the folder ``-o DIR`` (`monocap.people`)."""

from __future__ import annotations

from pathlib import Path

import typer

from .. import options as opt
from ..errors import MonocapError
from ..outputs import atomic_output, check_outputs
from ..people import PeopleJob, run_people
from ..progress import progress_bar
from ..summaries import detection_summary, plural
from .video import report_people, several


def register(app: typer.Typer) -> None:
    @app.command("detect")
    def detect(
        input: Path = typer.Argument(..., metavar="VIDEO", help="A video file (MP4, MOV, AVI, WebM, ...)."),
        output: Path = typer.Option(
            ..., "-o", "--output", help="Keypoint CSV to write (long form) + .json sidecar; with --people, a folder."
        ),
        model: str = opt.model_option(),
        model_type: str | None = opt.model_type_option(),
        detector: Path | None = opt.detector_option(),
        person: str | None = opt.person_option(),
        people: str | None = opt.people_option("keypoints"),
        start: str | None = opt.start_option(),
        end: str | None = opt.end_option(),
        step: int = opt.step_option(),
        filter: str = opt.filter_option(),
        threads: int | None = opt.threads_option(),
        force: bool = opt.force_option(),
    ) -> None:
        """Detect one person's (or everyone's, --people) 2D keypoints in a video: long CSV + .json sidecar."""
        from capture import open_video
        from capture.detect import detect_video
        from capture.keypoint_files import sidecar_path, write_keypoints, write_sidecar
        from capture.tracking import parse_person

        from ..model_choice import check_model_files, choose_model, load_pose_model

        if several(people, person):
            job = PeopleJob(input=input, output=output, people=people, fit=False, model=model, model_type=model_type,
                            detector=detector, start=start, end=end, step=step, filter=filter, threads=threads,
                            overwrite=force)  # fmt: skip
            report_people(run_people(job, progress_bar, warn=lambda text: typer.echo(f"monocap: warning: {text}",
                                                                                   err=True)))  # fmt: skip
            return
        opt.check_filter(filter)
        if output.suffix.lower() != ".csv":
            raise MonocapError(f"{output}: the keypoint output must be a .csv file (long form)")
        side = sidecar_path(output)
        inputs = [("the video", input), ("--detector", detector), ("--model", opt.model_path(model))]
        check_outputs([("-o", output), (f"the sidecar of -o {output}", side)], inputs, force=force)
        check_model_files(model, None if detector is None else str(detector))
        choice = parse_person(person)
        reader = open_video(input, start=start, end=end, step=step)
        picked = choose_model(model, input, reader)
        pose = load_pose_model(
            picked, model_type=model_type, detector=None if detector is None else str(detector), threads=threads
        )
        with progress_bar("detect", reader.frame_count) as advance:
            track, report = detect_video(reader, pose, person=choice, progress=advance)
        if report.skipped:
            shown = ", ".join(str(i) for i in report.skipped[:10]) + (" ..." if len(report.skipped) > 10 else "")
            typer.echo(
                f"monocap: warning: {plural(len(report.skipped), 'frame')} of {input} failed to decode: {shown}",
                err=True,
            )
        track = opt.apply_filter(track, filter)
        with atomic_output(output) as tmp, atomic_output(side) as tmp_side:
            write_keypoints(track, tmp, form="long", sidecar=False)
            write_sidecar(track, tmp_side)
        typer.echo(detection_summary(report, picked))
        typer.echo(f"wrote {output} and {side}")
