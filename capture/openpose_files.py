"""OpenPose JSON keypoint files (one ``*_keypoints.json`` per frame; the rules are in `capture.keypoint_files`):
reading a folder or a file, converted by name to a layout the solver knows, and writing a folder."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CaptureError
from .keypoint_meta import _finish, _write_text
from .layout_conversion import convert_layout
from .layouts import BODY25, COCO17, COCO18, HALPE26, Layout
from .track import Track2D

_OPENPOSE_DEFAULT = {BODY25.name: HALPE26, COCO18.name: COCO17}


# --- OpenPose ---------------------------------------------------------------------------------------------------
def _frame_key(path: Path) -> tuple[int, str]:
    numbers = re.findall(r"\d+", path.name[: -len("_keypoints.json")])
    return (int(numbers[-1]) if numbers else -1, path.name)


def _read_openpose_dir(p: Path, meta: dict[str, Any]) -> Track2D:
    files = sorted(p.glob("*_keypoints.json"), key=_frame_key)
    if not files:
        raise CaptureError(f"{p}: folder has no OpenPose *_keypoints.json files")
    return _read_openpose_files(files, meta, p)


def _read_openpose_files(files: list[Path], meta: dict[str, Any], p: Path) -> Track2D:
    frames: list[np.ndarray | None] = []
    native: Layout | None = None
    for f in files:
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise CaptureError(f"{f}:{err.lineno}: not valid JSON ({err.msg})") from None
        except (OSError, UnicodeDecodeError) as err:
            raise CaptureError(f"{f}: cannot read ({err})") from None
        people = data.get("people") if isinstance(data, dict) else None
        if not isinstance(people, list):
            raise CaptureError(f"{f}: not an OpenPose keypoint file (no 'people' list)")
        flat = people[0].get("pose_keypoints_2d", []) if people and isinstance(people[0], dict) else []
        if not flat:
            frames.append(None)
            continue
        try:
            values = np.asarray(flat, dtype=np.float64)
        except (TypeError, ValueError):
            raise CaptureError(f"{f}: pose_keypoints_2d holds something other than numbers") from None
        kind = {75: BODY25, 54: COCO18}.get(values.size) if values.ndim == 1 else None
        if kind is None:
            raise CaptureError(
                f"{f}: pose_keypoints_2d has {values.size} numbers; valid: 75 (BODY_25) or 54 (COCO-18) x,y,c triples"
            )
        if native is not None and kind.name != native.name:
            raise CaptureError(f"{f}: {kind.name} keypoints, but earlier frames are {native.name}; mixed layouts")
        native = kind
        triples = values.reshape(-1, 3)
        c = triples[:, 2]
        if not np.all(np.isfinite(c)) or (c < 0).any() or (c > 1).any():
            raise CaptureError(f"{f}: a confidence is outside [0, 1]")
        frames.append(triples)
    native = native or BODY25
    xy = np.full((len(frames), native.num_keypoints, 2), np.nan)
    score = np.full((len(frames), native.num_keypoints), np.nan)
    for i, triples in enumerate(frames):
        if triples is None:
            continue
        present = triples[:, 2] > 0
        xy[i, present] = triples[present, :2]
        score[i, present] = triples[present, 2]
    track = _finish(p, meta, native, xy, score)
    target = meta.get("layout") or _OPENPOSE_DEFAULT[native.name]
    return convert_layout(track, target)


# --- writing ----------------------------------------------------------------------------------------------------
def _write_openpose(track: Track2D, folder: Path) -> None:
    target = COCO18 if track.layout.name in (COCO17.name, COCO18.name) else BODY25
    op = convert_layout(track, target)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CaptureError(f"{folder}: cannot create the OpenPose folder ({err.strerror})") from None
    if any(folder.glob("*_keypoints.json")):
        raise CaptureError(f"{folder}: the folder already holds OpenPose *_keypoints.json files; choose an empty one")
    for i in range(op.num_frames):
        present = op.valid[i]
        triples = np.zeros((op.num_keypoints, 3))
        triples[present, :2] = op.xy[i, present]
        triples[present, 2] = op.score[i, present]
        person = {"person_id": [-1], "pose_keypoints_2d": triples.reshape(-1).tolist()}
        data = {"version": 1.3, "people": [person] if present.any() else []}
        _write_text(folder / f"{folder.name}_{i:012d}_keypoints.json", json.dumps(data) + "\n")
