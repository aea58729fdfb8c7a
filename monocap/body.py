"""The subject's own body in a fit: proportions measured from the keypoints or reused from an actor profile, the fit
on them, and the motion retargeted onto the user's rig when one is given.

`fit_body` is what `fitting.fit_track` runs:
- no ``--fit-proportions`` and no ``--actor``: the fit on the target skeleton as it is (today's behaviour);
- otherwise the subject's segment lengths (`solver.measure_subject`, or the profile's) on the built-in hierarchy,
  the fit on that skeleton (scaled by ``--height`` when given; a profile's lengths are absolute), and, with
  ``--skeleton`` (unless ``--no-retarget``), the motion transferred onto the rig (`solver.retarget`);
  ``--skeleton`` with ``--no-retarget`` solves directly on the rig's lengths and measures nothing.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import bvh
from capture import Camera, Track2D

from .actor import check_actor_layout, load_actor
from .errors import MonocapError


def check_body_options(setup: Any) -> None:
    """MonocapError for contradictory body options or a bad actor profile (before any work)."""
    if setup.actor is not None:
        load_actor(setup.actor)
        if setup.height_m is not None:
            raise MonocapError("--actor fixes the subject's size; drop --height (or make a new profile with it)")


def uses_subject(setup: Any) -> bool:
    """Whether a fit of ``setup`` solves on the subject's proportions (rather than on the target as it is)."""
    if setup.skeleton is not None and not setup.retarget:
        return False
    return bool(setup.fit_proportions) or setup.actor is not None


def retargets(setup: Any) -> bool:
    """Whether a fit of ``setup`` solves on the subject's proportions and transfers the motion onto ``--skeleton``."""
    return uses_subject(setup) and setup.skeleton is not None


def fit_body(
    track: Track2D,
    setup: Any,
    target: bvh.Motion,
    joint_map: Any,
    camera: Camera | None,
    config: Any,
    focal_px: float | None,
    progress: Any = None,
    *,
    rig_map: Any = None,
) -> Any:
    """The `solver.FitResult` of ``track`` as ``setup`` says (module docstring): ``target`` is the target skeleton
    file as loaded, ``joint_map`` its map (None: by rules), ``camera`` a calibrated camera or None, ``focal_px``
    the lens options' focal length or None; ``rig_map``: where the motion is retargeted onto ``target``, the rig's
    joint map when already checked (`fitting.prepare_target`; None: found here)."""
    import solver
    from solver.target import stature

    actor = None
    if setup.actor is not None:
        actor = load_actor(setup.actor)
        check_actor_layout(actor, track.layout)
    if not uses_subject(setup):
        return solver.fit(track, target, camera, joint_map, config, focal_px=focal_px, progress=progress)
    if actor is not None and camera is None and focal_px is None:
        focal_px = actor.focal_for(track.width, track.height)
    base = bvh.default_skeleton()
    rig = retargets(setup)
    subject_map = None if rig else joint_map  # a --map names the rig's joints, not the built-in ones
    if actor is None:
        lengths = solver.measure_subject(track, base, subject_map, camera=camera, focal_px=focal_px,
                                         min_score=config.min_score)  # fmt: skip
    else:
        lengths = solver.SubjectLengths(actor.segments, "actor")
        config = replace(config, height=None)
    skeleton = solver.subject_skeleton(base, track.layout, subject_map, lengths)
    result = solver.fit(track, skeleton, camera, subject_map, config, focal_px=focal_px, progress=progress)
    sk = result.motion.skeleton  # scaled by --height when given
    measured = solver.segment_lengths(sk, result.joint_map)
    subject = solver.SubjectLengths.of(measured, lengths.source, stature(sk)[0])
    result = replace(result, subject=subject)
    if rig:
        from .retarget_fit import retarget_result

        result = retarget_result(result, target, joint_map, track, rig_map)
    return result
