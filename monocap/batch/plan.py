"""A batch's clips and their outputs, checked before any work: names mirrored under the output folder, no two
clips on one output, no output over an input, the folder rule, and what ``--resume`` may skip.

Outputs mirror the inputs' names below the folder the inputs have in common: ``shoot/day1/take3.mp4`` given as
``shoot/`` (or ``shoot/*/*.mp4``) -> ``OUTDIR/day1/take3.bvh`` with ``take3.fit.json`` beside it, as `monocap video`
writes them; with ``--keypoints-out``, ``take3.keypoints.csv`` and its sidecar ``take3.keypoints.json``; with
``--preview``, ``take3.preview.mp4``. A manifest's ``output`` column names the BVH instead (relative to OUTDIR).
The folder itself follows the rule of every folder command (`outputs.check_output_folder`): new, empty, or written
by an earlier batch (``summary.json`` in it, nothing but its outputs).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from ..actor import actor_path
from ..errors import MonocapError
from ..fit_job import FitJob, check_fit_job
from ..fit_outputs import fit_sidecar_path
from ..outputs import check_output_folder
from ..video_job import VideoJob, check_video_job
from .inputs import Source, shown

SUMMARY_NAMES = ("summary.csv", "summary.json")
MARKER = "summary.json"
Job = VideoJob | FitJob


@dataclass(frozen=True)
class Clip:
    """One clip of a batch, as a worker receives it.

    Attributes:
        index: its place among the batch's clips (the summary's order).
        input: the input as the user would name it (relative to the current folder when inside it).
        origin: where it was named, for messages (a manifest's ``file:line``, or the input).
        kind: ``"video"`` or ``"keypoints"``.
        job: what runs: a `video_job.VideoJob` or a `fit_job.FitJob`, every path absolute, outputs overwritten
            (whether a clip runs at all is decided before: `plan_batch`).
        output: its BVH, relative to the output folder (``/``-separated).
        outputs: every file it writes (absolute): the BVH, its sidecar, and the keypoints and preview when asked.
    """

    index: int
    input: str
    origin: str
    kind: str
    job: Job
    output: str
    outputs: tuple[Path, ...]


@dataclass(frozen=True)
class Plan:
    """What a batch will do: its output folder (absolute), every clip in order, those to convert, and those skipped
    by ``--resume`` with the content of their sidecar (frames, reprojection RMSE, ... from the earlier run)."""

    outdir: Path
    clips: tuple[Clip, ...]
    to_run: tuple[Clip, ...]
    skipped: tuple[tuple[Clip, dict[str, Any]], ...]
    new_folders: tuple[Path, ...]  # output folders that do not exist yet (removed at the end if still empty)


def mirrored(source: Source, common: Path) -> str:
    """The output BVH of ``source`` relative to the output folder: its path below ``common``, suffix ``.bvh``."""
    rel = PurePosixPath(*source.path.relative_to(common).parts)
    return str(rel.with_suffix(".bvh") if rel.suffix else rel.with_name(rel.name + ".bvh"))


def clip_outputs(bvh_path: Path, *, keypoints: bool, preview: bool) -> tuple[Path, ...]:
    """Every file a clip writes for its BVH ``bvh_path``, in `run_video`'s order (see the module docstring)."""
    from capture import sidecar_path

    stem = bvh_path.with_suffix("")
    paths = [bvh_path, fit_sidecar_path(bvh_path), actor_path(bvh_path)]
    if keypoints:
        kp = stem.with_name(stem.name + ".keypoints.csv")
        paths += [kp, sidecar_path(kp)]
    if preview:
        paths.append(stem.with_name(stem.name + ".preview.mp4"))
    return tuple(paths)


def _output_name(source: Source, common: Path) -> str:
    if source.output is None:
        return mirrored(source, common)
    rel = PurePosixPath(source.output.replace("\\", "/"))
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        raise MonocapError(
            f"{source.origin}: output {source.output!r}: give a path relative to the output folder (-o), inside it"
        )
    return str(rel)


def read_sidecar(path: Path) -> dict[str, Any] | None:
    """A fit's sidecar as a dict, or None when it is missing or not a complete one (no ``frames``)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return data if isinstance(data, dict) and "frames" in data else None


def is_complete(clip: Clip) -> dict[str, Any] | None:
    """The sidecar of ``clip`` when every one of its outputs exists (each was written whole, through a rename) and
    the sidecar reads; None otherwise."""
    if not all(p.is_file() for p in clip.outputs):
        return None
    return read_sidecar(clip.outputs[1])


def _check_paths(clips: Sequence[Clip]) -> None:
    """MonocapError when two clips would write one file, or a clip would write over any clip's input."""
    written: dict[Path, Clip] = {}
    for clip in clips:
        for path in clip.outputs:
            key = path.resolve()
            other = written.get(key)
            if other is not None:
                raise MonocapError(
                    f"{shown(path)}: {other.origin} and {clip.origin} would both write this file; rename one of "
                    "them, or give each its own output in a manifest (input,output,...)"
                )
            written[key] = clip
    for clip in clips:
        inputs = [clip.job.input, *(p for _, p in clip.job.setup.inputs() if p is not None)]
        for path in inputs:
            other = written.get(Path(path).resolve())
            if other is not None:
                raise MonocapError(
                    f"{shown(Path(path))}: the output of {other.origin} would overwrite this input of {clip.origin}; "
                    "choose another output folder"
                )


def _check_job(clip: Clip) -> None:
    try:
        if isinstance(clip.job, VideoJob):
            check_video_job(clip.job)
        else:
            check_fit_job(clip.job)
    except MonocapError as err:
        where = f"{clip.origin}: " if clip.origin != clip.input else ""
        raise MonocapError(f"{where}{err}") from None


def _new_folders(clips: Sequence[Clip], outdir: Path) -> list[Path]:
    folders = set()
    for clip in clips:
        for path in clip.outputs:
            folder = path.parent
            while folder != outdir.parent and not folder.exists():
                folders.add(folder)
                folder = folder.parent
    return sorted(folders, key=lambda p: len(p.parts), reverse=True)


def plan_batch(
    sources: Sequence[Source],
    outdir: Path,
    make_job: Callable[[Source, Path], Job],
    *,
    keypoints: bool = False,
    preview: bool = False,
    resume: bool = False,
    force: bool = False,
) -> Plan:
    """The clips of ``sources`` with their outputs under ``outdir`` (absolute), checked (see the module docstring);
    ``make_job(source, bvh_path)`` builds a clip's job from its options. MonocapError, before any work, for a clash
    of paths, a folder that holds anything else, an earlier batch's folder without ``--resume`` or ``--force``, or
    any clip's bad option (named by its manifest line)."""
    common = Path(os.path.commonpath([str(s.base) for s in sources]))
    clips = []
    for index, source in enumerate(sources):
        name = _output_name(source, common)
        bvh_path = outdir / name
        is_video = source.kind == "video"
        outputs = clip_outputs(bvh_path, keypoints=keypoints and is_video, preview=preview and is_video)
        clips.append(
            Clip(index, shown(source.path), source.origin, source.kind, make_job(source, bvh_path), name, outputs)
        )
    _check_paths(clips)
    own = {*SUMMARY_NAMES, *(p.relative_to(outdir).parts[0] for clip in clips for p in clip.outputs)}
    inputs = [("an input", clip.job.input) for clip in clips]
    check_output_folder(outdir, own, command="batch", marker=MARKER, force=True, inputs=inputs)
    if outdir.is_dir() and any(not p.name.startswith(".") for p in outdir.iterdir()) and not (resume or force):
        raise MonocapError(
            f"{outdir}: the folder holds an earlier monocap batch's output; pass --resume to convert only the clips "
            "whose outputs are not complete, or --force to convert every clip again"
        )
    for clip in clips:
        _check_job(clip)
    skipped, to_run = [], []
    for clip in clips:
        sidecar = is_complete(clip) if resume else None
        if sidecar is not None:
            skipped.append((clip, sidecar))
        else:
            to_run.append(clip)
    return Plan(outdir, tuple(clips), tuple(to_run), tuple(skipped), tuple(_new_folders(clips, outdir)))


def _temporary_name(path: Path) -> re.Pattern[str]:
    """The names `outputs.atomic_output` gives the temporary files of ``path`` (``.STEM.XXXXXXXX.SUFFIX``: Python's
    `tempfile` draws 8 characters of ``[a-z0-9_]``), and nothing else: another output's stem would make the middle
    longer."""
    return re.compile(re.escape(f".{path.stem}.") + r"[a-z0-9_]{8}" + re.escape(path.suffix))


def remove_partial(clip: Clip) -> list[Path]:
    """Remove the temporary files a clip's attempt left when its worker died or was stopped (an attempt that ends
    by itself removes its own); returns those removed. Call only while no attempt of the clip is running."""
    removed = []
    for path in clip.outputs:
        pattern = _temporary_name(path)
        with contextlib.suppress(OSError):
            for entry in path.parent.iterdir():
                if pattern.fullmatch(entry.name):
                    with contextlib.suppress(OSError):
                        entry.unlink()
                        removed.append(entry)
    return removed


def remove_empty_folders(folders: Sequence[Path]) -> None:
    """Remove those of ``folders`` (deepest first: `Plan.new_folders`) that are empty: made for clips that failed."""
    for folder in folders:
        with contextlib.suppress(OSError):
            folder.rmdir()
