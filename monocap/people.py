"""Several people in one video (``--people``): everyone tracked (`capture.detect_people`), each fitted in one camera
and one world, every file written into one folder at the end.

**One camera, one world.** The person with the most evidence (`evidence`: confident keypoint observations times
their size in pixels, weighted by how much their distance from the camera changes) is fitted first, as a one-person
video is: the focal length is estimated from their track (or taken from ``--fov`` / ``--focal`` ...), and the solver
sets up its world from them (Y up, the floor at y = 0 under their feet). Everyone else is then fitted with the
camera that fit returned (intrinsics and extrinsics), so their motions are in the same world: a person farther away
is farther away, not smaller. With ``--camera`` every fit uses that camera. (`solver.fit` estimates a camera from
one track; a camera estimated from everyone at once would need a solver entry point taking several tracks. On the
two walkers of `benchmarks/accuracy/people.py`, each one's own estimate was off alike, 1443 and 1466 px against
1372.5, so pooling the two would not have helped there.)

**Frames.** Each person is fitted over their span, from the first frame they are seen to the last (frames in between
where they are hidden are bridged by the solver and flagged ``bridged``); their BVH still has one frame per frame of
the clip, so every person's file starts at the clip's first frame: before their span it holds their first fitted
pose, after it their last, those frames flagged ``unseen`` in the sidecar. The sidecar's ``person`` says on which
frames the person was seen (``seen``: runs of frames), the span fitted, the fragments joined and who set the camera.

Files in the output folder (``-o DIR``): per person ``person_<id>.csv`` + ``person_<id>.json`` (the keypoints, long
CSV and its sidecar; what `monocap fit` reads), ``person_<id>.bvh`` + ``person_<id>.fit.json`` (`monocap video`
only), and ``people.json`` (everyone tracked, kept or not, with their frames; the camera and who set it). The folder
follows the one rule for folders (`monocap.outputs.check_output_folder`); files of an earlier run that this one does
not write again are removed once everything is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import bvh
from capture import Track2D

from . import __version__
from .errors import MonocapError
from .fit_outputs import fit_report, write_json
from .fit_setup import FitSetup, camera_for, check_map_file, fit_config
from .fitting import FitTarget, prepare_target
from .outputs import Named, atomic_output, check_output_folder, check_outputs
from .progress import Bars, quiet_bars
from .runtime import WarmUps, configure_solver
from .video_job import VideoOptions

MARKER = "people.json"
PERSON_FILE = re.compile(r"person_[0-9]+\.(csv|json|bvh|fit\.json)")
DEPTH_FLOOR = 0.1  # `evidence` of a person whose distance does not change, relative to its depth cue


def person_files(folder: Path, pid: int, fit: bool) -> dict[str, Path]:
    """The files of person ``pid`` in ``folder``: ``csv``, ``json`` (its sidecar) and, for a fit, ``bvh``, ``fit``."""
    files = {"csv": folder / f"person_{pid}.csv", "json": folder / f"person_{pid}.json"}
    if fit:
        files.update(bvh=folder / f"person_{pid}.bvh", fit=folder / f"person_{pid}.fit.json")
    return files


@dataclass(frozen=True)
class PeopleJob(VideoOptions):
    """A ``monocap video --people`` (``fit=True``) or ``monocap detect --people`` run; options as the commands'.

    ``output`` is the folder; ``people`` the ``--people`` text (`capture.people.parse_people`).
    """

    input: Path
    output: Path
    people: str
    fit: bool = True
    overwrite: bool = False

    @property
    def command(self) -> str:
        return "video" if self.fit else "detect"

    def to_json(self) -> dict[str, Any]:
        return {**self.options_json(), **(self.setup.to_json() if self.fit else {})}


@dataclass(frozen=True)
class PeopleOutcome:
    """What `run_people` did: the people kept, the detection report, each one's fit (by identity; empty for
    detect), who set the camera, the files written and seconds per stage."""

    people: tuple[Any, ...]  # capture.people.PersonTrack
    report: Any  # capture.detect_people.PeopleReport
    results: dict[int, Any]
    camera_from: int | None
    written: tuple[Path, ...]
    timings: dict[str, float]
    model: Any = None  # model_choice.ModelChoice


def _own_names(job: PeopleJob) -> list[str]:
    folder = job.output
    names = [MARKER]
    if folder.is_dir():
        names += [p.name for p in folder.iterdir() if PERSON_FILE.fullmatch(p.name)]
    if not job.fit:
        names = [n for n in names if not n.endswith((".bvh", ".fit.json"))]
    if job.preview is not None and job.preview.parent.resolve() == folder.resolve():
        names.append(job.preview.name)
    return names


def check_people_job(job: PeopleJob) -> None:
    """Every option, input and output of ``job`` before any frame is decoded (MonocapError, one line)."""
    from capture.people import parse_people

    from .model_choice import check_model_files
    from .options import check_filter, model_path

    check_filter(job.filter)
    parse_people(job.people)
    if job.fit:
        job.setup.check()
        if job.setup.fit_proportions or job.setup.actor is not None:
            given = "--fit-proportions" if job.setup.fit_proportions else "--actor"
            raise MonocapError(
                f"{given} is for one person: with --people every person is fitted on the target skeleton; convert "
                "one person with --person and --fit-proportions (or --actor), or give --height"
            )
    if job.output.suffix.lower() in (".bvh", ".csv"):
        raise MonocapError(
            f"{job.output}: with --people, -o is a folder (one file per person goes there); e.g. -o {job.output.stem}/"
        )
    if job.preview is not None and job.preview.suffix.lower() != ".mp4":
        raise MonocapError(f"{job.preview}: --preview must be an .mp4 file")
    inputs: list[Named] = [("the video", job.input), ("--detector", job.detector), ("--model", model_path(job.model))]
    if job.fit:
        inputs += job.setup.inputs()
    check_output_folder(
        job.output, _own_names(job), command=f"{job.command} --people", marker=MARKER, force=job.overwrite,
        inputs=inputs,
    )  # fmt: skip
    if job.preview is not None and job.preview.parent.resolve() != job.output.resolve():
        check_outputs([("--preview", job.preview)], inputs, force=job.overwrite)
    check_model_files(job.model, None if job.detector is None else str(job.detector))
    if job.fit and job.setup.joint_map is not None:
        check_map_file(job.setup.joint_map)


def evidence(track: Track2D) -> float:
    """How much a track says about the camera: its confident keypoint observations (score >= 0.3) times its median
    keypoint-box size in pixels (a bigger person's keypoints are more precise) times ``DEPTH_FLOOR +`` its depth
    cue: the spread (90th - 10th percentile) of the log of its torso's length in pixels (mid-shoulders to mid-hips)
    over the frames showing both shoulders and hips. A focal length shows in how a person's size changes with their
    distance, and one who walks toward or away from the camera shows it; one standing still facing it hardly
    does (measured in `benchmarks/accuracy/people.py`: a person doing jumping jacks in place gives a focal length
    27% off)."""
    ok = np.nan_to_num(track.score) >= 0.3
    rows = ok.sum(axis=1) >= 2
    if not rows.any():
        return 0.0
    xy = np.where(ok[rows][..., None], track.xy[rows], np.nan)
    size = np.sqrt(np.prod(np.nanmax(xy, axis=1) - np.nanmin(xy, axis=1), axis=1))
    names = track.layout.keypoints
    cue = 0.0
    if all(k in names for k in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")):
        sh = [names.index("left_shoulder"), names.index("right_shoulder")]
        hp = [names.index("left_hip"), names.index("right_hip")]
        torso_ok = ok[:, sh + hp].all(axis=1)
        if torso_ok.sum() >= 2:
            xy_t = track.xy[torso_ok]
            torso = np.linalg.norm(xy_t[:, sh].mean(axis=1) - xy_t[:, hp].mean(axis=1), axis=-1)
            logs = np.log(np.maximum(torso, 1.0))
            cue = float(np.percentile(logs, 90) - np.percentile(logs, 10))
    return float(ok.sum() * np.median(size) * (DEPTH_FLOOR + cue))


def padded(result: Any, first: int, frames: int) -> Any:
    """A `solver.FitResult` of rows ``first ...`` of a clip of ``frames`` rows, extended to the whole clip: the
    first fitted pose held before, the last after; those rows flagged ``unseen``, without reprojection or weight."""
    fitted = result.motion.num_frames
    before, after = first, frames - first - fitted
    values = result.motion.values
    values = np.concatenate([np.repeat(values[:1], before, 0), values, np.repeat(values[-1:], after, 0)])
    motion = bvh.Motion(result.motion.skeleton, result.motion.frame_time, values)
    d = result.diagnostics

    def pad(a: np.ndarray, fill: Any) -> np.ndarray:
        return np.concatenate([np.full((before, *a.shape[1:]), fill), a, np.full((after, *a.shape[1:]), fill)])

    flags = (("unseen",),) * before + tuple(d.flags) + (("unseen",),) * after
    diag = dataclasses.replace(
        d, reprojection_px=pad(d.reprojection_px, np.nan), weight=pad(d.weight, 0.0), flags=flags,
        planted={k: pad(np.asarray(v), False) for k, v in d.planted.items()},
    )  # fmt: skip
    return dataclasses.replace(result, motion=motion, diagnostics=diag)


def fit_person(person: Any, setup: FitSetup, target: FitTarget, camera: Any, progress: Any) -> Any:
    """Fit ``person`` (a `capture.people.PersonTrack`) over their span on ``target`` with ``camera`` (None:
    estimated, with the lens options of ``setup``); the result covers the whole clip (`padded`)."""
    import solver

    first, last = person.first, person.last
    track = person.track.slice(first, last + 1)
    focal = None if camera is not None else setup.lens.focal_for(track.width, track.height)
    with warnings.catch_warnings():
        # the solver's per-frame diagnostics average over no keypoint on the rows where the person is hidden
        warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
        result = solver.fit(track, target.motion, camera, target.joint_map, fit_config(setup), focal_px=focal,
                            progress=progress)  # fmt: skip
    return padded(result, first, person.track.num_frames)


def fit_people(
    people: list[Any], setup: FitSetup, bars: Bars = quiet_bars, target: FitTarget | None = None
) -> tuple[dict[int, Any], int]:
    """Fit everyone in one camera and one world (see the module) on ``target`` (the run's, `prepare_target`'s;
    None: prepared here); returns the results by identity and the identity whose fit set the camera."""
    configure_solver()
    if target is None:
        target = prepare_target(setup, people[0].track.layout, body=False)
    first = people[0].track
    camera = camera_for(setup.camera, first.width, first.height)
    order = sorted(people, key=lambda p: -evidence(p.track))
    results: dict[int, Any] = {}
    for person in order:
        span = person.last - person.first + 1
        with bars(f"fit person {person.id}", span) as advance:
            results[person.id] = fit_person(person, setup, target, camera, advance)
        if camera is None:
            camera = results[person.id].camera  # everyone after the first: in this camera and world
    return results, order[0].id


def _detect(job: PeopleJob, bars: Bars, warming: WarmUps) -> tuple[Any, Any, Any, Any, FitTarget | None]:
    """Open the video, choose and load the model, (for a fit: prepare its target and start ``warming`` it up,)
    detect and track everyone; returns ``(people, report, reader, model choice, target)``."""
    from capture import open_video
    from capture.detect_people import detect_people
    from capture.models.topdown import MAX_PEOPLE
    from capture.people import parse_people

    from .model_choice import choose_model, load_pose_model
    from .options import apply_filter

    choice = parse_people(job.people)
    reader = open_video(job.input, start=job.start, end=job.end, step=job.step)
    if job.fit:
        camera_for(job.setup.camera, reader.width, reader.height, what="the video's frames")
    picked = choose_model(job.model, job.input, reader)
    detector = None if job.detector is None else str(job.detector)
    model = load_pose_model(
        picked, model_type=job.model_type, detector=detector, threads=job.threads, max_people=MAX_PEOPLE
    )
    target = None
    if job.fit:
        target = prepare_target(job.setup, model.layout, body=False)
        warming.start(target.motion, model.layout, target.joint_map, fit_config(picked.setup_for(job.setup)))
    with bars("detect", reader.frame_count) as advance:
        people, report = detect_people(reader, model, choice=choice, progress=advance)
    people = [dataclasses.replace(p, track=apply_filter(p.track, job.filter)) for p in people]
    return people, report, reader, picked, target


def people_report(job: PeopleJob, report: Any, reader: Any, everyone: list[Any], **extra: Any) -> dict[str, Any]:
    """The content of ``people.json``."""
    kept = {p.id: p for p in everyone}
    return {
        "monocap_version": __version__,
        "command": job.command,
        "video": str(job.input),
        "model": report.model,
        "frames": report.frames,
        "fps": reader.fps,
        "start_frame": reader.start,
        "step": reader.step,
        "skipped_frames": list(report.skipped),
        "choice": report.choice,
        "people": [_entry(i, a, b, n, kept.get(i)) for i, a, b, n in report.people],
        "dropped_fragments": report.dropped_fragments,
        "relinked": report.links,
        "contested_keypoints_dropped": report.contested,
        "options": job.to_json(),
        **extra,
    }


def _entry(pid: int, first: int, last: int, seen: int, person: Any) -> dict[str, Any]:
    """One person of ``people.json``: frames, and for those kept the runs seen and the fragments joined."""
    entry: dict[str, Any] = {"id": pid, "first": first, "last": last, "frames_seen": seen, "kept": person is not None}
    if person is not None:
        entry.update(seen=[list(r) for r in person.runs()], fragments=[list(f) for f in person.fragments])
    return entry


def run_people(job: PeopleJob, bars: Bars = quiet_bars, warn: Callable[[str], None] | None = None) -> PeopleOutcome:
    """Video -> everyone's keypoints (-> everyone's fit) -> the folder's files, all written at the end."""
    from capture import write_keypoints, write_sidecar

    check_people_job(job)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    warming = WarmUps()
    with warming.stopped_on_error():
        people, report, reader, picked, target = _detect(job, bars, warming)
    if report.skipped and warn is not None:
        warn(f"{len(report.skipped)} frames of {job.input} failed to decode and were skipped")
    timings["detect"] = time.perf_counter() - t0
    warming.join()
    results: dict[int, Any] = {}
    camera_from = None
    if job.fit:
        t0 = time.perf_counter()
        results, camera_from = fit_people(people, picked.setup_for(job.setup), bars, target)
        timings["fit"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    files = {p.id: person_files(job.output, p.id, job.fit) for p in people}
    extra: dict[str, Any] = {}
    if job.fit:
        extra = {"camera_from": camera_from, "camera": results[camera_from].camera.to_dict()}
    summary = people_report(job, report, reader, people, **extra)
    written: list[Path] = []
    with contextlib.ExitStack() as stack:
        marker = stack.enter_context(atomic_output(job.output / MARKER))
        for p in people:
            paths = files[p.id]
            tmp = {k: stack.enter_context(atomic_output(v)) for k, v in paths.items()}
            write_keypoints(p.track, tmp["csv"], form="long", sidecar=False)
            write_sidecar(p.track, tmp["json"])
            if job.fit:
                result = results[p.id]
                bvh.dump(result.motion, tmp["bvh"])
                write_json(_person_sidecar(job, p, result, camera_from, picked, report, paths), tmp["fit"])
            written += list(paths.values())
        write_json(summary, marker)
        timings["write"] = time.perf_counter() - t0
        if job.preview is not None and job.fit:
            from .people_preview import preview_people

            t1 = time.perf_counter()
            with bars("preview", report.frames) as advance:
                preview_people(job, people, results, stack.enter_context(atomic_output(job.preview)), advance)
            written.append(job.preview)
            timings["preview"] = time.perf_counter() - t1
    _remove_stale(job, {p.name for p in written})
    return PeopleOutcome(tuple(people), report, results, camera_from, (job.output / MARKER, *written), timings, picked)


def _person_sidecar(
    job: PeopleJob, person: Any, result: Any, camera_from: int | None, picked: Any, report: Any, paths: dict
) -> dict[str, Any]:
    detection = {"model": report.model, "frames": report.frames, "found": person.rows_seen, "person": person.id}
    return fit_report(
        result,
        person.track,
        job.setup,
        command="video",
        inputs={"video": str(job.input), "model": picked.spec},
        options=job.to_json(),
        detection=detection,
        person={
            "id": person.id,
            "seen": [list(r) for r in person.runs()],
            "frames_seen": person.rows_seen,
            "fitted_frames": [person.first, person.last],
            "fragments": [list(f) for f in person.fragments],
            "camera_from": camera_from,
            "camera_estimated_here": camera_from == person.id and job.setup.camera is None,
        },
        outputs=[str(p) for p in paths.values()],
    )


def _remove_stale(job: PeopleJob, written: set[str]) -> None:
    """Remove the person files of an earlier run into the same folder that this run did not write again."""
    for path in job.output.iterdir():
        if PERSON_FILE.fullmatch(path.name) and path.name not in written:
            path.unlink()
