"""Command-line options shared by several commands (`detect`, `video`, `fit`), and their parsing.

Each ``*_option()`` returns a fresh typer option declaration, so every command spells an option (name, default,
help) the same way. Parsers turn option text into values and raise `MonocapError` (one line) on bad input.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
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


FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)
"""The diagonal of a 36 x 24 mm film frame (43.27 mm): a 35 mm-equivalent focal length is the focal length that
would give the same field of view across the diagonal on that frame (the crop-factor definition, as phones and
EXIF's ``FocalLengthIn35mmFilm`` quote it)."""

CAMERA_OPTIONS = ("--camera", "--fov", "--fov-h", "--fov-v", "--focal", "--focal-35mm")


@dataclass(frozen=True)
class Lens:
    """How the user described the camera's focal length (at most one field set; none: estimate it).

    Attributes:
        fov_deg: field of view across the image's long side, degrees (``--fov``; the same axis as the fallback of
            60 degrees used when the keypoints do not fix the focal length).
        fov_h_deg: horizontal field of view, degrees (``--fov-h``); fov_v_deg: vertical (``--fov-v``).
        focal_px: focal length in pixels (``--focal``).
        focal_35mm: 35 mm-equivalent focal length in millimetres (``--focal-35mm``; see `FILM_DIAGONAL_MM`).
    """

    fov_deg: float | None = None
    fov_h_deg: float | None = None
    fov_v_deg: float | None = None
    focal_px: float | None = None
    focal_35mm: float | None = None

    def given(self) -> list[str]:
        """The options set, as the user spelled them."""
        values = (self.fov_deg, self.fov_h_deg, self.fov_v_deg, self.focal_px, self.focal_35mm)
        return [name for name, v in zip(CAMERA_OPTIONS[1:], values, strict=True) if v is not None]

    def focal_for(self, width: int, height: int) -> float | None:
        """The focal length in pixels for an image of ``width`` x ``height`` pixels (None: none was given)::

        --fov F         f = (max(width, height) / 2) / tan(F / 2)
        --fov-h F       f = (width / 2) / tan(F / 2)
        --fov-v F       f = (height / 2) / tan(F / 2)
        --focal-35mm E  f = E * hypot(width, height) / 43.27 mm
        """
        for fov, span in ((self.fov_deg, max(width, height)), (self.fov_h_deg, width), (self.fov_v_deg, height)):
            if fov is not None:
                return 0.5 * span / math.tan(math.radians(fov) / 2.0)
        if self.focal_35mm is not None:
            return self.focal_35mm * math.hypot(width, height) / FILM_DIAGONAL_MM
        return self.focal_px


def check_camera_choice(camera: Path | None, lens: Lens) -> None:
    """MonocapError unless at most one of ``--camera``, ``--fov``, ``--fov-h``, ``--fov-v``, ``--focal`` and
    ``--focal-35mm`` is given, each valid."""
    given = (["--camera"] if camera is not None else []) + lens.given()
    if len(given) > 1:
        raise MonocapError(
            f"{' and '.join(given)} are mutually exclusive: give one camera description (a calibrated camera.json, "
            "a field of view in degrees across the long side (--fov), the width (--fov-h) or the height (--fov-v), "
            "a focal length in pixels (--focal) or its 35 mm equivalent in mm (--focal-35mm)), or none to "
            "estimate the focal length"
        )
    for name, fov, across in (
        ("--fov", lens.fov_deg, "the image's long side"),
        ("--fov-h", lens.fov_h_deg, "the image's width"),
        ("--fov-v", lens.fov_v_deg, "the image's height"),
    ):
        if fov is not None and not 1.0 <= fov <= 179.0:
            raise MonocapError(f"{name} {fov:g}: expected the field of view across {across} in degrees, 1 to 179")
    if lens.focal_px is not None and not lens.focal_px > 0:
        raise MonocapError(f"--focal {lens.focal_px:g}: expected a focal length in pixels, greater than 0")
    if lens.focal_35mm is not None and not 2.0 <= lens.focal_35mm <= 2000.0:
        raise MonocapError(
            f"--focal-35mm {lens.focal_35mm:g}: expected a 35 mm-equivalent focal length in mm, 2 to 2000 (a "
            "phone's main camera is about 24-28)"
        )


def fit_setup(values: Mapping[str, Any]) -> Any:
    """The `fit_setup.FitSetup` of a command's option values, by the parameter names of the ``*_option()``
    declarations below (``skeleton``, ``map_file``, ``camera``, ``fov``, ``fov_h``, ``fov_v``, ``focal``,
    ``focal_35mm``, ``height``, ``smooth``, ``contacts``, and where declared ``fit_proportions``, ``actor``,
    ``retarget``, ``slow_error``)."""
    from .fit_setup import FitSetup

    return FitSetup(
        skeleton=values["skeleton"],
        joint_map=values["map_file"],
        camera=values["camera"],
        fov_deg=values["fov"],
        focal_px=values["focal"],
        height_m=values["height"],
        smooth=values["smooth"],
        contacts=values["contacts"],
        fov_h_deg=values["fov_h"],
        fov_v_deg=values["fov_v"],
        focal_35mm=values["focal_35mm"],
        fit_proportions=values.get("fit_proportions", False),
        actor=values.get("actor"),
        retarget=values.get("retarget", True),
        slow_error=values.get("slow_error"),
    )


def model_path(model: str) -> Path | None:
    """The ``--model`` value as a path when it names an existing file (so outputs can be checked against it)."""
    path = Path(model).expanduser()
    return path if path.is_file() else None


# --- option declarations ----------------------------------------------------------------------------------------
def model_option() -> Any:
    return typer.Option(
        "auto",
        "--model",
        help="Pose model. 'auto' (the default): the built-in marker detector for a video that monocap synth "
        "rendered (recognised by the tag it writes into the file), otherwise the registry model rtmpose-m "
        "(downloaded once into the model cache, with a progress bar). Or: 'markers', a registry name "
        "(rtmpose-m, rtmpose-s) or an ONNX file.",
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


def people_option(what: str = "fit") -> Any:
    return typer.Option(
        None,
        "--people",
        help=f"Several people: 'all', N (the N seen longest) or identities ID,ID (one alone: ID,) as an earlier run "
        f"listed them; each is tracked through the clip and gets its own files ({what}) in the folder -o DIR. "
        "1: one person, as without --people.",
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


LensOptions = Callable[..., Any]


def with_lens_options(after: str) -> Callable[[LensOptions], LensOptions]:
    """Declare the lens options (``--camera``, ``--fov``, ``--fov-h``, ``--fov-v``, ``--focal``, ``--focal-35mm``,
    as the ``*_option()`` below) of a command after its parameter ``after``: the command's function takes them as
    ``**lens``; every command that fits has them from this one declaration (typer, and `monocap batch`, read the
    function's signature)."""

    def declare(command: LensOptions) -> LensOptions:
        signature = inspect.signature(command, eval_str=True)
        params = [p for p in signature.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        at = [p.name for p in params].index(after) + 1
        kind = inspect.Parameter.POSITIONAL_OR_KEYWORD
        lens = [
            inspect.Parameter(name, kind, default=make(), annotation=annotation)
            for name, annotation, make in (
                ("camera", Path | None, camera_option),
                ("fov", float | None, fov_option),
                ("fov_h", float | None, fov_h_option),
                ("fov_v", float | None, fov_v_option),
                ("focal", float | None, focal_option),
                ("focal_35mm", float | None, focal_35mm_option),
            )
        ]
        command.__signature__ = signature.replace(parameters=[*params[:at], *lens, *params[at:]])  # type: ignore[attr-defined]
        return command

    return declare


def camera_option() -> Any:
    return typer.Option(None, "--camera", help="Calibrated camera.json (the output is then in its world frame).")


def fov_option() -> Any:
    return typer.Option(
        None,
        "--fov",
        help="Field of view in degrees across the image's LONG side (the width of a landscape clip, the height "
        "of a portrait one), instead of --camera.",
    )


def fov_h_option() -> Any:
    return typer.Option(None, "--fov-h", help="Field of view in degrees across the image's width.")


def fov_v_option() -> Any:
    return typer.Option(None, "--fov-v", help="Field of view in degrees across the image's height.")


def focal_option() -> Any:
    return typer.Option(None, "--focal", help="Focal length in pixels (instead of --camera).")


def focal_35mm_option() -> Any:
    return typer.Option(
        None,
        "--focal-35mm",
        help="35 mm-equivalent focal length in mm, as phones report it: focal in pixels = this x the image's "
        "diagonal in pixels / 43.27 mm (the diagonal of a 36x24 mm frame).",
    )


def height_option() -> Any:
    return typer.Option(None, "--height", help="Scale the skeleton to this stature in metres.")


def fit_proportions_option() -> Any:
    return typer.Option(
        None,
        "--fit-proportions/--no-fit-proportions",
        help="Measure the subject's segment lengths from the keypoints (one symmetric set for the clip, scaled by "
        "--height when given) and write the BVH on the built-in hierarchy with them; with --skeleton, the motion is "
        "then retargeted onto it. Default: on without --skeleton or --actor (the built-in skeleton's lengths are "
        "nobody's), off with them; --no-fit-proportions keeps the built-in skeleton's lengths.",
        show_default=False,
    )


def actor_option() -> Any:
    return typer.Option(
        None,
        "--actor",
        help="Reuse an actor profile (OUT.actor.json of an earlier fit of the same person): its segment lengths, and "
        "its camera's focal length when the image size is the same.",
    )


def retarget_option() -> Any:
    return typer.Option(
        True,
        "--retarget/--no-retarget",
        help="With --skeleton and --fit-proportions or --actor: solve on the subject's proportions, then transfer the "
        "motion onto the rig (default); --no-retarget solves directly on the rig's lengths.",
    )


def smooth_option() -> Any:
    return typer.Option(
        1.0,
        "--smooth",
        help="Temporal smoothing, relative to the default 1: more (4-16) steadies slow motions (exercises, turning "
        "on the spot), less (0.25-0.5) follows quick limb swings (walking, running) more closely; 0 turns it off.",
    )


def slow_error_option() -> Any:
    return typer.Option(
        None,
        "--slow-error",
        metavar="FRACTION",
        help="The keypoints' slow error, as a fraction of the body's size in the image: what a detector gets wrong "
        "for many frames at once, which the learned prior then outweighs. Default: a learned detector's (0.02); 0 "
        "for keypoints without it (projected markers, synthetic projections with white noise).",
    )


def contacts_option() -> Any:
    return typer.Option(
        True,
        "--contacts/--no-contacts",
        help="Hold a foot still where its ankle stands still in the image (no foot skating, and a leg that drifted "
        "off a planted foot is brought back); --no-contacts for feet that slide on purpose (skating, dance spins).",
    )


def force_option(help: str = "Overwrite outputs that exist already (never an input).") -> Any:
    return typer.Option(False, "--force", help=help)
