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
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CaptureError
from .layouts import BODY25, COCO17, COCO18, HALPE26, LAYOUTS, Layout, get_layout
from .track import Track2D

FORMS = ("long", "wide", "openpose")
SIDECAR_KEYS = ("fps", "width", "height", "layout")
MAX_FRAMES = 10_000_000  # frame numbers are row indices; a larger one (over 3 days at 30 fps) is a mistake
_MISSING = {"", "nan", "NaN", "NAN"}
_OPENPOSE_DEFAULT = {BODY25.name: HALPE26, COCO18.name: COCO17}


# --- public API -------------------------------------------------------------------------------------------------
def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The sidecar of a keypoint file or folder: the same path with the suffix replaced by ``.json``."""
    p = Path(path)
    return p.with_suffix(".json") if p.suffix else p.with_name(p.name + ".json")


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


def write_sidecar(track: Track2D, path: str | os.PathLike[str]) -> None:
    """Write ``{"fps", "width", "height", "layout"}`` of ``track`` to ``path``."""
    data = {"fps": track.fps, "width": track.width, "height": track.height, "layout": track.layout.name}
    _write_text(Path(path), json.dumps(data, indent=2) + "\n")


def convert_layout(track: Track2D, layout: Layout) -> Track2D:
    """The track in another layout, keypoints matched by name; keypoints ``layout`` has and ``track`` lacks are
    missing (NaN)."""
    if layout.name == track.layout.name:
        return track
    xy = np.full((track.num_frames, layout.num_keypoints, 2), np.nan)
    score = np.full((track.num_frames, layout.num_keypoints), np.nan)
    for i, name in enumerate(layout.keypoints):
        if name in track.layout.keypoints:
            j = track.layout.keypoints.index(name)
            xy[:, i] = track.xy[:, j]
            score[:, i] = track.score[:, j]
    return Track2D(layout, xy, score, track.fps, track.width, track.height)


# --- metadata ---------------------------------------------------------------------------------------------------
def _read_sidecar(p: Path) -> dict[str, Any]:
    side = sidecar_path(p)
    if side == p or not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise CaptureError(f"{side}:{err.lineno}: sidecar is not valid JSON ({err.msg})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise CaptureError(f"{side}: cannot read the sidecar ({err})") from None
    if not isinstance(data, dict):
        raise CaptureError(f"{side}: sidecar must be a JSON object with keys {', '.join(SIDECAR_KEYS)}")
    unknown = sorted(set(data) - set(SIDECAR_KEYS))
    if unknown:
        raise CaptureError(f"{side}: unknown sidecar keys {', '.join(unknown)}; valid: {', '.join(SIDECAR_KEYS)}")
    out: dict[str, Any] = {}
    try:
        if data.get("fps") is not None:
            out["fps"] = _positive(float(data["fps"]), "fps", str(side))
        for key in ("width", "height"):
            if data.get(key) is not None:
                value = data[key]
                if isinstance(value, bool) or float(value) != int(value):
                    raise ValueError(value)
                out[key] = int(_positive(int(value), key, str(side)))
    except (TypeError, ValueError):
        raise CaptureError(f"{side}: fps must be a number and width/height whole numbers of pixels") from None
    if data.get("layout") is not None:
        try:
            out["layout"] = get_layout(str(data["layout"]))
        except CaptureError as err:
            raise CaptureError(f"{side}: {err}") from None
    out["source"] = str(side)
    return out


def _positive(value: float, what: str, where: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise CaptureError(f"{where}: {what} must be a positive number, got {value!r}")
    return value


def _merge_meta(
    p: Path, side: dict[str, Any], fps: float | None, width: int | None, height: int | None, layout: Any
) -> dict[str, Any]:
    """Sidecar values, else the options; an option that contradicts the sidecar is an error."""
    opts: dict[str, Any] = {"fps": fps, "width": width, "height": height, "layout": None}
    if layout is not None:
        opts["layout"] = layout if isinstance(layout, Layout) else get_layout(str(layout))
    flag = {"fps": "--fps", "width": "--size", "height": "--size", "layout": "--layout"}
    meta: dict[str, Any] = {}
    for key in SIDECAR_KEYS:
        mine, theirs = opts[key], side.get(key)
        if mine is not None and theirs is not None:
            a, b = (v.name if isinstance(v, Layout) else float(v) for v in (mine, theirs))
            if a != b:
                raise CaptureError(
                    f"{p}: the sidecar {side['source']} says {key} {_shown(theirs)} but {flag[key]} asks for "
                    f"{_shown(mine)}; drop the option or fix the sidecar"
                )
        meta[key] = theirs if theirs is not None else mine
    return meta


def _shown(value: Any) -> str:
    return value.name if isinstance(value, Layout) else f"{value:g}"


def _finish(p: Path, meta: dict[str, Any], layout: Layout, xy: np.ndarray, score: np.ndarray) -> Track2D:
    missing = []
    if meta.get("fps") is None:
        missing.append("the frame rate (pass --fps N)")
    if meta.get("width") is None or meta.get("height") is None:
        missing.append("the image size (pass --size WxH)")
    if missing:
        raise CaptureError(
            f"{p}: neither a sidecar ({sidecar_path(p)}) nor an option gives {' and '.join(missing)}; or write the "
            'sidecar as {"fps": F, "width": W, "height": H, "layout": NAME}'
        )
    return Track2D(layout, xy, score, float(meta["fps"]), int(meta["width"]), int(meta["height"]))


def _layout_for(p: Path, meta: dict[str, Any], names: set[str], lines: dict[str, int]) -> Layout:
    """The file's layout: sidecar/option, else the first known layout holding every name; errors name a line."""
    layout: Layout | None = meta.get("layout")
    if layout is not None:
        bad = sorted(n for n in names if n not in layout.keypoints)
        if bad:
            first = min(bad, key=lambda n: lines[n])
            raise CaptureError(
                f"{p}:{lines[first]}: unknown keypoint {first!r} for layout {layout.name}; valid: "
                f"{', '.join(layout.keypoints)}"
            )
        return layout
    for candidate in LAYOUTS.values():
        if names <= set(candidate.keypoints):
            return candidate
    best = max(LAYOUTS.values(), key=lambda lay: len(names & set(lay.keypoints)))
    bad = sorted((n for n in names if n not in best.keypoints), key=lambda n: lines[n])
    raise CaptureError(
        f"{p}:{lines[bad[0]]}: unknown keypoint {bad[0]!r}: the names match no known layout "
        f"({', '.join(LAYOUTS)}); closest is {best.name}: {', '.join(best.keypoints)}; or pass --layout"
    )


