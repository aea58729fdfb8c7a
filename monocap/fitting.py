"""`fit_track`: one `Track2D` fitted as a `FitSetup` says (target skeleton, joint map, camera or lens, the subject's
body): the pipelines `fit` (`fit_job`), `video` (`video_job`) and `monocap demo` run it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import bvh
from capture import Track2D

from .body import fit_body
from .errors import MonocapError
from .fit_setup import FitSetup, camera_for, fit_config
from .progress import ProgressCallback
from .runtime import configure_solver
from .summaries import plural


def load_target(setup: FitSetup) -> bvh.Motion:
    """The target skeleton file of ``setup`` as loaded (its skeleton, and frames that may give its reference pose;
    see `bvh.reference_rotations`)."""
    return bvh.default_motion() if setup.skeleton is None else bvh.load(setup.skeleton)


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


def fit_track(
    track: Track2D, setup: FitSetup, progress: ProgressCallback | None = None, *, source: str = "keypoints"
) -> Any:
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


def _halved(progress: ProgressCallback) -> ProgressCallback:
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
