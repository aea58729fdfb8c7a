"""Actor profiles: ``OUT.actor.json``, the subject's body (and camera) as one fit measured it, for the next take.

Content (JSON object): ``monocap_actor`` (format version, 1), ``layout`` (the keypoint layout it was measured
from), ``skeleton`` (``"default"``: the built-in hierarchy the lengths are measured on) and ``joints`` (its joint
names), ``segments`` (`solver.SEGMENTS` -> metres: limb lengths between joint centres, the widths between the hips
and the shoulders, mid-hip to mid-shoulder and mid-shoulder to nose; left and right alike), ``height_m`` (the
stature of that skeleton), ``source`` (``prior``: measured from the keypoints; ``actor``: an earlier profile's;
``skeleton``: the target skeleton's own) and ``camera`` (``fx``, ``fy``, ``cx``, ``cy`` in pixels, ``width``,
``height``, ``estimated``: whether the fit estimated the focal length).

`load_actor` checks a profile (format, skeleton, lengths, a stature of 0.5-2.5 m) and `check_actor_layout` its
layout against a track's; each raises `MonocapError` with one line saying what and how to fix it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import bvh

from .errors import MonocapError

VERSION = 1
HEIGHT_RANGE_M = (0.5, 2.5)


def actor_path(out: str | Path) -> Path:
    """``OUT.bvh`` -> ``OUT.actor.json`` (same folder)."""
    p = Path(out)
    return p.with_name(p.stem + ".actor.json")


@dataclass(frozen=True)
class Actor:
    """A loaded profile.

    Attributes:
        path: where it was read from.
        layout: the keypoint layout's name.
        segments: ``((segment, metres), ...)``.
        height_m: stature in metres.
        camera: ``{"fx", "fy", "cx", "cy", "width", "height", "estimated"}`` or None.
    """

    path: Path
    layout: str
    segments: tuple[tuple[str, float], ...]
    height_m: float
    camera: dict[str, Any] | None

    def focal_for(self, width: int, height: int) -> float | None:
        """The profile camera's focal length in pixels for images ``width`` x ``height`` (None: another size)."""
        if self.camera is None or (self.camera.get("width"), self.camera.get("height")) != (width, height):
            return None
        return float(self.camera["fx"])


def _metres_per_unit(skeleton: bvh.Skeleton) -> float:
    guess = bvh.guess_units(bvh.Motion(skeleton, 1.0, _zeros(skeleton)))
    return guess.metres_per_unit if math.isfinite(guess.metres_per_unit) else 1.0


def _zeros(skeleton: bvh.Skeleton) -> Any:
    import numpy as np

    return np.zeros((1, skeleton.num_channels))


def actor_profile(result: Any) -> dict[str, Any]:
    """The profile of a `solver.FitResult`: its subject's lengths where measured, else its skeleton's own."""
    import solver
    from solver.target import stature

    subject = result.subject
    if subject is None:  # the target skeleton is the subject (no proportions measured)
        sk = result.motion.skeleton
        metres = _metres_per_unit(sk)
        lengths = {k: v * metres for k, v in solver.segment_lengths(sk, result.joint_map).items()}
        height, source, skeleton = stature(sk)[0] * metres, "skeleton", "default"
        if sk.names != bvh.default_skeleton().names:
            skeleton = "target"
    else:
        lengths, height, source, skeleton = subject.as_dict(), subject.height, subject.source, "default"
    d = result.diagnostics
    cam = result.camera
    layout = result.joint_map.layout.name
    return {
        "monocap_actor": VERSION,
        "layout": layout,
        "skeleton": skeleton,
        "joints": list(bvh.default_skeleton().names if skeleton == "default" else result.motion.skeleton.names),
        "segments": {k: round(float(v), 5) for k, v in lengths.items()},
        "height_m": round(float(height), 4),
        "source": source,
        "camera": {
            "fx": cam.fx,
            "fy": cam.fy,
            "cx": cam.cx,
            "cy": cam.cy,
            "width": cam.width,
            "height": cam.height,
            "estimated": bool(d.focal_estimated),
        },
    }


def load_actor(path: Path) -> Actor:
    """The profile at ``path``; MonocapError (one line) when it is missing, not a profile, of another skeleton, or
    its lengths or stature are not a person's."""
    import solver

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MonocapError(f"--actor {path}: no such file; give the OUT.actor.json an earlier fit wrote") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MonocapError(f"--actor {path}: not a JSON actor profile ({err})") from None
    if not isinstance(data, dict) or data.get("monocap_actor") != VERSION:
        raise MonocapError(f"--actor {path}: not a monocap actor profile (version {VERSION}); give OUT.actor.json")
    if data.get("skeleton") != "default" or data.get("joints") != list(bvh.default_skeleton().names):
        raise MonocapError(
            f"--actor {path}: measured on another skeleton ({data.get('skeleton')!r}), not the built-in one; "
            "make the profile again with --fit-proportions (or monocap calibrate)"
        )
    segments = data.get("segments")
    if not isinstance(segments, dict) or sorted(segments) != sorted(solver.SEGMENTS):
        raise MonocapError(f"--actor {path}: 'segments' must give every one of {', '.join(solver.SEGMENTS)}")
    for k, v in segments.items():
        if not isinstance(v, int | float) or not 0.02 <= v <= 1.5:
            raise MonocapError(f"--actor {path}: segment {k} is {v!r}; expected a length in metres, 0.02-1.5")
    height = data.get("height_m")
    lo, hi = HEIGHT_RANGE_M
    if not isinstance(height, int | float) or not lo <= height <= hi:
        raise MonocapError(f"--actor {path}: height_m {height!r} is not a person's; expected {lo:g}-{hi:g} m")
    camera = data.get("camera")
    numbers = isinstance(camera, dict) and all(
        isinstance(camera.get(k), int | float) for k in ("fx", "width", "height")
    )
    if camera is not None and not numbers:
        raise MonocapError(f"--actor {path}: 'camera' must give fx, width and height")
    layout = data.get("layout")
    if not isinstance(layout, str):
        raise MonocapError(f"--actor {path}: no 'layout' (the keypoint layout the profile was measured from)")
    ordered = tuple((k, float(segments[k])) for k in solver.SEGMENTS)
    return Actor(Path(path), layout, ordered, float(height), camera)


def check_actor_layout(actor: Actor, layout: Any) -> None:
    """MonocapError when ``actor`` was measured from another keypoint layout than ``layout``'s."""
    if actor.layout != layout.name:
        raise MonocapError(
            f"--actor {actor.path}: measured from {actor.layout} keypoints, but these are {layout.name}; use the "
            f"same pose model (or --layout {actor.layout}), or make a profile from this one"
        )