# --- CSV reading ------------------------------------------------------------------------------------------------
def _data_columns(text: str, header_line: int, width: int, p: Path) -> tuple[list[list[str]], list[int]]:
    """The cells after the header, column by column, and each row's line number (blank lines skipped).

    Plain files (no quotes, every line ``width`` fields) take a fast path through one ``str.split``; others go
    through the csv module. A row of the wrong width is a file:line error.
    """
    body = text.splitlines()[header_line:]
    if '"' not in text and all(body) and {line.count(",") for line in body} <= {width - 1}:
        cells = ",".join(body).split(",")
        return [cells[c::width] for c in range(width)], list(range(header_line + 1, header_line + 1 + len(body)))
    rows = list(csv.reader(body))
    lines = [header_line + 1 + i for i, row in enumerate(rows) if any(row)]
    kept = [rows[line - header_line - 1] for line in lines]
    for k, (row, line) in enumerate(zip(kept, lines, strict=True)):
        if len(row) == width:
            continue
        if len(row) > width and not any(c.strip() for c in row[width:]):
            kept[k] = row[:width]  # trailing commas
        else:
            raise CaptureError(f"{p}:{line}: {len(row)} fields, expected {width} (as in the header)")
    return [list(col) for col in zip(*kept, strict=True)] if kept else [[] for _ in range(width)], lines


def _numbers(cells: list[str], what: str, p: Path, lines: list[int]) -> np.ndarray:
    """Floats of a column ``[rows]``, NaN for empty cells; a non-numeric or infinite cell is a file:line error."""
    try:
        values = np.array([c or "nan" for c in cells] if "" in cells else cells, dtype=np.float64)
    except ValueError:
        values = None
    if values is None or np.isinf(values).any():
        out = []
        for cell, line in zip(cells, lines, strict=True):
            try:
                v = float(cell.strip() or "nan")
            except ValueError:
                v = np.inf
            if np.isinf(v):
                raise CaptureError(f"{p}:{line}: {what} {cell!r} is not a number; valid: a decimal number or empty")
            out.append(v)
        values = np.array(out, dtype=np.float64)
    return values


