"""`monocap batch INPUTS... -o OUTDIR`: many clips at once, on Ray (this machine, or a cluster with ``--address``).

The command takes every option of `monocap video` and, for keypoint files, those of `monocap fit` that video lacks
(``--fps``, ``--size``, ``--layout``), from those commands' own declarations: its signature is built from theirs
(`_parameters`), so an option added to either is a batch option too. ``--keypoints-out`` and ``--preview``, which
name one file in `monocap video`, are flags here (each clip's file beside its BVH). A manifest's option columns are
read by the same declarations' types (`_row_values`). See `monocap.batch` for the rest.
"""

from __future__ import annotations

import functools
import inspect
import os
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from .. import options as opt
from ..errors import EXIT_OK, MonocapError
from ..summaries import plural
from .fit import fit, fit_job
from .video import video, video_job

NOT_TAKEN = {"input", "keypoints", "output", "keypoints_out", "preview", "force", "people"}
"""Parameters of `video` and `fit` that the batch declares itself (one file each there, many here), or does not
take: ``--people`` (a folder of files per clip; not a batch option yet)."""


def _own_parameters() -> list[inspect.Parameter]:
    def param(name: str, annotation: Any, default: Any) -> inspect.Parameter:
        return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)

    return [
        inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context),
        param(
            "inputs",
            list[str],
            typer.Argument(
                ...,
                metavar="INPUTS",
                help="Videos, keypoint files, folders of them (searched at any depth), globs ('shoot/*.mp4'), or a "
                "manifest CSV (input,output,skeleton,camera,... one clip per row).",
            ),
        ),
        param(
            "outdir",
            Path,
            typer.Option(
                ...,
                "-o",
                "--output",
                help="Output folder: each clip's BVH (+ .fit.json) at its input's name, summary.csv and "
                "summary.json. New or empty, or one an earlier batch wrote (with --resume or --force).",
            ),
        ),
        param(
            "address",
            str | None,
            typer.Option(
                None,
                "--address",
                help="Join a running Ray cluster: auto (the one started on this machine with ray start) or "
                "HOST:PORT of its head. Default: a local Ray instance on this machine, on 127.0.0.1 only.",
            ),
        ),
        param(
            "workers",
            int | None,
            typer.Option(
                None, "--workers", min=1, help="Workers (one clip at a time each). Default: one per CPU core."
            ),
        ),
        param(
            "resume",
            bool,
            typer.Option(
                False, "--resume", help="Skip the clips whose outputs are complete already; convert the rest."
            ),
        ),
        param("force", bool, opt.force_option(help="Convert every clip again, replacing its outputs.")),
        param(
            "keypoints_out",
            bool,
            typer.Option(
                False,
                "--keypoints-out",
                help="Also save each video's detected keypoints: NAME.keypoints.csv (+ .json) beside its BVH.",
            ),
        ),
        param(
            "preview",
            bool,
            typer.Option(False, "--preview", help="Also write each video's preview: NAME.preview.mp4 beside its BVH."),
        ),
    ]


@functools.cache
def _taken_parameters() -> tuple[inspect.Parameter, ...]:
    """`video`'s options, then those of `fit` that `video` lacks, as declared there (less `NOT_TAKEN`)."""
    taken: dict[str, inspect.Parameter] = {}
    for command in (video, fit):
        for name, p in inspect.signature(command, eval_str=True).parameters.items():
            if name not in NOT_TAKEN and name not in taken:
                taken[name] = p.replace(kind=inspect.Parameter.KEYWORD_ONLY)
    return tuple(taken.values())


def _parameters() -> list[inspect.Parameter]:
    return [*_own_parameters(), *_taken_parameters()]


def _is_path(annotation: Any) -> bool:
    return annotation is Path or Path in typing.get_args(annotation)


def _absolute(value: Any) -> Any:
    return Path(os.path.abspath(os.path.expanduser(value))) if value is not None else None


def _with_absolute_paths(values: Mapping[str, Any], folder: Path | None = None) -> dict[str, Any]:
    """The option values with every path absolute (relative ones from ``folder``, default the current folder); the
    model too when it names a file."""
    out = dict(values)
    for p in _taken_parameters():
        if _is_path(p.annotation) and out.get(p.name) is not None:
            out[p.name] = _absolute(Path(folder or ".") / out[p.name])
    model = out.get("model")
    if isinstance(model, str) and opt.model_path(str(Path(folder or ".") / model)) is not None:
        out["model"] = str(_absolute(Path(folder or ".") / model))
    return out


