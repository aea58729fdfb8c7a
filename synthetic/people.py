"""Several people filmed by one camera: known motions placed apart in one world, crossing in front of each other.

Conventions: the motions must be Y-up (the built-in ones are: metres, floor at the lowest sole); the scene's
ground plane is X-Z, and the camera stands on the +Z side looking toward -Z at azimuth 0 (``--azimuth`` turns it
about the scene's centre as `synthetic.place_camera` does). Each motion is turned about +Y (``yaw``) and moved
(``shift``, file units), so its root path lands where the scene puts it; nothing else of the motion changes.

Scenes (person ``i`` = 0, 1, 2 in the order given; ``spacing`` in metres):
- ``cross``: person ``i`` keeps to a lane at depth ``z = -i * spacing`` (person 0 nearest the camera). A motion
  whose root travels (more than `TRAVEL_M` over the clip) is turned to walk across the view, along +X for the
  first, third, ... traveller and -X for the second, with the middle of its path at ``x = 0``, so travellers in
  neighbouring lanes pass in front of each other halfway through the clip. A motion that stays in place faces the
  camera in its lane; several of them stand ``spacing`` apart along X around ``x = 0``, where travellers pass.
- ``apart``: person ``i`` at ``x = (i - (n - 1) / 2) * spacing``, ``z = -i * spacing / 2`` (side by side, each a
  little farther away); travellers all walk along +X, so no one crosses anyone.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

import bvh
from capture import COCO17, Camera, Layout

from .dataset import SyntheticCapture, default_joint_map, make_capture
from .errors import SyntheticError
from .noise import NoiseConfig
from .placement import CameraPlacement, SyntheticWarning, _camera_at, _fitting_distance, framing
from .projection import keypoint_positions, subject_frame

SCENES = ("cross", "apart")
MAX_PEOPLE = 3
TRAVEL_M = 0.5  # a root that moves more than this over the clip travels


@dataclass(frozen=True, eq=False)
class PeopleCapture:
    """Several known motions seen by one camera.

    Attributes:
        people: one `SyntheticCapture` per person (its placed motion, the shared camera, its keypoints, its noise);
            person ``i`` has identity ``i + 1`` in the capture folder.
        camera: the shared camera (world = the placed motions' world).
        scene: ``cross`` or ``apart``; spacing_m: the scene's spacing in metres.
        yaw_deg: ``[people]`` each motion's turn about +Y; shift: ``[people, 3]`` its move, file units.
    """

    people: tuple[SyntheticCapture, ...]
    camera: Camera
    scene: str
    spacing_m: float
    yaw_deg: np.ndarray
    shift: np.ndarray


def _yaw(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def placed(motion: bvh.Motion, yaw_deg: float, shift: np.ndarray) -> bvh.Motion:
    """``motion`` turned by ``yaw_deg`` about +Y (through the world origin) and moved by ``shift [3]``."""
    rot = _yaw(yaw_deg)
    sk = motion.skeleton
    local = motion.local_rotations().copy()
    roots = list(sk.roots)
    local[:, roots] = rot @ local[:, roots]
    trans = motion.local_translations()[:, roots] @ rot.T + np.asarray(shift)
    return bvh.Motion.from_rotations(sk, trans, local, motion.frame_time)


def _heading(v: np.ndarray) -> float:
    return math.degrees(math.atan2(v[0], v[2]))


def _placements(motions: list[bvh.Motion], layout: Layout, scene: str, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """``(yaw_deg [people], shift [people, 3])`` of the scene (see the module)."""
    n = len(motions)
    yaws, shifts = np.zeros(n), np.zeros((n, 3))
    roots = [m.world_positions()[:, m.skeleton.roots[0]] for m in motions]
    travel = [r[-1] - r[0] for r in roots]
    travels = [float(np.hypot(t[0], t[2])) > TRAVEL_M for t in travel]
    still = [i for i in range(n) if not travels[i]]
    moving = 0
    for i, m in enumerate(motions):
        facing = subject_frame(m, default_joint_map(m, layout)).forward
        if travels[i]:
            across = 1.0 if (moving % 2 == 0 or scene == "apart") else -1.0
            yaws[i] = 90.0 * across - _heading(travel[i])
            moving += 1
        else:
            yaws[i] = -_heading(facing)  # face the camera (+Z)
        path = roots[i] @ _yaw(yaws[i]).T
        middle = path[len(path) // 2] if travels[i] else path.mean(axis=0)
        if scene == "cross":
            x = 0.0 if travels[i] else (still.index(i) - (len(still) - 1) / 2) * spacing
            target = np.array([x, 0.0, -i * spacing])
        else:
            target = np.array([(i - (n - 1) / 2) * spacing, 0.0, -i * spacing / 2])
        shifts[i] = target - np.array([middle[0], 0.0, middle[2]])
    return yaws, shifts


def make_people_capture(
    motions: list[bvh.Motion],
    *,
    names: list[str] | None = None,
    scene: str = "cross",
    spacing_m: float = 1.5,
    layout: Layout = COCO17,
    placement: CameraPlacement = CameraPlacement(),
    noise: NoiseConfig | None = None,
) -> PeopleCapture:
    """Two or three motions placed in one scene (see the module) and filmed by one camera.

    The camera (``placement``, `synthetic.CameraPlacement`) looks at the centre of everyone's keypoints over the
    clip from its azimuth (0: the scene's front), at its height above the floor (default 0.72 of the first person's
    height) and distance (default: the nearest at which every keypoint of everyone stays inside the image with its
    margin); its distortion is not applied. Noise as `synthetic.make_capture`, person ``i`` drawn with ``seed + i``.
    SyntheticError for fewer than two or more than `MAX_PEOPLE` motions, an unknown scene, motions of different
    lengths, rates, units or up axes.
    """
    names = names or [f"motion {i + 1}" for i in range(len(motions))]
    if not 2 <= len(motions) <= MAX_PEOPLE:
        raise SyntheticError(f"several people: give 2 to {MAX_PEOPLE} motions, got {len(motions)}")
    if scene not in SCENES:
        raise SyntheticError(f"unknown scene {scene!r}; valid: {', '.join(SCENES)}")
    if not (math.isfinite(spacing_m) and 0.3 <= spacing_m <= 20.0):
        raise SyntheticError(f"spacing must be between 0.3 and 20 metres, got {spacing_m!r}")
    guesses = [bvh.guess_units(m) for m in motions]
    if any(g.up_axis != "+Y" for g in guesses) or len({g.unit for g in guesses}) != 1:
        raise SyntheticError("several people: every motion must be Y-up and in the same unit (the built-in ones are)")
    if len({m.num_frames for m in motions}) != 1 or len({round(m.fps, 6) for m in motions}) != 1:
        raise SyntheticError("several people: every motion needs the same number of frames and the same rate")
    per_metre = 1.0 / guesses[0].metres_per_unit if math.isfinite(guesses[0].metres_per_unit) else 1.0
    yaws, shifts = _placements(motions, layout, scene, spacing_m * per_metre)
    moved = [placed(m, y, s) for m, y, s in zip(motions, yaws, shifts, strict=True)]
    maps = [default_joint_map(m, layout, source=n) for m, n in zip(moved, names, strict=True)]
    points = np.concatenate([keypoint_positions(m, jm) for m, jm in zip(moved, maps, strict=True)], axis=1)
    frames = [subject_frame(m, jm) for m, jm in zip(moved, maps, strict=True)]
    lo, hi = np.nanmin(points.reshape(-1, 3), axis=0), np.nanmax(points.reshape(-1, 3), axis=0)
    frame = replace(
        frames[0],
        forward=np.array([0.0, 0.0, 1.0]),
        left=np.array([1.0, 0.0, 0.0]),
        floor=min(f.floor for f in frames),
        centre=0.5 * (lo + hi),
    )
    base = placement.lens()
    h = placement.height_above_floor(frame.stature)
    distance = placement.distance
    if distance is None:
        distance = _fitting_distance(base, frame, points, placement.azimuth_deg, h, placement.margin)
    camera = _camera_at(base, frame, placement.azimuth_deg, float(distance), h)
    seen = framing(points, camera)
    if seen.sees_nothing:
        raise SyntheticError("the camera sees none of the people; leave --distance and --camera-height out")
    if seen.keypoints_out:
        warnings.warn(
            f"{seen.keypoints_out} keypoints in {seen.frames_out} of {points.shape[0]} frames are outside the image "
            "or behind the camera; leave --distance out to frame everyone",
            SyntheticWarning,
            stacklevel=2,
        )
    config = noise or NoiseConfig()
    people = tuple(
        make_capture(m, layout=layout, joint_map=jm, camera=camera, noise=replace(config, seed=config.seed + i), name=n)
        for i, (m, jm, n) in enumerate(zip(moved, maps, names, strict=True))
    )
    return PeopleCapture(people, camera, scene, float(spacing_m), yaws, shifts)
