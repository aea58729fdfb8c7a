"""The `fit` and `video` pipelines: keypoints (or a video) -> BVH on the target skeleton + the ``.fit.json`` sidecar.

`fit_track` fits a `Track2D` with the options of a `FitSetup` (target skeleton, joint map, camera description,
stature). `run_video` chains a video through detection, optional 2D filtering and the fit, then writes every output
(BVH, sidecar, keypoint CSV when asked, preview video when asked) together at the end: each through
`atomic_output`, so an error or Ctrl-C at any stage leaves none of them. `monocap fit`, `monocap video` and
`monocap demo` call these; progress goes through a `Bars` factory (`quiet_bars` draws nothing).

Sidecar (``OUT.fit.json`` beside ``OUT.bvh``): the keys of `solver.FitDiagnostics.to_json` (``rmse_px``,
``focal_px``, ``focal_estimated``, ``flagged_share``, ``flags``, per frame and keypoint ``reprojection_px`` and
``weight``, ...) plus ``camera`` (`capture.Camera.to_dict`: the camera the BVH's world is seen from),
``joint_map`` (keypoint -> joint and offset), ``layout``, ``skeleton``, ``frames``, ``fps``, ``inputs``,
``options``, ``outputs`` and, for videos, ``detection``. Non-finite numbers are written as null.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import bvh
from capture import Camera, Track2D

from . import __version__
from .actor import actor_path, actor_profile
from .body import check_body_options, fit_body
from .errors import MonocapError
from .model_choice import check_model_files, choose_model, load_pose_model
from .options import Lens, apply_filter, check_camera_choice, check_filter, model_path
from .outputs import Named, atomic_output, check_outputs
from .runtime import configure_solver, warm_up

Progress = Callable[[int], None]
MAX_SMOOTH = 100.0  # --smooth: beyond this the fit is a static pose whatever the keypoints
Bars = Callable[[str, "int | None"], AbstractContextManager[Progress]]
WARM_UP_GRACE_S = 0.2  # after Ctrl-C, how long detection waits for the solver's warm-up thread to stop


@contextlib.contextmanager
def quiet_bars(description: str, total: int | None) -> Iterator[Progress]:
    """A `Bars` factory that shows nothing."""
    yield lambda n=1: None


def fit_sidecar_path(out: str | Path) -> Path:
    """``OUT.bvh`` -> ``OUT.fit.json`` (same folder)."""
    p = Path(out)
    return p.with_name(p.stem + ".fit.json")


@dataclass(frozen=True)
class FitSetup:
    """What a fit needs besides the keypoints.

    Attributes:
        skeleton: target BVH file (None: `bvh.default_skeleton`); the output uses its hierarchy unchanged.
        joint_map: ``MAP.toml`` (keypoint -> joint, optional offset); None: by name rules.
        camera: calibrated ``camera.json`` (output in its world frame); exclusive with the lens fields below.
        fov_deg: field of view in degrees across the image's long side (``--fov``); focal_px: focal length in
            pixels (``--focal``); fov_h_deg / fov_v_deg: across the width / height (``--fov-h`` / ``--fov-v``);
            focal_35mm: 35 mm-equivalent focal length in mm (``--focal-35mm``). See `options.Lens`: each becomes a
            focal length in pixels here, for the track's image size. None of them and no camera: the focal length
            is estimated from the track.
        height_m: stature in metres to scale the skeleton to (None: its own).
        smooth: the temporal smoothing's weight relative to the default (`solver.FitConfig.smoothing`; 0: none).
        contacts: hold a foot still where its ankle stands still in the image (`solver.contacts`); False for motion
            whose feet slide on purpose (skating, a dance's spins and slides).
    """

    skeleton: Path | None = None
    joint_map: Path | None = None
    camera: Path | None = None
    fov_deg: float | None = None
    focal_px: float | None = None
    height_m: float | None = None
    smooth: float = 1.0
    contacts: bool = True
    fov_h_deg: float | None = None
    fov_v_deg: float | None = None
    focal_35mm: float | None = None
    fit_proportions: bool = False  # `monocap.body`: measure the subject's proportions (``--fit-proportions``)
    actor: Path | None = None  # an actor profile to reuse (``--actor``, `monocap.actor`)
    retarget: bool = True  # with a skeleton and the subject's proportions: retarget onto it (``--no-retarget``)

    @property
    def lens(self) -> Lens:
        """The lens options as one `options.Lens` (which turns them into a focal length in pixels)."""
        return Lens(self.fov_deg, self.fov_h_deg, self.fov_v_deg, self.focal_px, self.focal_35mm)

    def check(self) -> None:
        """MonocapError on contradictory or invalid options (before any work is done)."""
        check_camera_choice(self.camera, self.lens)
        check_body_options(self)
        if self.height_m is not None and not 0.3 <= self.height_m <= 3.0:
            raise MonocapError(f"--height {self.height_m:g}: expected a stature in metres, between 0.3 and 3")
        if not 0.0 <= self.smooth <= MAX_SMOOTH:
            raise MonocapError(
                f"--smooth {self.smooth:g}: expected a weight between 0 (no smoothing) and {MAX_SMOOTH:g}; 1 is the "
                "default, more for slow motions, less for fast ones"
            )

    def inputs(self) -> list[Named]:
        """The input files, labelled as the user named them."""
        return [("--skeleton", self.skeleton), ("--map", self.joint_map), ("--camera", self.camera),
                ("--actor", self.actor)]  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items()}


def load_target(setup: FitSetup) -> bvh.Motion:
    """The target skeleton file of ``setup`` as loaded (its skeleton, and frames that may give its reference pose;
    see `bvh.reference_rotations`)."""
    return bvh.default_motion() if setup.skeleton is None else bvh.load(setup.skeleton)


def camera_for(path: Path | None, width: int, height: int, what: str = "the keypoints") -> Camera | None:
    """The camera of ``path`` (None: none given) for images of ``width`` x ``height``: as it is, or rescaled from
    another size of the same aspect ratio; MonocapError (CaptureError for the file itself) otherwise."""
    if path is None:
        return None
    cam = Camera.load(path)
    if (cam.width, cam.height) == (width, height):
        return cam
    if abs(cam.width / cam.height - width / height) > 0.01:
        raise MonocapError(
            f"{path}: the camera is {cam.width}x{cam.height} but {what} are {width}x{height} (another aspect "
            "ratio); give the camera of this video, or --fov / --focal"
        )
    return cam.with_image_size(width, height)


def check_mappable(target: bvh.Skeleton | bvh.Motion, setup: FitSetup, layout: Any) -> Any:
    """The joint map of ``setup`` for ``layout`` (None: by rules), checked against ``target`` (a skeleton, or a
    skeleton file as loaded); SolverError if the skeleton cannot be mapped (raised before any long work)."""
    from capture import JointMap
    from solver import build_model

    joint_map = None if setup.joint_map is None else JointMap.load_toml(setup.joint_map, layout)
    if isinstance(target, bvh.Motion):
        build_model(target.skeleton, layout, joint_map, reference=bvh.reference_rotations(target))
    else:
        build_model(target, layout, joint_map)
    return joint_map


def check_usable(track: Track2D, source: str) -> None:
    """MonocapError when no keypoint of any frame has a position and a positive score (nothing to fit)."""
    with np.errstate(invalid="ignore"):
        usable = np.all(np.isfinite(track.xy), axis=-1) & (np.nan_to_num(track.score) > 0)
    if not usable.any():
        raise MonocapError(
            f"{source}: no usable keypoint in any of its {plural(track.num_frames, 'frame')} (every one is missing or "
            "has score 0); nothing to fit"
        )


def fit_track(track: Track2D, setup: FitSetup, progress: Progress | None = None, *, source: str = "keypoints") -> Any:
    """Fit ``track`` (read from ``source``, named in errors) as ``setup`` says; returns a `solver.FitResult`
    (progress total: the track's frames)."""
    if progress is not None:
        progress = _halved(progress)

    setup.check()
    check_usable(track, source)
    target = load_target(setup)
    joint_map = check_mappable(target, setup, track.layout)
    camera = camera_for(setup.camera, track.width, track.height)
    configure_solver()
    focal_px = setup.lens.focal_for(track.width, track.height)  # every lens option, as pixels for this image
    return fit_body(track, setup, target, joint_map, camera, fit_config(setup), focal_px, progress)


def fit_config(setup: FitSetup) -> Any:
    """The `solver.FitConfig` a fit of ``setup`` runs with."""
    import solver

    contact = {} if setup.contacts else {"contact_speed": 0.0}
    return solver.FitConfig(height=setup.height_m, smoothing=setup.smooth, **contact)


def _halved(progress: Progress) -> Progress:
    """`solver.fit` reports every frame twice (tracking, then the temporal solve): count a frame once both are
    done, so a bar counts the clip's frames and its frames/s are the clip's."""
    counted = [0, 0]  # reported by the fit, passed on

    def advance(n: int) -> None:
        counted[0] += n
        due = counted[0] // 2 - counted[1]
        if due > 0:
            counted[1] += due
            progress(due)

    return advance


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.generic):
        return _finite(value.item())
    return value


def fit_report(result: Any, track: Track2D, setup: FitSetup, **extra: Any) -> dict[str, Any]:
    """The sidecar's content for ``result`` (a `solver.FitResult`); ``extra`` keys are added as given."""
    data = dict(result.diagnostics.to_json())
    data.update(
        {
            "monocap_version": __version__,
            "frames": result.motion.num_frames,
            "fps": track.fps,
            "layout": track.layout.name,
            "skeleton": "default" if setup.skeleton is None else str(setup.skeleton),
            "camera": result.camera.to_dict(),
            "joint_map": result.joint_map.to_json(),
        }
    )
    data.update(extra)
    return _finite(data)


def plural(n: int, noun: str) -> str:
    """``1 frame``, ``2 frames``, ``0 frames``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def summary(result: Any, outputs: list[Path]) -> str:
    """One line: frames, reprojection RMSE, focal length, flagged share, planted share, outputs."""
    d = result.diagnostics
    how = "estimated" if d.focal_estimated else "given"
    if d.focal_typical:
        how = "a typical camera's: the keypoints did not fix it; pass --fov or --focal"
    planted = np.any(list(d.planted.values()), axis=0) if d.planted else np.zeros(1, dtype=bool)
    return (
        f"{plural(result.motion.num_frames, 'frame')} fitted: reprojection RMSE {d.rmse_px:.2f} px, focal "
        f"{d.focal_px:.1f} px ({how}), {100 * d.flagged_share:.1f}% of frames flagged, a foot planted in "
        f"{100 * planted.mean():.0f}%; wrote {', '.join(str(p) for p in outputs)}"
    )


def _write_json(data: dict[str, Any], path: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1, allow_nan=False)
        f.write("\n")


def fit_outputs(out: Path) -> list[Named]:
    """The files a fit writes to ``-o out``: the BVH, its diagnostics sidecar and the actor profile, labelled."""
    return [("-o", out), (f"the diagnostics sidecar of -o {out}", fit_sidecar_path(out)),
            (f"the actor profile of -o {out}", actor_path(out))]  # fmt: skip


def write_fit(result: Any, out: Path, report: dict[str, Any]) -> list[Path]:
    """Write ``out`` (BVH) and its sidecar together (atomically); returns both paths."""
    side = fit_sidecar_path(out)
    with atomic_output(out) as tmp, atomic_output(side) as tmp_side, atomic_output(actor_path(out)) as tmp_actor:
        bvh.dump(result.motion, tmp)
        _write_json(report, tmp_side)
        _write_json(actor_profile(result), tmp_actor)
    return [out, side, actor_path(out)]


# --- video ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoJob:
    """A `monocap video` run: input, output and every option (see the command's help for each).

    ``overwrite``: replace outputs that exist already (as library callers always could); `monocap video` passes its
    ``--force`` here, so without it an existing output is refused before any work.
    """

    input: Path
    output: Path
    model: str = "auto"
    model_type: str | None = None
    detector: Path | None = None
    person: str | None = None
    start: str | None = None
    end: str | None = None
    step: int = 1
    filter: str = "none"
    threads: int | None = None
    setup: FitSetup = field(default_factory=FitSetup)
    keypoints_out: Path | None = None
    preview: Path | None = None
    overwrite: bool = True

    def to_json(self) -> dict[str, Any]:
        data = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items() if k != "setup"}
        return {**data, **self.setup.to_json()}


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


def check_map_file(path: Path) -> None:
    """MonocapError when the joint map file is missing or not TOML (its keypoint names are checked against the
    model's layout once the model is loaded)."""
    import tomllib

    try:
        tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MonocapError(f"{path}: no such joint map file") from None
    except tomllib.TOMLDecodeError as err:
        raise MonocapError(f"{path}: not valid TOML ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise MonocapError(f"{path}: cannot read the joint map ({err})") from None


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


def _write_preview(job: VideoJob, result: Any, track: Track2D, tmp: str, progress: Progress) -> None:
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
    target = load_target(job.setup)
    if job.setup.camera is not None:
        Camera.load(job.setup.camera)  # a missing or broken camera file, before the video is even opened
    reader = open_video(job.input, start=job.start, end=job.end, step=job.step)
    camera_for(job.setup.camera, reader.width, reader.height, what="the video's frames")
    choice = choose_model(job.model, job.input, reader)
    model = (load_model or load_pose_model)(
        choice,
        model_type=job.model_type,
        detector=None if job.detector is None else str(job.detector),
        threads=job.threads,
    )
    joint_map = check_mappable(target, job.setup, model.layout)
    timings["load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    # the fit's imports and compiled solves (about 3.5 s in a new process) load while the video is detected
    cancel = threading.Event()
    warming = threading.Thread(
        target=warm_up,
        args=(target, model.layout, joint_map, fit_config(job.setup)),
        kwargs={"cancel": cancel},
        name="solver warm-up",
        daemon=True,
    )
    warming.start()
    try:
        with bars("detect", reader.frame_count) as advance:
            track, report = detect_video(reader, model, person=person, progress=advance)
    except KeyboardInterrupt:
        # Ctrl-C: do not wait for the warm-up, which may be inside an import of JAX or a compilation for seconds;
        # `monocap.cli.main` ends the process with os._exit, which no native thread can abort
        cancel.set()
        warming.join(timeout=WARM_UP_GRACE_S)
        raise
    except BaseException:  # an error: stop the warm-up first (exiting while it is inside JAX's native code aborts)
        cancel.set()
        warming.join()
        raise
    if report.skipped and warn is not None:
        shown = ", ".join(str(i) for i in report.skipped[:10]) + (" ..." if len(report.skipped) > 10 else "")
        warn(f"{plural(len(report.skipped), 'frame')} of {job.input} failed to decode and were skipped: {shown}")
    track = apply_filter(track, job.filter)
    timings["detect"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    warming.join()
    with bars("fit", track.num_frames) as advance:
        result = fit_track(track, job.setup, advance, source=str(job.input))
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
        _write_json(sidecar, tmp[1])
        _write_json(actor_profile(result), tmp[2])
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


def detection_summary(report: Any, choice: Any = None) -> str:
    """One line about a `capture.DetectReport`: frames with the subject, how it was chosen, the model (and why,
    when ``--model auto`` chose it: ``choice`` is the `model_choice.ModelChoice`)."""
    text = f"{report.found} of {plural(report.frames, 'frame')} with the subject ({report.person})"
    if report.missing:
        text += f"; not found in {len(report.missing)}"
    if report.skipped:
        text += f"; {plural(len(report.skipped), 'frame')} failed to decode and were skipped"
    if choice is not None and choice.why:
        return f"{text}; --model auto chose {choice.spec} ({choice.why})"
    return f"{text}; model {report.model}"
