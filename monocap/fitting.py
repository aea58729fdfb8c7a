"""`fit_track`: one `Track2D` fitted as a `FitSetup` says (target skeleton, joint map, camera or lens, the subject's
body), on a target read and checked once per run (`prepare_target`, a `FitTarget`); `fit_job.run_fit` and
`video_job.run_video` run it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import bvh
from capture import Track2D

from .body import fit_body, retargets
from .errors import MonocapError
from .fit_setup import FitSetup, camera_for, fit_config
from .progress import ProgressCallback
from .runtime import configure_solver
from .summaries import plural


@dataclass(frozen=True)
class FitTarget:
    """The target of a run's fits, read and checked once (`prepare_target`) and passed to each fit.

    Attributes:
        motion: the target skeleton file as loaded (``--skeleton``; `bvh.default_motion` without one): its skeleton
            and frames that may give its reference pose (`bvh.reference_rotations`).
        joint_map: the ``--map`` file read for the keypoint layout (a `capture.JointMap`); None: by name rules.
        rig_map: where the fit is retargeted onto ``--skeleton`` (`body.retargets`), the rig's joint map as
            `solver.retarget.rig_joint_map` checked it; None otherwise.
    """

    motion: bvh.Motion
    joint_map: Any = None
    rig_map: Any = None


def load_target(setup: FitSetup) -> bvh.Motion:
    """The target skeleton file of ``setup`` as loaded (its skeleton, and frames that may give its reference pose;
    see `bvh.reference_rotations`)."""
    return bvh.default_motion() if setup.skeleton is None else bvh.load(setup.skeleton)


def prepare_target(setup: FitSetup, layout: Any, motion: bvh.Motion | None = None, *, body: bool = True) -> FitTarget:
    """The target of ``setup`` for keypoints of ``layout`` (``motion``: its file already loaded, `load_target`),
    checked before any long work: SolverError when the skeleton cannot be mapped or, where the fit is retargeted onto
    it, when its legs cannot. ``body``: whether the fits take the body options (`monocap.body`; ``--people`` does
    not)."""
    from capture import JointMap

    motion = load_target(setup) if motion is None else motion
    joint_map = None if setup.joint_map is None else JointMap.load_toml(setup.joint_map, layout)
    if body and retargets(setup):
        from solver.retarget import rig_joint_map

        return FitTarget(motion, joint_map, rig_joint_map(motion, layout, joint_map))
    from solver import build_model

    build_model(motion.skeleton, layout, joint_map, reference=bvh.reference_rotations(motion))
    return FitTarget(motion, joint_map)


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
    track: Track2D,
    setup: FitSetup,
    progress: ProgressCallback | None = None,
    *,
    source: str = "keypoints",
    target: FitTarget | None = None,
) -> Any:
    """Fit ``track`` (read from ``source``, named in errors) as ``setup`` says; returns a `solver.FitResult`
    (progress total: the track's frames). ``setup`` is taken as checked (`FitSetup.check`: `check_fit_job` and
    `check_video_job` run it with the rest of a job's options); ``target``: the run's, `prepare_target`'s for the
    track's layout (None: prepared here)."""
    check_usable(track, source)
    target = prepare_target(setup, track.layout) if target is None else target
    camera = camera_for(setup.camera, track.width, track.height)
    configure_solver()
    focal_px = setup.lens.focal_for(track.width, track.height)  # every lens option, as pixels for this image
    return fit_body(track, setup, target.motion, target.joint_map, camera, fit_config(setup), focal_px, progress,
                    rig_map=target.rig_map)  # fmt: skip
