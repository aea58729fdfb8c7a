"""Writing a capture folder of several people (`synthetic.people.PeopleCapture`).

Files: ``video.mp4`` (optional; every body in one render, `synthetic.render_people`, with the render tag of
`synthetic.render_tag`), ``camera.json`` (the one camera), ``capture.json`` (the scene: ``people`` with each
person's ``id``, ``motion``, ``yaw_deg`` and ``shift``, and what `capture_description` writes for one person), and
per person ``<id>`` = 1, 2, ...: ``truth_<id>.bvh``, ``keypoints_<id>.csv`` + ``keypoints_<id>.json`` (its noisy
track, long CSV) and ``truth_joints_<id>.npz`` (as ``truth_joints.npz`` of one person: ``positions``, ``joints``,
``keypoints_clean`` and, with a video, ``marker_visible`` including what the other bodies hide). Written like
`synthetic.write_capture`: into a hidden temporary folder first, moved into place once complete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import bvh
from capture.keypoint_files import write_keypoints

from .capture_files import CAPTURE_FILES, capture_description, write_folder, write_truth_joints, write_video_file
from .people import MAX_PEOPLE, PeopleCapture


def person_files(person: int) -> tuple[str, ...]:
    """The file names of person ``person`` (1, 2, ...) in a capture folder of several people."""
    return (f"truth_{person}.bvh", f"keypoints_{person}.csv", f"keypoints_{person}.json", f"truth_joints_{person}.npz")


PEOPLE_FILES = ("video.mp4", "camera.json", "capture.json") + tuple(
    name for i in range(1, MAX_PEOPLE + 1) for name in person_files(i)
)
"""Every name a capture folder of several people may hold."""
ALL_CAPTURE_FILES = tuple(dict.fromkeys(CAPTURE_FILES + PEOPLE_FILES))
"""The names `monocap synth` writes, of one person or several (an earlier folder of either kind may be replaced)."""


def people_description(capture: PeopleCapture, *, body_width: float | None, video: bool) -> dict:
    """The content of ``capture.json`` of several people."""
    first = capture_description(capture.people[0], body_width=body_width, video=video)
    for key in ("motion", "joint_map"):
        first.pop(key)
    first.update(
        {
            "scene": capture.scene,
            "spacing_m": capture.spacing_m,
            "people": [
                {
                    "id": i + 1,
                    "motion": p.name,
                    "yaw_deg": float(capture.yaw_deg[i]),
                    "shift": [float(v) for v in capture.shift[i]],
                    "seed": p.noise.seed,
                    "joint_map": p.joint_map.to_json(),
                }
                for i, p in enumerate(capture.people)
            ],
        }
    )
    return first


def write_people_capture(
    capture: PeopleCapture,
    out_dir: str | os.PathLike[str],
    *,
    video: bool = True,
    body_width: float = 1.0,
    progress: Callable[[int], None] | None = None,
) -> list[Path]:
    """Write the capture folder ``out_dir`` (see the module); returns the paths written. On any failure (or
    Ctrl-C) no file of the capture is left, and ``out_dir`` is removed again if this call created it."""
    return write_folder(
        out_dir,
        lambda tmp: _write_all(capture, tmp, video=video, body_width=body_width, progress=progress),
        stale=ALL_CAPTURE_FILES,  # an earlier capture's files that this one does not write would not match
    )


def _write_all(
    capture: PeopleCapture, folder: Path, *, video: bool, body_width: float, progress: Callable[[int], None] | None
) -> list[str]:
    names: list[str] = []
    visible = [None] * len(capture.people)
    first = capture.people[0]
    if video:
        from .render import Renderer
        from .render_people import BODY_TINTS, PeopleRenderer

        bodies = [Renderer(p.motion, p.camera, p.joint_map, body_width=body_width, body_rgb=BODY_TINTS[i])
                  for i, p in enumerate(capture.people)]  # fmt: skip
        renderer = PeopleRenderer(bodies)
        write_video_file(renderer, folder / "video.mp4", first.layout.name, first.motion, capture.camera, progress)
        visible = [r.marker_visible for r in renderer.renderers]
        names.append("video.mp4")
    capture.camera.save(folder / "camera.json")
    for i, p in enumerate(capture.people, start=1):
        write_keypoints(p.noisy, folder / f"keypoints_{i}.csv", "long")
        (folder / f"truth_{i}.bvh").write_text(bvh.dumps(p.motion), encoding="utf-8")
        extra = {"keypoints_clean": p.clean.xy}
        if visible[i - 1] is not None:
            extra["marker_visible"] = visible[i - 1]
        write_truth_joints(folder / f"truth_joints_{i}.npz", p.motion, extra)
        names += list(person_files(i))
    description = people_description(capture, body_width=body_width if video else None, video=video)
    (folder / "capture.json").write_text(json.dumps(description, indent=2) + "\n", encoding="utf-8")
    names += ["camera.json", "capture.json"]
    return names
