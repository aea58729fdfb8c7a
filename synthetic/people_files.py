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
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

import bvh
from capture.keypoint_files import write_keypoints

from .capture_files import CAPTURE_FILES, capture_description
from .errors import SyntheticError
from .people import MAX_PEOPLE, PeopleCapture
from .render_tag import RenderTag, write_render_tag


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
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SyntheticError(f"{out}: exists and is not a folder; choose another output folder")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SyntheticError(f"{out}: cannot create the output folder ({err.strerror})") from None
    tmp = Path(tempfile.mkdtemp(prefix=".synth-", dir=out))
    try:
        names = _write_all(capture, tmp, video=video, body_width=body_width, progress=progress)
        for name in ALL_CAPTURE_FILES:  # an earlier capture's files that this one does not write would not match
            if name not in names and (out / name).exists():
                (out / name).unlink()
        for name in names:
            os.replace(tmp / name, out / name)
        return [out / name for name in names]
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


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
        renderer.write_video(str(folder / "video.mp4"), first.motion.fps, progress)
        tag = RenderTag(first.layout.name, first.motion.num_frames, capture.camera.width, capture.camera.height,
                        float(first.motion.fps))  # fmt: skip
        write_render_tag(folder / "video.mp4", tag)
        visible = [r.marker_visible for r in renderer.renderers]
        names.append("video.mp4")
    capture.camera.save(folder / "camera.json")
    for i, p in enumerate(capture.people, start=1):
        write_keypoints(p.noisy, folder / f"keypoints_{i}.csv", "long")
        (folder / f"truth_{i}.bvh").write_text(bvh.dumps(p.motion), encoding="utf-8")
        extra = {"keypoints_clean": p.clean.xy}
        if visible[i - 1] is not None:
            extra["marker_visible"] = visible[i - 1]
        with open(folder / f"truth_joints_{i}.npz", "wb") as f:
            np.savez(f, positions=p.motion.world_positions(), joints=np.array(p.motion.skeleton.names), **extra)
        names += list(person_files(i))
    description = people_description(capture, body_width=body_width if video else None, video=video)
    (folder / "capture.json").write_text(json.dumps(description, indent=2) + "\n", encoding="utf-8")
    names += ["camera.json", "capture.json"]
    return names
