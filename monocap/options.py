"""Command-line options shared by several commands (`detect`, `video`, `fit`), and their parsing.

Each ``*_option()`` returns a fresh typer option declaration, so every command spells an option (name, default,
help) the same way. Parsers turn option text into values and raise `MonocapError` (one line) on bad input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from capture import Track2D

from .errors import MonocapError

FILTERS = ("none", "oneeuro", "butterworth")


# --- parsing ----------------------------------------------------------------------------------------------------
def _filter_key(name: str) -> str:
    return name.strip().lower().replace("-", "").replace("_", "")


def check_filter(name: str) -> str:
    """The canonical name of a ``--filter`` value (``none``, ``oneeuro``, ``butterworth``); MonocapError if unknown."""
    key = _filter_key(name)
    if key not in FILTERS:
        raise MonocapError(f"unknown --filter {name!r}; valid: {', '.join(FILTERS)}")
    return key


def apply_filter(track: Track2D, name: str) -> Track2D:
    """The track filtered by ``name`` (``none``, ``oneeuro`` or ``butterworth``, zero-phase) with the defaults of
    `capture.filtering` (which also fills gaps of up to 10 frames)."""
    key = check_filter(name)
    if key == "none":
        return track
    from capture import filtering

    return filtering.one_euro(track) if key == "oneeuro" else filtering.butterworth(track)


def parse_size(text: str | None) -> tuple[int | None, int | None]:
    """``--size 1920x1080`` -> (1920, 1080); None -> (None, None); MonocapError otherwise."""
    if text is None:
        return None, None
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        w = h = 0
    if len(parts) != 2 or w < 16 or h < 16:
        raise MonocapError(f"--size must be WIDTHxHEIGHT in pixels, at least 16x16 (e.g. 1920x1080), got {text!r}")
    return w, h


def check_camera_choice(camera: Path | None, fov: float | None, focal: float | None) -> None:
    """MonocapError unless at most one of ``--camera``, ``--fov`` and ``--focal`` is given, each valid."""
    given = [name for name, v in (("--camera", camera), ("--fov", fov), ("--focal", focal)) if v is not None]
    if len(given) > 1:
        raise MonocapError(
            f"{' and '.join(given)} are mutually exclusive: give one camera description (a calibrated camera.json, "
            "a horizontal field of view in degrees, or a focal length in pixels), or none to estimate the focal length"
        )
    if fov is not None and not 1.0 <= fov <= 179.0:
        raise MonocapError(f"--fov {fov:g}: expected a horizontal field of view in degrees, between 1 and 179")
    if focal is not None and not focal > 0:
        raise MonocapError(f"--focal {focal:g}: expected a focal length in pixels, greater than 0")


def model_path(model: str) -> Path | None:
    """The ``--model`` value as a path when it names an existing file (so outputs can be checked against it)."""
    path = Path(model).expanduser()
    return path if path.is_file() else None


# --- option declarations ----------------------------------------------------------------------------------------
def model_option() -> Any:
    return typer.Option(
        "markers",
        "--model",
        help="Pose model: 'markers' (default: the built-in colour-marker detector, for monocap synthetic renders "
        "only), an ONNX file, or a registry name. For real videos pass a real model, e.g. "
        "--model yolo11n-pose.onnx.",
    )


def model_type_option() -> Any:
    return typer.Option(None, "--model-type", help="Model family, if not recognised.")


def detector_option() -> Any:
    return typer.Option(None, "--detector", help="Person-detector ONNX for top-down models.")


def person_option() -> Any:
    return typer.Option(
        None,
        "--person",
        help="Who to follow: N (the N-th person from the left in the first frame, from 0) or a box "
        "x1,y1,x2,y2 in pixels. Default: the largest, most central person.",
    )


def start_option() -> Any:
    return typer.Option(None, "--start", help="First frame: 120 or 120f (frame), 2.5s (seconds).")


def end_option() -> Any:
    return typer.Option(None, "--end", help="Stop before this frame or time (same syntax).")


def step_option() -> Any:
    return typer.Option(1, "--step", min=1, help="Keep every Nth frame.")


def filter_option() -> Any:
    return typer.Option("none", "--filter", help="2D smoothing: none, oneeuro, butterworth.")


def threads_option() -> Any:
    return typer.Option(None, "--threads", min=1, help="CPU threads for the model.")


def skeleton_option() -> Any:
    return typer.Option(
        None,
        "--skeleton",
        help="Target skeleton: a BVH file whose hierarchy the output uses unchanged (default: "
        "the built-in default skeleton).",
    )


def map_option() -> Any:
    return typer.Option(None, "--map", help="Joint map MAP.toml: keypoint -> joint (default: by joint names).")


def camera_option() -> Any:
    return typer.Option(None, "--camera", help="Calibrated camera.json (the output is then in its world frame).")


def fov_option() -> Any:
    return typer.Option(None, "--fov", help="Horizontal field of view in degrees (instead of --camera).")


def focal_option() -> Any:
    return typer.Option(None, "--focal", help="Focal length in pixels (instead of --camera).")


def height_option() -> Any:
    return typer.Option(None, "--height", help="Scale the skeleton to this stature in metres.")


def smooth_option() -> Any:
    return typer.Option(
        1.0,
        "--smooth",
        help="Temporal smoothing, relative to the default 1: more (4-16) steadies slow motions (exercises, turning "
        "on the spot), less (0.25-0.5) follows quick limb swings (walking, running) more closely; 0 turns it off.",
    )


def contacts_option() -> Any:
    return typer.Option(
        True,
        "--contacts/--no-contacts",
        help="Hold a foot still where its ankle stands still in the image (no foot skating, and a leg that drifted "
        "off a planted foot is brought back); --no-contacts for feet that slide on purpose (skating, dance spins).",
    )
