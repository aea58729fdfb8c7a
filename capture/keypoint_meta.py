"""The metadata of a keypoint file: its sidecar (``<file>.json``: fps, image size, layout; the rules are in
`capture.keypoint_files`), the options that stand in for it, the layout inferred from keypoint names, and the
`Track2D` they complete."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CaptureError
from .layouts import LAYOUTS, Layout, get_layout
from .track import Track2D

SIDECAR_KEYS = ("fps", "width", "height", "layout")


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The sidecar of a keypoint file or folder: the same path with the suffix replaced by ``.json``."""
    p = Path(path)
    return p.with_suffix(".json") if p.suffix else p.with_name(p.name + ".json")


def write_sidecar(track: Track2D, path: str | os.PathLike[str]) -> None:
    """Write ``{"fps", "width", "height", "layout"}`` of ``track`` to ``path``."""
    data = {"fps": track.fps, "width": track.width, "height": track.height, "layout": track.layout.name}
    _write_text(Path(path), json.dumps(data, indent=2) + "\n")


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


def _write_text(path: Path, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as err:
        raise CaptureError(f"{path}: cannot write ({err.strerror})") from None
