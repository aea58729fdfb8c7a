"""`monocap fit KEYPOINTS -o OUT.bvh`: a keypoint track -> BVH on the target skeleton + ``OUT.fit.json``.

`fit` is declared at module level so that `monocap batch` takes its options (``--fps``, ``--size``, ``--layout``
for keypoint files) from this declaration; `fit_job` turns the option values into the `FitJob` that both run.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from .. import options as opt
from ..fit_job import FitJob, run_fit
from ..progress import progress_bar
from ..summaries import summary

JOB_OPTIONS = ("fps", "size", "layout")
"""The parameters of `fit` that are `FitJob` fields of the same name."""


def fit_job(values: Mapping[str, Any]) -> FitJob:
    """The `FitJob` of `fit`'s option values (by parameter name; ``force`` is the job's ``overwrite``)."""
    return FitJob(
        input=values["keypoints"],
        output=values["output"],
        setup=opt.fit_setup(values),
        overwrite=values["force"],
        **{name: values[name] for name in JOB_OPTIONS},
    )


@opt.with_lens_options(after="map_file")
def fit(
    keypoints: Path = typer.Argument(
        ..., metavar="KEYPOINTS", help="Keypoint file: long or wide CSV, or an OpenPose JSON folder."
    ),
    output: Path = typer.Option(..., "-o", "--output", help="BVH to write (+ OUT.fit.json diagnostics)."),
    skeleton: Path | None = opt.skeleton_option(),
    map_file: Path | None = opt.map_option(),
    fps: float | None = typer.Option(None, "--fps", help="Frame rate, when the keypoint file has no sidecar."),
    size: str | None = typer.Option(None, "--size", help="Image size WIDTHxHEIGHT, when there is no sidecar."),
    layout: str | None = typer.Option(None, "--layout", help="Keypoint layout (coco17, halpe26, ...)."),
    height: float | None = opt.height_option(),
    smooth: float = opt.smooth_option(),
    contacts: bool = opt.contacts_option(),
    slow_error: float | None = opt.slow_error_option(),
    fit_proportions: bool | None = opt.fit_proportions_option(),
    actor: Path | None = opt.actor_option(),
    retarget: bool = opt.retarget_option(),
    force: bool = opt.force_option(),
    **lens: Any,
) -> None:
    """Fit the target skeleton's motion to 2D keypoints and write it as BVH with a .fit.json sidecar."""
    outcome = run_fit(fit_job({**locals(), **lens}), lambda description, total: progress_bar(description, total))
    typer.echo(summary(outcome.result, list(outcome.written)))


def register(app: typer.Typer) -> None:
    app.command("fit")(fit)
