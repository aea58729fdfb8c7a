"""The files a fit writes: ``OUT.bvh`` on the target skeleton, the ``OUT.fit.json`` sidecar and the actor profile
``OUT.actor.json`` (`monocap.actor`), each through `atomic_output`, so an error or Ctrl-C leaves none of them.

Sidecar (``OUT.fit.json`` beside ``OUT.bvh``): the keys of `solver.FitDiagnostics.to_json` (``rmse_px``,
``focal_px``, ``focal_estimated``, ``flagged_share``, ``flags``, per frame and keypoint ``reprojection_px`` and
``weight``, ...) plus ``camera`` (`capture.Camera.to_dict`: the camera the BVH's world is seen from),
``joint_map`` (keypoint -> joint and offset), ``layout``, ``skeleton``, ``frames``, ``fps``, ``inputs``,
``options``, ``outputs`` and, for videos, ``detection``. Non-finite numbers are written as null.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

import bvh
from capture import Track2D

from . import __version__
from .actor import actor_path, actor_profile
from .fit_setup import FitSetup
from .outputs import Named, atomic_output


def fit_sidecar_path(out: str | Path) -> Path:
    """``OUT.bvh`` -> ``OUT.fit.json`` (same folder)."""
    p = Path(out)
    return p.with_name(p.stem + ".fit.json")


def fit_outputs(out: Path) -> list[Named]:
    """The files a fit writes to ``-o out``: the BVH, its diagnostics sidecar and the actor profile, labelled."""
    return [("-o", out), (f"the diagnostics sidecar of -o {out}", fit_sidecar_path(out)),
            (f"the actor profile of -o {out}", actor_path(out))]  # fmt: skip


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


def write_json(data: dict[str, Any], path: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1, allow_nan=False)
        f.write("\n")


def write_fit(result: Any, out: Path, report: dict[str, Any]) -> list[Path]:
    """Write ``out`` (BVH) and its sidecar together (atomically); returns both paths."""
    side = fit_sidecar_path(out)
    with atomic_output(out) as tmp, atomic_output(side) as tmp_side, atomic_output(actor_path(out)) as tmp_actor:
        bvh.dump(result.motion, tmp)
        write_json(report, tmp_side)
        write_json(actor_profile(result), tmp_actor)
    return [out, side, actor_path(out)]
