"""A fit on the subject's proportions, retargeted onto the user's rig (``--skeleton`` with ``--fit-proportions`` or
``--actor``): `solver.retarget` turns the motion onto the rig; the camera, world and diagnostics stay the fit's."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import bvh
from capture import Track2D


def retarget_result(result: Any, rig: bvh.Motion, joint_map: Any, track: Track2D, rig_map: Any = None) -> Any:
    """``result`` (a `solver.FitResult` on the subject's skeleton) with its motion on ``rig`` (the skeleton file as
    loaded; ``joint_map`` its map, None: by rules) and the rig's joint map (``rig_map``, already checked; None: found
    here, `solver.retarget.rig_joint_map`: SolverError (one line) when the rig's legs cannot be mapped)."""
    from solver.retarget import retarget, rig_joint_map

    if rig_map is None:
        rig_map = rig_joint_map(rig, track.layout, joint_map)
    moved = retarget(result.motion, result.joint_map, rig, rig_map, planted=result.diagnostics.planted)
    return replace(result, motion=moved.motion, joint_map=rig_map)