def _frames(cells: Any, p: Path, lines: list[int]) -> np.ndarray:
    values = _numbers(cells, "frame", p, lines)
    bad = ~np.isfinite(values) | (values < 0) | (values != np.round(values))
    if bad.any():
        i = int(np.argmax(bad))
        raise CaptureError(f"{p}:{lines[i]}: frame {cells[i]!r} is not valid; frames are whole numbers 0, 1, 2, ...")
    return values.astype(np.int64)


def _frame_count(frames: np.ndarray, p: Path, lines: list[int]) -> int:
    last = int(frames.max())
    if last >= MAX_FRAMES:
        i = int(np.argmax(frames))
        raise CaptureError(f"{p}:{lines[i]}: frame {last} is beyond the {MAX_FRAMES:,} frames a track may hold")
    return last + 1


def _check_scores(score: np.ndarray, p: Path, lines: list[int], cells: Any) -> None:
    bad = (score < 0) | (score > 1)
    if bad.any():
        i = int(np.argmax(bad))
        raise CaptureError(f"{p}:{lines[i]}: score {cells[i]!r} is outside [0, 1]; valid: 0 to 1, or empty")


def _check_pairs(x: np.ndarray, y: np.ndarray, p: Path, lines: list[int], where: str = "") -> None:
    half = np.isnan(x) != np.isnan(y)
    if half.any():
        i = int(np.argmax(half))
        raise CaptureError(f"{p}:{lines[i]}: {where}x and y must both be given or both be empty")


def _read_long(p: Path, text: str, header: list[str], header_line: int, meta: dict[str, Any]) -> Track2D:
    low = [c.lower() for c in header]
    if len(set(low)) != len(low) or not set(low) <= {"frame", "keypoint", "x", "y", "score"}:
        raise CaptureError(
            f"{p}:{header_line}: long CSV header {','.join(header)!r} has repeated or unknown columns; "
            "valid: frame,keypoint,x,y,score (score optional)"
        )
    columns, lines = _data_columns(text, header_line, len(header), p)
    if not lines:
        raise CaptureError(f"{p}: no keypoint rows after the header")
    col = {name: columns[i] for i, name in enumerate(low)}
    frames = _frames(col["frame"], p, lines)
    cells = col["keypoint"]
    clean = {cell: cell.strip().lower() for cell in dict.fromkeys(cells)}  # a file has few distinct cells
    first_line: dict[str, int] = {}  # the first line of each name
    for cell, name in clean.items():
        first_line.setdefault(name, lines[cells.index(cell)])
    layout = _layout_for(p, meta, set(first_line), first_line)
    code = {cell: layout.keypoints.index(name) for cell, name in clean.items()}
    kp = np.fromiter(map(code.__getitem__, cells), dtype=np.int64, count=len(cells))
    x = _numbers(col["x"], "x", p, lines)
    y = _numbers(col["y"], "y", p, lines)
    _check_pairs(x, y, p, lines)
    if "score" in col:
        score = _numbers(col["score"], "score", p, lines)
        _check_scores(score, p, lines, col["score"])
        score = np.where(np.isnan(score) & ~np.isnan(x), 1.0, score)
    else:
        score = np.where(np.isnan(x), np.nan, 1.0)
    n_frames = _frame_count(frames, p, lines)
    flat = frames * layout.num_keypoints + kp
    order = np.argsort(flat, kind="stable")
    dup = np.flatnonzero(flat[order][1:] == flat[order][:-1])
    if dup.size:
        i = int(order[dup[0] + 1])
        first = int(order[dup[0]])
        raise CaptureError(
            f"{p}:{lines[i]}: duplicate row for frame {frames[i]} keypoint {clean[cells[i]]!r} (first at line "
            f"{lines[first]}); give each keypoint of a frame once"
        )
    xy = np.full((n_frames * layout.num_keypoints, 2), np.nan)
    sc = np.full(n_frames * layout.num_keypoints, np.nan)
    xy[flat, 0], xy[flat, 1], sc[flat] = x, y, score
    return _finish(
        p, meta, layout, xy.reshape(n_frames, layout.num_keypoints, 2), sc.reshape(n_frames, layout.num_keypoints)
    )