def _columns(ctx: typer.Context) -> dict[str, Any]:
    """The batch's options a manifest column may give, by column name: each option's first long name without
    its dashes (``-`` read as ``_``: ``focal_35mm``, ``map``, ``contacts``)."""
    taken = {p.name for p in _taken_parameters()}
    columns: dict[str, Any] = {}
    for param in ctx.command.params:
        if param.name in taken:
            long = next(name for name in param.opts if name.startswith("--"))
            columns[long[2:].replace("-", "_")] = param
    return columns


def _row_values(source: Any, ctx: typer.Context) -> dict[str, Any]:
    """A manifest row's options, converted by the declarations' own types; MonocapError naming the row."""
    if not source.options:
        return {}
    columns = _columns(ctx)
    values: dict[str, Any] = {}
    for column, text in source.options:
        param = columns.get(column)
        if param is None:
            raise MonocapError(
                f"{source.origin}: unknown column {column!r}; valid: input, output, {', '.join(sorted(columns))}"
            )
        try:
            values[str(param.name)] = param.process_value(ctx, text)
        except typer.BadParameter as err:
            raise MonocapError(f"{source.origin}: column {column}: {err.format_message()}") from None
    return _with_absolute_paths(values, source.folder)


def _job_maker(values: Mapping[str, Any], keypoints_out: bool, preview: bool, ctx: typer.Context) -> Any:
    common = _with_absolute_paths(values)

    def make(source: Any, bvh_path: Path) -> Any:
        merged = {**common, **_row_values(source, ctx)}
        if source.kind == "keypoints":
            return fit_job({**merged, "keypoints": source.path, "output": bvh_path, "force": True})
        stem = bvh_path.with_suffix("")
        kp = stem.with_name(stem.name + ".keypoints.csv") if keypoints_out else None
        pv = stem.with_name(stem.name + ".preview.mp4") if preview else None
        threads = merged.get("threads") or 1  # the worker's one CPU, unless --threads says otherwise
        return video_job(
            {**merged, "input": source.path, "output": bvh_path, "keypoints_out": kp, "preview": pv, "force": True}
            | {"threads": threads}
        )

    return make


def batch(**values: Any) -> int:
    """Convert many clips at once (videos, or keypoint files), on Ray: here, or on a cluster with --address."""
    from ..batch import EngineSettings, find_sources, plan_batch, run_batch

    ctx = values.pop("ctx")
    inputs, outdir = values.pop("inputs"), _absolute(values.pop("outdir"))
    address, workers = values.pop("address"), values.pop("workers")
    resume, force = values.pop("resume"), values.pop("force")
    keypoints_out, preview = values.pop("keypoints_out"), values.pop("preview")
    if resume and force:
        raise MonocapError("--resume and --force are mutually exclusive: skip the complete clips, or convert all again")
    sources = find_sources(inputs, exclude=outdir)
    plan = plan_batch(
        sources,
        outdir,
        _job_maker(values, keypoints_out, preview, ctx),
        keypoints=keypoints_out,
        preview=preview,
        resume=resume,
        force=force,
    )
    recorded = {
        "inputs": list(inputs),
        "output": str(outdir),
        "address": address,
        "workers": workers,
        "resume": resume,
        "force": force,
        "keypoints_out": keypoints_out,
        "preview": preview,
        **{k: (str(v) if isinstance(v, Path) else v) for k, v in values.items()},
    }
    outcome = run_batch(plan, EngineSettings(address=address, workers=workers), recorded)
    rate = outcome.frames / outcome.seconds if outcome.seconds > 0 else 0.0
    typer.echo(
        f"batch: {outcome.done} of {plural(len(plan.clips), 'clip')} converted, {outcome.failed} failed, "
        f"{outcome.skipped} skipped (complete already) in {outcome.seconds:.1f} s ({outcome.frames} frames, "
        f"{rate:.1f} frames/s); summary in {plan.outdir / 'summary.csv'}"
    )
    if outcome.exit_code != EXIT_OK:
        failed = [row["input"] for row in outcome.rows if row["status"] == "failed"]
        names = ", ".join(failed[:5]) + (f" and {len(failed) - 5} more" if len(failed) > 5 else "")
        typer.echo(
            f"monocap: error: {outcome.failed} of {plural(len(plan.clips), 'clip')} failed: {names} "
            f"(see {plan.outdir / 'summary.csv'})",
            err=True,
        )
    return outcome.exit_code


batch.__signature__ = inspect.Signature(_parameters())  # type: ignore[attr-defined]


def register(app: typer.Typer) -> None:
    app.command("batch")(batch)
