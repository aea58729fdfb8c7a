"""`monocap calibrate VIDEO -o actor.json`: measure a person's actor profile from a calibration take.

The take is converted as ``monocap video --fit-proportions`` converts it (detection, the subject's proportions
measured by the learned prior, the fit), and only the profile is kept: ``actor.json`` (`monocap.actor`), for
``--actor`` on the person's next takes. Any clip where the whole body is seen will do; an A- or T-pose (arms held
away from the body, still) is looked for in the first seconds and reported (`capture_pose`), since the limbs are
then seen at full length. ``--height`` fixes the stature (else the body scale is the built-in skeleton's).

The BVH and sidecar of the conversion are written to a temporary folder beside ``-o`` and deleted; the profile is
renamed into place only when everything succeeded.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import typer

from .. import options as opt
from ..actor import actor_path, actor_profile
from ..errors import MonocapError
from ..outputs import check_outputs
from ..progress import progress_bar
from ..summaries import detection_summary
from ..video_job import VideoJob, run_video

POSE_ARM_DEG = 35.0  # upper arm at least this far from the torso's down direction (an A-pose is about 45)
POSE_ELBOW_DEG = 25.0  # and the elbow bent at most this much
POSE_STILL = 0.02  # wrists moving at most this share of the torso length per frame
POSE_MIN_S = 0.3  # held this long
POSE_SEARCH_S = 3.0  # within the take's first seconds


def capture_pose(xy: np.ndarray, score: np.ndarray, names: tuple[str, ...], fps: float) -> tuple[int, int] | None:
    """The first run of frames ``(first, last)`` (inclusive) in the first `POSE_SEARCH_S` seconds where both arms
    are held away from the body and straight, and still, for at least `POSE_MIN_S` seconds; None if there is none.

    ``xy``: ``[frames, keypoints, 2]`` pixels; ``score``: ``[frames, keypoints]``; ``names``: the layout's keypoint
    names (COCO-17's arm and hip points are needed; None without them)."""
    need = [f"{s}_{p}" for s in ("left", "right") for p in ("shoulder", "elbow", "wrist", "hip")]
    if any(n not in names for n in need):
        return None
    idx = {n: names.index(n) for n in need}
    n = min(xy.shape[0], round(POSE_SEARCH_S * fps))
    if n < 2:
        return None
    p = {k: xy[:n, i] for k, i in idx.items()}
    seen = np.all(np.nan_to_num(score[:n, list(idx.values())]) >= 0.3, axis=1)
    mid_hip = (p["left_hip"] + p["right_hip"]) / 2
    mid_sh = (p["left_shoulder"] + p["right_shoulder"]) / 2
    torso = np.linalg.norm(mid_sh - mid_hip, axis=-1)
    down = (mid_hip - mid_sh) / np.maximum(torso, 1e-6)[:, None]

    def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        cos = np.sum(a * b, axis=-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-9)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    ok = seen & (torso > 1.0)
    for side in ("left", "right"):
        upper = p[f"{side}_elbow"] - p[f"{side}_shoulder"]
        fore = p[f"{side}_wrist"] - p[f"{side}_elbow"]
        ok &= (angle(upper, down) >= POSE_ARM_DEG) & (angle(upper, fore) <= POSE_ELBOW_DEG)
        speed = np.linalg.norm(np.diff(p[f"{side}_wrist"], axis=0, prepend=p[f"{side}_wrist"][:1]), axis=-1)
        ok &= np.nan_to_num(speed / np.maximum(torso, 1e-6), nan=1.0) <= POSE_STILL
    need_frames = max(2, round(POSE_MIN_S * fps))
    start = None
    for f in range(n + 1):
        if f < n and ok[f]:
            start = f if start is None else start
            continue
        if start is not None and f - start >= need_frames:
            return start, f - 1
        start = None
    return None


@opt.with_lens_options(after="threads")
def calibrate(
    input: Path = typer.Argument(..., metavar="VIDEO", help="A calibration take: the whole body seen."),
    output: Path = typer.Option(..., "-o", "--output", help="The actor profile to write (a .json file)."),
    model: str = opt.model_option(),
    model_type: str | None = opt.model_type_option(),
    detector: Path | None = opt.detector_option(),
    person: str | None = opt.person_option(),
    start: str | None = opt.start_option(),
    end: str | None = opt.end_option(),
    step: int = opt.step_option(),
    threads: int | None = opt.threads_option(),
    height: float | None = opt.height_option(),
    force: bool = opt.force_option(),
    **lens: Any,
) -> None:
    """Measure a person's actor profile (segment lengths, height, camera) from a calibration take, for --actor."""
    if output.suffix.lower() != ".json":
        raise MonocapError(f"{output}: the profile must be a .json file (e.g. -o {output.stem}.actor.json)")
    values = {**locals(), **lens, "skeleton": None, "map_file": None, "smooth": 1.0, "contacts": True}
    setup = replace(opt.fit_setup(values), fit_proportions=True)
    inputs = [("the video", input), ("--detector", detector), ("--model", opt.model_path(model)), *setup.inputs()]
    check_outputs([("-o", output)], inputs, force=force)
    folder = output.resolve().parent
    folder.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".monocap-calibrate-", dir=folder))
    try:
        job = VideoJob(input=input, output=work / "take.bvh", setup=setup, model=model, model_type=model_type,
                       detector=detector, person=person, start=start, end=end, step=step, threads=threads)  # fmt: skip
        outcome = run_video(job, progress_bar, warn=lambda text: typer.echo(f"monocap: warning: {text}", err=True))
        typer.echo(detection_summary(outcome.report, outcome.model))
        track = outcome.track
        pose = capture_pose(track.xy, track.score, tuple(track.layout.keypoints), track.fps)
        os.replace(actor_path(job.output), output)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = outcome.result
    seen = (
        f"an A- or T-pose on frames {pose[0]}-{pose[1]}"
        if pose is not None
        else "no A- or T-pose at the start (not required; one helps the limbs be seen at full length)"
    )
    profile = actor_profile(result)  # what the fit wrote to the profile
    lengths = ", ".join(f"{k} {v:.3f}" for k, v in profile["segments"].items())
    typer.echo(
        f"wrote {output}: height {profile['height_m']:.2f} m; segments (m): {lengths}; {seen}; reprojection RMSE "
        f"{result.diagnostics.rmse_px:.2f} px. Reuse it with --actor {output}"
    )


def register(app: typer.Typer) -> None:
    app.command("calibrate")(calibrate)
