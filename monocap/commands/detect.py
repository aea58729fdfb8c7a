"""`monocap detect INPUT -o K.csv`: only the 2D keypoints of one person in a video (long CSV + sidecar)."""

from __future__ import annotations

from pathlib import Path

import typer

from capture import Track2D

from ..errors import MonocapError
from ..outputs import atomic_output, check_not_input
from ..progress import progress_bar

FILTERS = ("none", "oneeuro", "butterworth")


def apply_filter(track: Track2D, name: str) -> Track2D:
    """The track filtered by ``name`` (``none``, ``oneeuro`` or ``butterworth``, zero-phase) with the defaults of
    `capture.filtering` (which also fills gaps of up to 10 frames)."""
    key = name.strip().lower().replace("-", "").replace("_", "")
    if key == "none":
        return track
    if key not in FILTERS:
        raise MonocapError(f"unknown --filter {name!r}; valid: {', '.join(FILTERS)}")
    from capture import filtering

    return filtering.one_euro(track) if key == "oneeuro" else filtering.butterworth(track)


def register(app: typer.Typer) -> None:
    @app.command("detect")
    def detect(
        input: Path = typer.Argument(..., help="A video file (MP4, MOV, AVI, WebM, ...)."),
        output: Path = typer.Option(..., "-o", "--output", help="Keypoint CSV to write (long form) + .json sidecar."),
        model: str = typer.Option(
            "markers",
            "--model",
            help="Pose model: 'markers' (default: the built-in colour-marker detector, for monocap synthetic "
            "renders only), an ONNX file, or a registry name. For real videos pass a real model, e.g. "
            "--model yolo11n-pose.onnx.",
        ),
        model_type: str | None = typer.Option(None, "--model-type", help="Model family, if not recognised."),
        detector: Path | None = typer.Option(None, "--detector", help="Person-detector ONNX for top-down models."),
        person: str | None = typer.Option(
            None,
            "--person",
            help="Who to follow: N (the N-th person from the left in the first frame, from 0) or a box "
            "x1,y1,x2,y2 in pixels. Default: the largest, most central person.",
        ),
        start: str | None = typer.Option(None, "--start", help="First frame: 120 or 120f (frame), 2.5s (seconds)."),
        end: str | None = typer.Option(None, "--end", help="Stop before this frame or time (same syntax)."),
        step: int = typer.Option(1, "--step", min=1, help="Keep every Nth frame."),
        filter: str = typer.Option("none", "--filter", help="2D smoothing: none, oneeuro, butterworth."),
        threads: int | None = typer.Option(None, "--threads", min=1, help="CPU threads for the model."),
    ) -> None:
        """Detect one person's 2D keypoints in a video and write them as a long CSV with a .json sidecar."""
        from capture import open_video
        from capture.detect import detect_video
        from capture.keypoint_files import sidecar_path, write_keypoints, write_sidecar
        from capture.models import load_model
        from capture.tracking import parse_person

        if filter.strip().lower().replace("-", "").replace("_", "") not in FILTERS:
            raise MonocapError(f"unknown --filter {filter!r}; valid: {', '.join(FILTERS)}")
        if output.suffix.lower() != ".csv":
            raise MonocapError(f"{output}: the keypoint output must be a .csv file (long form)")
        side = sidecar_path(output)
        inputs = [input, detector, Path(model) if Path(model).is_file() else None]
        check_not_input(output, inputs)
        check_not_input(side, inputs)
        choice = parse_person(person)
        reader = open_video(input, start=start, end=end, step=step)
        pose = load_model(
            model, model_type=model_type, detector=None if detector is None else str(detector), threads=threads
        )
        with progress_bar("detect", reader.frame_count) as advance:
            track, report = detect_video(reader, pose, person=choice, progress=advance)
        if report.skipped:
            shown = ", ".join(str(i) for i in report.skipped[:10]) + (" ..." if len(report.skipped) > 10 else "")
            typer.echo(f"warning: {len(report.skipped)} frames of {input} failed to decode: {shown}", err=True)
        track = apply_filter(track, filter)
        with atomic_output(output) as tmp, atomic_output(side) as tmp_side:
            write_keypoints(track, tmp, form="long", sidecar=False)
            write_sidecar(track, tmp_side)
        typer.echo(f"{report.summary()}")
        typer.echo(f"wrote {output} and {side}")
