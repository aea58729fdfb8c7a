"""The `fit` pipeline as one job: a keypoint file -> BVH on the target skeleton + the ``.fit.json`` sidecar.

`monocap fit` runs one `FitJob`; `monocap batch` runs one per keypoint file it is given. `run_fit` checks every
option and path before it reads the keypoints, and writes the BVH and its sidecar together at the end (each through
`outputs.atomic_output`, so an error or Ctrl-C leaves neither).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .actor import actor_path
from .errors import MonocapError
from .fit_outputs import fit_outputs, fit_report, fit_sidecar_path, write_fit
from .fit_setup import FitSetup
from .fitting import fit_track
from .options import parse_size
from .outputs import check_outputs
from .progress import Bars, quiet_bars


@dataclass(frozen=True)
class FitJob:
    """A `monocap fit` run: input, output and every option (see the command's help for each).

    Attributes:
        input: the keypoint file (long or wide CSV, an OpenPose JSON file or folder).
        output: the BVH to write (its sidecar ``OUT.fit.json`` beside it).
        setup: the fit's options (target skeleton, joint map, camera or lens, stature, smoothing, contacts).
        fps: frames per second, when the keypoint file has no sidecar (``--fps``).
        size: image size ``WIDTHxHEIGHT`` in pixels, when there is no sidecar (``--size``).
        layout: keypoint layout name (``--layout``; None: from the sidecar or the keypoint names).
        overwrite: replace outputs that exist already (``--force``); without it an existing output is refused
            before any work.
    """

    input: Path
    output: Path
    setup: FitSetup = field(default_factory=FitSetup)
    fps: float | None = None
    size: str | None = None
    layout: str | None = None
    overwrite: bool = True

    def to_json(self) -> dict[str, Any]:
        """The options as the sidecar records them."""
        return {**self.setup.to_json(), "fps": self.fps, "size": self.size, "layout": self.layout}


@dataclass(frozen=True)
class FitOutcome:
    """What `run_fit` did: the track read, the fit (a `solver.FitResult`) and the files written."""

    track: Any
    result: Any
    written: tuple[Path, ...]


def fit_job_outputs(job: FitJob) -> list[Path]:
    """Every file ``job`` writes: the BVH, its sidecar and the actor profile."""
    return [job.output, fit_sidecar_path(job.output), actor_path(job.output)]


def check_fit_job(job: FitJob) -> tuple[int | None, int | None]:
    """MonocapError (one line) for a bad option or path of ``job``, before the keypoints are read; returns the
    ``--size`` as (width, height), each None when not given."""
    from capture import sidecar_path

    job.setup.check()
    if job.output.suffix.lower() != ".bvh":
        raise MonocapError(f"{job.output}: the output must be a .bvh file")
    size = parse_size(job.size)
    inputs = [("the keypoint file", job.input), ("the keypoint file's sidecar", sidecar_path(job.input))]
    check_outputs(fit_outputs(job.output), [*inputs, *job.setup.inputs()], force=job.overwrite)
    return size


def run_fit(job: FitJob, bars: Bars = quiet_bars) -> FitOutcome:
    """Keypoint file -> fit -> BVH + sidecar (progress: one bar of the track's frames)."""
    from capture import read_keypoints

    width, height = check_fit_job(job)
    track = read_keypoints(job.input, fps=job.fps, width=width, height=height, layout=job.layout)
    with bars("fit", track.num_frames) as advance:
        result = fit_track(track, job.setup, advance, source=str(job.input))
    report = fit_report(
        result,
        track,
        job.setup,
        command="fit",
        inputs={"keypoints": str(job.input)},
        options=job.to_json(),
        outputs=[str(p) for p in fit_job_outputs(job)],
    )
    written = write_fit(result, job.output, report)
    return FitOutcome(track, result, tuple(written))
