"""The subject's own body in a fit: proportions measured from the keypoints or reused from an actor profile, the fit
on them, and the motion retargeted onto the user's rig when one is given.

`fit_body` is what `fitting.fit_track` runs:
- ``--skeleton`` without ``--fit-proportions`` or ``--actor``, or ``--no-fit-proportions``: the fit on the target
  skeleton as it is;
- otherwise (the default without ``--skeleton``) the subject's segment lengths (`solver.measure_subject`, or the
  profile's) on the built-in hierarchy (with no camera or focal length given, measured through the focal length
  `solver.find_focal` finds on the built-in skeleton, which the fit then keeps), the fit on that skeleton (scaled by
  ``--height`` when given; a profile's lengths are absolute), and, with ``--skeleton`` (unless ``--no-retarget``),
  the motion transferred onto the rig (`solver.retarget`); keypoints that cannot measure a body (no COCO-17 limbs)
  fall back to the built-in skeleton's lengths unless ``--fit-proportions`` asked for them;
  ``--skeleton`` with ``--no-retarget`` solves directly on the rig's lengths and measures nothing.
"""

from __future__ import annotations

import time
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
    if setup.actor is not None:
        return True
    if setup.fit_proportions is None:  # the default: measured unless a skeleton is given
        return setup.skeleton is None
    return bool(setup.fit_proportions)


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
    searched = None  # (seconds, typical) of a focal search on the built-in skeleton
    lens_focal = focal_px
    if actor is None:
        if camera is None and focal_px is None:
            # the focal length first, on the built-in proportions: searched on the measured ones, their errors read
            # as perspective (the real clip's 1681 px came out 3173 px), and the lifter measures through it
            t0 = time.perf_counter()
            focal_px, typical = solver.find_focal(track, base, subject_map, config)
            searched = (time.perf_counter() - t0, typical)
        try:
            lengths = solver.measure_subject(track, base, subject_map, camera=camera, focal_px=focal_px,
                                             min_score=config.min_score)  # fmt: skip
        except solver.SolverError:
            if setup.fit_proportions:  # asked for: say why it cannot be done
                raise
            # the default, on keypoints that cannot measure a body (no COCO-17 limbs): the skeleton as it is
            return solver.fit(track, target, camera, joint_map, config, focal_px=lens_focal, progress=progress)
    else:
        lengths = solver.SubjectLengths(actor.segments, "actor")
        config = replace(config, height=None)
    skeleton = solver.subject_skeleton(base, track.layout, subject_map, lengths)
    result = solver.fit(track, skeleton, camera, subject_map, config, focal_px=focal_px, progress=progress)
    if searched is not None:
        diag = result.diagnostics
        timings = {"focal": searched[0], **diag.timings}
        diag = replace(diag, focal_estimated=not searched[1], focal_typical=searched[1], timings=timings)
        result = replace(result, diagnostics=diag)
    sk = result.motion.skeleton  # scaled by --height when given
    measured = solver.segment_lengths(sk, result.joint_map)
    subject = solver.SubjectLengths.of(measured, lengths.source, stature(sk)[0])
    result = replace(result, subject=subject)
    if rig:
        from .retarget_fit import retarget_result

        result = retarget_result(result, target, joint_map, track, rig_map)
    return result