def _read_wide(p: Path, text: str, header: list[str], header_line: int, meta: dict[str, Any]) -> Track2D:
    low = [c.lower() for c in header]
    if len(set(low)) != len(low):
        dup = next(c for c in header if low.count(c.lower()) > 1)
        raise CaptureError(f"{p}:{header_line}: column {dup!r} appears twice in the header")
    fields: dict[str, dict[str, int]] = {}
    for i, c in enumerate(header):
        if c.lower() == "frame":
            continue
        m = re.match(r"^(.+)_(x|y|score)$", c.lower())
        if not m:
            raise CaptureError(
                f"{p}:{header_line}: column {c!r} is not <name>_x, <name>_y or <name>_score; valid wide header: "
                "frame,<name>_x,<name>_y,<name>_score"
            )
        fields.setdefault(m.group(1), {})[m.group(2)] = i
    for name, parts in fields.items():
        if "x" not in parts or "y" not in parts:
            raise CaptureError(f"{p}:{header_line}: keypoint {name!r} needs both {name}_x and {name}_y columns")
    layout = _layout_for(p, meta, set(fields), dict.fromkeys(fields, header_line))
    columns, lines = _data_columns(text, header_line, len(header), p)
    if not lines:
        raise CaptureError(f"{p}: no frame rows after the header")
    frames = _frames(columns[low.index("frame")], p, lines)
    order = np.argsort(frames, kind="stable")
    dup = np.flatnonzero(frames[order][1:] == frames[order][:-1])
    if dup.size:
        i, first = int(order[dup[0] + 1]), int(order[dup[0]])
        raise CaptureError(
            f"{p}:{lines[i]}: duplicate row for frame {frames[i]} (first at line {lines[first]}); one row per frame"
        )
    n_frames = _frame_count(frames, p, lines)
    xy = np.full((n_frames, layout.num_keypoints, 2), np.nan)
    sc = np.full((n_frames, layout.num_keypoints), np.nan)
    for name, parts in fields.items():
        k = layout.index(name)
        x = _numbers(columns[parts["x"]], f"{name}_x", p, lines)
        y = _numbers(columns[parts["y"]], f"{name}_y", p, lines)
        _check_pairs(x, y, p, lines, f"{name}: ")
        if "score" in parts:
            s = _numbers(columns[parts["score"]], f"{name}_score", p, lines)
            _check_scores(s, p, lines, columns[parts["score"]])
            s = np.where(np.isnan(s) & ~np.isnan(x), 1.0, s)
        else:
            s = np.where(np.isnan(x), np.nan, 1.0)
        xy[frames, k, 0], xy[frames, k, 1], sc[frames, k] = x, y, s
    return _finish(p, meta, layout, xy, sc)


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
def _fmt(values: np.ndarray) -> list[str]:
    """Shortest round-trip text of each float, empty for NaN."""
    return ["" if v != v else repr(v) for v in values.tolist()]


def _long_text(track: Track2D) -> str:
    n, k = track.num_frames, track.num_keypoints
    frames = np.repeat(np.arange(n), k).tolist()
    names = list(track.layout.keypoints) * n
    xs, ys = _fmt(track.xy[..., 0].reshape(-1)), _fmt(track.xy[..., 1].reshape(-1))
    scores = _fmt(track.score.reshape(-1))
    lines = ["frame,keypoint,x,y,score"]
    lines += [f"{f},{kp},{x},{y},{s}" for f, kp, x, y, s in zip(frames, names, xs, ys, scores, strict=True)]
    return "\n".join(lines) + "\n"


def _wide_text(track: Track2D) -> str:
    header = ["frame"] + [f"{kp}_{c}" for kp in track.layout.keypoints for c in ("x", "y", "score")]
    cols = np.concatenate([track.xy, track.score[..., None]], axis=-1).reshape(track.num_frames, -1)
    lines = [",".join(header)]
    lines += [f"{i}," + ",".join(_fmt(row)) for i, row in enumerate(cols)]
    return "\n".join(lines) + "\n"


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


def _write_text(path: Path, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as err:
        raise CaptureError(f"{path}: cannot write ({err.strerror})") from None
