"""The `video` pipeline as one job: a video -> keypoints -> fit -> BVH on the target skeleton + the ``.fit.json``
sidecar.

`run_video` checks every option and path before any frame is decoded, chains the video through detection, optional
2D filtering and the fit (`fitting.fit_track`; the solver's warm-up runs in a thread during detection), then writes
every output (BVH, sidecar, actor profile, keypoint CSV when asked, preview video when asked) together at the end:
each through `atomic_output`, so an error or Ctrl-C at any stage leaves none of them. `monocap video`, `monocap
demo`, `monocap calibrate` and `monocap batch` run it; progress goes through a `Bars` factory (`quiet_bars` draws
nothing).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import bvh
from capture import Camera, Track2D

from .actor import actor_profile
from .errors import MonocapError
from .fit_outputs import fit_outputs, fit_report, write_json
from .fit_setup import FitSetup, camera_for, check_map_file, fit_config
from .fitting import fit_track, load_target, prepare_target
from .model_choice import check_model_files, choose_model, load_pose_model
from .options import apply_filter, check_filter, model_path
from .outputs import Named, atomic_output, check_outputs
from .progress import Bars, ProgressCallback, quiet_bars
from .runtime import WarmUps
from .summaries import plural


@dataclass(frozen=True, kw_only=True)
class VideoOptions:
    """The options of a run that detects and fits a video's people, shared by `VideoJob` and
    `monocap.people.PeopleJob` (see the commands' help for each)."""

    model: str = "auto"
    model_type: str | None = None
    detector: Path | None = None
    start: str | None = None
    end: str | None = None
    step: int = 1
    filter: str = "none"
    threads: int | None = None
    setup: FitSetup = field(default_factory=FitSetup)
    preview: Path | None = None

    def options_json(self) -> dict[str, Any]:
        """Every field but the setup, paths as text (the sidecars' ``options`` add the setup's)."""
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items() if k != "setup"}


@dataclass(frozen=True)
class VideoJob(VideoOptions):
    """A `monocap video` run: input, output and every option (see the command's help for each).

    ``overwrite``: replace outputs that exist already (as library callers always could); `monocap video` passes its
    ``--force`` here, so without it an existing output is refused before any work.
    """

    input: Path
    output: Path
    person: str | None = None
    keypoints_out: Path | None = None
    overwrite: bool = True

    def to_json(self) -> dict[str, Any]:
        return {**self.options_json(), **self.setup.to_json()}


@dataclass(frozen=True)
class VideoOutcome:
    """What `run_video` did: the track, the detection report, the fit, the files written, seconds per stage
    (``load``, ``detect`` (decode included), ``fit``, ``write``, ``preview``) and the model ``--model`` chose."""

    track: Track2D
    report: Any
    result: Any
    written: tuple[Path, ...]
    timings: dict[str, float]
    model: Any = None  # a `model_choice.ModelChoice`


def _outputs(job: VideoJob) -> list[Named]:
    """Every file the job writes, labelled, in the order of `run_video`'s writes (BVH, its sidecar, the actor
    profile, keypoints, their sidecar, preview; None where not asked)."""
    from capture import sidecar_path

    kp = job.keypoints_out
    kp_side = None if kp is None else sidecar_path(kp)
    return [
        *fit_outputs(job.output),
        ("--keypoints-out", kp),
        (f"the sidecar of --keypoints-out {kp}", kp_side),
        ("--preview", job.preview),
    ]


def _output_paths(job: VideoJob) -> list[Path | None]:
    return [None if p is None else Path(p) for _, p in _outputs(job)]


def check_video_job(job: VideoJob) -> None:
    """MonocapError (one line) for a bad option, input or output path of ``job``, before any frame is decoded."""
    check_filter(job.filter)
    job.setup.check()
    if job.output.suffix.lower() != ".bvh":
        raise MonocapError(f"{job.output}: the output must be a .bvh file")
    if job.keypoints_out is not None and job.keypoints_out.suffix.lower() != ".csv":
        raise MonocapError(f"{job.keypoints_out}: --keypoints-out must be a .csv file (long form)")
    if job.preview is not None and job.preview.suffix.lower() != ".mp4":
        raise MonocapError(f"{job.preview}: --preview must be an .mp4 file")
    inputs = [("the video", job.input), ("--detector", job.detector), ("--model", model_path(job.model))]
    check_outputs(_outputs(job), [*inputs, *job.setup.inputs()], force=job.overwrite)
    check_model_files(job.model, None if job.detector is None else str(job.detector))
    if job.setup.joint_map is not None:
        check_map_file(job.setup.joint_map)


def preview_frames(job: VideoJob, frames: int) -> Iterator[np.ndarray]:
    """The video's frames again (same start/end/step), one per track row ``[height, width, 3]`` BGR; a row whose
    frame failed to decode repeats the previous frame (black at the start)."""
    from capture import open_video

    reader = open_video(job.input, start=job.start, end=job.end, step=job.step)
    row, last = 0, None
    for index, frame in reader:
        target = (index - reader.start) // reader.step
        while row < target and row < frames:
            yield np.zeros_like(frame) if last is None else last
            row += 1
        if row >= frames:
            return
        yield frame
        last, row = frame, row + 1


