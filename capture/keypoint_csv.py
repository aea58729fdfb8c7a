"""Keypoint CSV files, long and wide (the forms are described in `capture.keypoint_files`): reading the rows after
the header into arrays with ``file:line`` errors, and the text of each form."""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CaptureError
from .keypoint_meta import _finish, _layout_for
from .track import Track2D

MAX_FRAMES = 10_000_000  # frame numbers are row indices; a larger one (over 3 days at 30 fps) is a mistake
_MISSING = {"", "nan", "NaN", "NAN"}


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
