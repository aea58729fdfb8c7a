"""Keypoint files: long CSV, wide CSV and OpenPose JSON folders, read into and written from `Track2D`.

Forms (`read_keypoints` tells them apart by content, never by extension):

- **long CSV** (the canonical form): header ``frame,keypoint,x,y,score`` (columns in any order; ``score`` may be
  left out: score 1), one row per keypoint per frame, keypoint by name. A missing keypoint is an absent row or a
  row with empty (or ``nan``) x and y. The writer writes every keypoint of every frame, missing ones with empty
  x, y and score, so the number of frames survives a round trip.
- **wide CSV**: one row per frame, columns ``frame,<name>_x,<name>_y[,<name>_score]``; score columns are optional
  (score 1 when absent).
- **OpenPose JSON folder**: one ``*_keypoints.json`` per frame, ordered by the frame number in the name;
  ``people[0].pose_keypoints_2d`` holds flat ``x, y, c`` triples, 75 numbers for BODY_25, 54 for COCO-18;
  ``c == 0`` means missing; a frame with no people is a frame with every keypoint missing. The points are converted
  **by name** to a layout the joint-map rules and the solver know: BODY_25 -> Halpe-26 (Halpe's ``neck`` and
  mid-hip ``hip`` are OpenPose's Neck and MidHip; Halpe's ``head`` stays missing), COCO-18 -> COCO-17 (the neck is
  dropped). Pass ``layout="body25"`` / ``"coco18"`` to keep OpenPose's own order, or any layout to convert to it.

Frame numbers are row indices of the track: frame ``n`` of a CSV is ``xy[n]``; frames without any row are frames
with every keypoint missing. Coordinates are pixels (origin top-left, y down), scores in [0, 1].

**Sidecar**: fps, image size and layout come from ``<file>.json`` beside the file, the same path with the suffix
replaced by ``.json`` (``keypoints.csv`` -> ``keypoints.json``; an OpenPose folder ``pose/`` -> ``pose.json``),
holding ``{"fps": 30, "width": 1920, "height": 1080, "layout": "coco17"}``. When there is no sidecar (or it lacks a
key) the ``fps``/``width``/``height``/``layout`` options give them; an option that disagrees with the sidecar is an
error. Without either, the layout is inferred from the keypoint names (the first of COCO-17, Halpe-26,
BlazePose-33, BODY_25, COCO-18 that holds them all); fps and image size must be given (``--fps``, ``--size WxH``).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

from .errors import CaptureError
from .keypoint_csv import MAX_FRAMES as MAX_FRAMES
from .keypoint_csv import _long_text, _read_long, _read_wide, _wide_text
from .keypoint_meta import SIDECAR_KEYS as SIDECAR_KEYS
from .keypoint_meta import _merge_meta, _read_sidecar, _write_text
from .keypoint_meta import sidecar_path as sidecar_path
from .keypoint_meta import write_sidecar as write_sidecar
from .layout_conversion import convert_layout as convert_layout
from .layouts import Layout
from .openpose_files import _read_openpose_dir, _read_openpose_files, _write_openpose
from .track import Track2D

FORMS = ("long", "wide", "openpose")


# --- public API -------------------------------------------------------------------------------------------------
def read_keypoints(
    path: str | os.PathLike[str],
    *,
    fps: float | None = None,
    width: int | None = None,
    height: int | None = None,
    layout: str | Layout | None = None,
) -> Track2D:
    """Read a keypoint file (long or wide CSV) or an OpenPose JSON folder into a `Track2D`.

    fps, image size and layout come from the sidecar (see the module docstring), else from these options. For an
    OpenPose folder, ``layout`` is the layout to convert to. CaptureError (one line, ``file:line:`` for rows) on
    anything malformed.
    """
    p = Path(path)
    if not p.exists():
        raise CaptureError(f"{p}: no such keypoint file or folder")
    meta = _merge_meta(p, _read_sidecar(p), fps, width, height, layout)
    if p.is_dir():
        return _read_openpose_dir(p, meta)
    try:
        with open(p, encoding="utf-8-sig", newline="") as f:
            text = f.read()
    except UnicodeDecodeError:
        raise CaptureError(
            f"{p}: not a text file; expected a keypoint CSV (long or wide) or an OpenPose folder"
        ) from None
    except OSError as err:
        raise CaptureError(f"{p}: cannot read ({err.strerror})") from None
    stripped = text.lstrip()
    if not stripped:
        raise CaptureError(f"{p}: empty file; expected a CSV header such as frame,keypoint,x,y,score")
    if stripped.startswith("{"):
        return _read_openpose_files([p], meta, p)
    rows = csv.reader(text.splitlines())
    header, header_line = [], 0
    for i, row in enumerate(rows, start=1):
        if any(cell.strip() for cell in row):
            header, header_line = [cell.strip() for cell in row], i
            break
    form = csv_form(header)
    if form == "long":
        return _read_long(p, text, header, header_line, meta)
    if form == "wide":
        return _read_wide(p, text, header, header_line, meta)
    raise CaptureError(
        f"{p}:{header_line}: header {','.join(header)!r} matches no keypoint file form; valid: long "
        "'frame,keypoint,x,y,score' or wide 'frame,<name>_x,<name>_y,<name>_score'"
    )


def csv_form(header: list[str]) -> str | None:
    """The keypoint CSV form a header row (its cells) belongs to: ``"long"``, ``"wide"`` or None (neither), by the
    rule `read_keypoints` applies (column names, any order and case)."""
    cols = {c.strip().lower() for c in header}
    if {"frame", "keypoint", "x", "y"} <= cols:
        return "long"
    if "frame" in cols and any(c.endswith("_x") for c in cols):
        return "wide"
    return None


def write_keypoints(
    track: Track2D,
    path: str | os.PathLike[str],
    form: str = "long",
    *,
    sidecar: bool | str | os.PathLike[str] = True,
) -> None:
    """Write ``track`` as ``form`` (``long``, ``wide`` or ``openpose``) and its sidecar.

    ``path`` is a file for the CSV forms and a folder (created) for ``openpose``, whose files are
    ``<folder name>_<frame:012d>_keypoints.json`` (the folder must not hold such files already). OpenPose output
    converts the track by name to COCO-18 when its layout is COCO-17 or COCO-18, else to BODY_25. ``sidecar``: True
    writes `sidecar_path(path)`, False none, a path writes it there (callers that write through a temporary file
    pass the final sidecar path).
    """
    if form not in FORMS:
        raise CaptureError(f"unknown keypoint file form {form!r}; valid: {', '.join(FORMS)}")
    p = Path(path)
    if form == "long":
        _write_text(p, _long_text(track))
    elif form == "wide":
        _write_text(p, _wide_text(track))
    else:
        _write_openpose(track, p)
    if sidecar is not False:
        write_sidecar(track, sidecar_path(p) if sidecar is True else Path(sidecar))
