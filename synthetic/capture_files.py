"""Writing a synthetic capture folder: keypoints, video, truth and what made it.

Files (see ``ARCHITECTURE.md``): ``keypoints.csv`` + ``keypoints.json`` (the noisy track, long CSV),
``video.mp4`` (optional; it carries the render tag of `synthetic.render_tag`), ``truth.bvh``, ``camera.json``,
``truth_joints.npz`` (``positions [frames, joints, 3]`` file units, ``joints`` names, plus ``keypoints_clean
[frames, keypoints, 2]`` and ``marker_visible [frames, keypoints]`` when a video is written) and ``capture.json``.
All are written to a hidden temporary folder inside the output folder and moved into place only when every file is
complete, so an interrupted write leaves none of them.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

import bvh
from capture.keypoint_files import write_keypoints

from .dataset import SyntheticCapture
from .errors import SyntheticError
from .proportions import segment_lengths
from .render_tag import RenderTag, write_render_tag

CAPTURE_FILES = (
    "keypoints.csv",
    "keypoints.json",
    "video.mp4",
    "truth.bvh",
    "camera.json",
    "truth_joints.npz",
    "capture.json",
)


def capture_description(
    capture: SyntheticCapture, *, body_width: float | None = None, video: bool = True
) -> dict[str, Any]:
    """The content of ``capture.json``."""
    guess = bvh.guess_units(capture.motion)
    layout = capture.layout
    reference = bvh.reference_rotations(capture.motion)
    return {
        "motion": capture.name,
        "frames": capture.motion.num_frames,
        "fps": capture.motion.fps,
        "seed": capture.noise.seed,
        "noise": asdict(capture.noise),
        "camera": capture.camera.to_dict(),
        "layout": layout.name,
        "units": {"unit": guess.unit, "up_axis": guess.up_axis, "metres_per_unit": _finite(guess.metres_per_unit)},
        "marker_colors": {k: [int(v) for v in capture.marker_colors[i]] for i, k in enumerate(layout.keypoints)},
        "body_width": body_width,
        "video": video,
        "joint_map": capture.joint_map.to_json(),
        "proportions": None if capture.proportions is None else capture.proportions.to_json(),
        "segment_lengths": segment_lengths(capture.motion.skeleton, capture.joint_map, reference),
    }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def write_capture(
    capture: SyntheticCapture,
    out_dir: str | os.PathLike[str],
    *,
    video: bool = True,
    body_width: float = 1.0,
    progress: Callable[[int], None] | None = None,
) -> list[Path]:
    """Write the capture folder ``out_dir`` (created if needed); returns the paths written.

    ``progress`` is called with the number of frames rendered. On any failure (or Ctrl-C) no file of the capture
    is left behind, and ``out_dir`` is removed again if this call created it.
    """
    return write_folder(
        out_dir,
        lambda tmp: _write_all(capture, tmp, video=video, body_width=body_width, progress=progress),
        stale=("video.mp4",),
    )


def write_folder(
    out_dir: str | os.PathLike[str], write_all: Callable[[Path], list[str]], *, stale: Iterable[str] = ()
) -> list[Path]:
    """Write a capture folder atomically; returns the paths written.

    ``write_all(tmp)`` writes the files into a hidden temporary folder inside ``out_dir`` (created if needed) and
    returns their names; they are then moved into ``out_dir``, and each name in ``stale`` that it did not write is
    removed there (an earlier capture's file would not match). On any failure (or Ctrl-C) no file of the capture is
    left behind, and ``out_dir`` is removed again if this call created it.
    """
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
        written = write_all(tmp)
        for name in written:
            os.replace(tmp / name, out / name)
        for name in stale:
            if name not in written and (out / name).exists():
                (out / name).unlink()
        return [out / name for name in written]
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_video_file(
    renderer: Any,
    path: Path,
    layout: str,
    motion: bvh.Motion,
    camera: Any,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Render every frame of ``renderer`` (`synthetic.render.Renderer` or `synthetic.render_people.PeopleRenderer`)
    to the mp4 ``path`` and tag it with the render tag (`synthetic.render_tag`: the layout's name ``layout``, the
    motion's frames and fps, the camera's image size), what `--model auto` recognises a render by."""
    renderer.write_video(str(path), motion.fps, progress)
    tag = RenderTag(layout, motion.num_frames, camera.width, camera.height, float(motion.fps))
    write_render_tag(path, tag)


def write_truth_joints(path: Path, motion: bvh.Motion, extra: dict[str, np.ndarray]) -> None:
    """Write ``truth_joints.npz`` of ``motion``: ``positions`` (world, file units), ``joints`` (names) and
    ``extra``'s arrays."""
    with open(path, "wb") as f:
        np.savez(f, positions=motion.world_positions(), joints=np.array(motion.skeleton.names), **extra)


def _write_all(
    capture: SyntheticCapture, folder: Path, *, video: bool, body_width: float, progress: Callable[[int], None] | None
) -> list[str]:
    names = []
    extra: dict[str, np.ndarray] = {"keypoints_clean": capture.clean.xy}
    if video:
        from .render import Renderer

        renderer = Renderer(capture.motion, capture.camera, capture.joint_map, body_width=body_width)
        write_video_file(renderer, folder / "video.mp4", capture.layout.name, capture.motion, capture.camera, progress)
        extra["marker_visible"] = renderer.marker_visible
        names.append("video.mp4")
    write_keypoints(capture.noisy, folder / "keypoints.csv", "long")
    names += ["keypoints.csv", "keypoints.json"]
    (folder / "truth.bvh").write_text(bvh.dumps(capture.motion), encoding="utf-8")
    capture.camera.save(folder / "camera.json")
    write_truth_joints(folder / "truth_joints.npz", capture.motion, extra)
    description = capture_description(capture, body_width=body_width if video else None, video=video)
    (folder / "capture.json").write_text(json.dumps(description, indent=2) + "\n", encoding="utf-8")
    names += ["truth.bvh", "camera.json", "truth_joints.npz", "capture.json"]
    return names