def _write_preview(job: VideoJob, result: Any, track: Track2D, tmp: str, progress: ProgressCallback) -> None:
    from .preview import write_preview

    world = result.motion.world_positions()
    write_preview(
        preview_frames(job, track.num_frames),
        tmp,
        fps=track.fps,
        track=track,
        fitted_xy=result.camera.project(world),
        parents=result.motion.skeleton.parents,
        fitted_world=world,
        progress=progress,
        planted=planted_joints(result),
    )


def planted_joints(result: Any) -> np.ndarray:
    """``[frames, joints]``: the joints the fit held planted (`solver.FitDiagnostics.planted`, by keypoint, mapped
    to the joints the keypoints sit on)."""
    sk = result.motion.skeleton
    out = np.zeros((result.motion.num_frames, sk.num_joints), dtype=bool)
    entries = result.joint_map.as_dict()
    for name, frames in result.diagnostics.planted.items():
        out[:, sk.index(entries[name].joint)] |= frames
    return out


def run_video(
    job: VideoJob,
    bars: Bars = quiet_bars,
    warn: Callable[[str], None] | None = None,
    *,
    load_model: Callable[..., Any] | None = None,
) -> VideoOutcome:
    """Video -> keypoints -> fit -> BVH + sidecar (+ keypoint CSV, + preview): everything written at the end.

    ``load_model``: called as `model_choice.load_pose_model` is (the default), for a caller that keeps models loaded
    across videos (`monocap batch`'s workers)."""
    from capture import detect_video, open_video, write_keypoints, write_sidecar
    from capture.tracking import parse_person

    check_video_job(job)  # every option, input and output path before any frame is decoded
    person = parse_person(job.person)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    motion = load_target(job.setup)  # a broken --skeleton file, before the video is opened
    if job.setup.camera is not None:
        Camera.load(job.setup.camera)  # a missing or broken camera file, before the video is even opened
    reader = open_video(job.input, start=job.start, end=job.end, step=job.step)
    camera_for(job.setup.camera, reader.width, reader.height, what="the video's frames")
    choice = choose_model(job.model, job.input, reader)
    job = replace(job, setup=choice.setup_for(job.setup))
    model = (load_model or load_pose_model)(
        choice,
        model_type=job.model_type,
        detector=None if job.detector is None else str(job.detector),
        threads=job.threads,
    )
    target = prepare_target(job.setup, model.layout, motion)  # checked once, for the warm-up and the fit
    timings["load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    # the fit's imports and compiled solves (about 3.5 s in a new process) load while the video is detected
    warming = WarmUps()
    with warming.stopped_on_error():
        warming.start(target.motion, model.layout, target.joint_map, fit_config(job.setup))
        with bars("detect", reader.frame_count) as advance:
            track, report = detect_video(reader, model, person=person, progress=advance)
    if report.skipped and warn is not None:
        shown = ", ".join(str(i) for i in report.skipped[:10]) + (" ..." if len(report.skipped) > 10 else "")
        warn(f"{plural(len(report.skipped), 'frame')} of {job.input} failed to decode and were skipped: {shown}")
    track = apply_filter(track, job.filter)
    timings["detect"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    warming.join()
    with bars("fit", track.num_frames) as advance:
        result = fit_track(track, job.setup, advance, source=str(job.input), target=target)
    timings["fit"] = time.perf_counter() - t0
    paths = _output_paths(job)
    detection = {
        "model": report.model,
        "frames": report.frames,
        "found": report.found,
        "person": report.person,
        "skipped_frames": list(report.skipped),
        "missing_rows": list(report.missing),
        "start_frame": reader.start,
        "step": reader.step,
    }
    sidecar = fit_report(
        result,
        track,
        job.setup,
        command="video",
        inputs={"video": str(job.input), "model": choice.spec},
        options=job.to_json(),
        detection=detection,
        outputs=[str(p) for p in paths if p is not None],
    )
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        tmp = [None if p is None else stack.enter_context(atomic_output(p)) for p in paths]
        bvh.dump(result.motion, tmp[0])
        write_json(sidecar, tmp[1])
        write_json(actor_profile(result), tmp[2])
        if tmp[3] is not None:
            write_keypoints(track, tmp[3], form="long", sidecar=False)
            write_sidecar(track, tmp[4])
        timings["write"] = time.perf_counter() - t0
        if tmp[5] is not None:
            t1 = time.perf_counter()
            with bars("preview", track.num_frames) as advance:
                _write_preview(job, result, track, tmp[5], advance)
            timings["preview"] = time.perf_counter() - t1
    return VideoOutcome(track, report, result, tuple(p for p in paths if p is not None), timings, choice)
