"""Which pose model ``--model`` means for a video, and getting a registry model onto the disk with progress bars.

``auto`` (the default of `monocap video` and `monocap detect`): the built-in colour-marker detector for a video that
`monocap synth` rendered, recognised by the tag it writes into the file (`synthetic.read_render_tag`, confirmed
against the video as opened: frame count and size), with that render's layout; for every other video the registry
model `DEFAULT_MODEL` (RTMPose-m with its YOLOX-m person detector, Apache-2.0), downloaded once into the model
cache (`capture.models.cache_dir`) with a progress bar. Any other value is passed on as given (``markers``, a
registry name, an ONNX file).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .errors import MonocapError
from .progress import download_bar

AUTO = "auto"
DEFAULT_MODEL = "rtmpose-m"


@dataclass(frozen=True)
class ModelChoice:
    """What ``--model`` resolved to.

    Attributes:
        spec: what `capture.models.load_model` is given (``markers``, ``markers:halpe26``, a registry name, a file).
        why: for the user, how it was chosen (``"a monocap synth render"``, ``"not a monocap synth render"``) or
            ``""`` when the user named the model.
    """

    spec: str
    why: str = ""

    @property
    def markers(self) -> bool:
        """Whether the model is the built-in marker finder (keypoints projected exactly, no detector's slow error)."""
        return self.spec.strip().partition(":")[0] == "markers"

    def setup_for(self, setup: Any) -> Any:
        """``setup`` (a `fit_setup.FitSetup`) for this model's keypoints: the markers' have no slow error
        (`solver.FitConfig.slow_error` 0) unless the setup says otherwise."""
        if self.markers and setup.slow_error is None:
            return replace(setup, slow_error=0.0)
        return setup


def check_model_files(model: str, detector: str | None) -> None:
    """MonocapError, before any video is opened, when ``--model`` or ``--detector`` names neither a built-in or
    registry model nor a file that exists."""
    from capture.models import REGISTRY
    from capture.models.detector import DETECTOR_KINDS

    name = model.strip()
    known = name.lower() == AUTO or name.partition(":")[0] == "markers" or name in REGISTRY
    if not known and not Path(name).expanduser().exists():
        raise MonocapError(
            f"--model {model}: no such file, and not a model name; valid: auto, markers, {', '.join(REGISTRY)}, or "
            "an .onnx file"
        )
    if detector is None:
        return
    kind, sep, rest = detector.partition(":")
    path = rest if sep and kind.lower() in DETECTOR_KINDS else detector
    if path not in REGISTRY and not Path(path).expanduser().exists():
        raise MonocapError(
            f"--detector {detector}: no such file, and not a detector name; valid: "
            f"{', '.join(n for n, e in REGISTRY.items() if e.model_type == 'yolox')}, or a YOLOX / RTMDet .onnx file"
        )


def choose_model(model: str, video: str | Path, reader: Any) -> ModelChoice:
    """The model for ``video`` (opened as ``reader``, a `capture.VideoReader`) under ``--model model``."""
    if model.strip().lower() != AUTO:
        return ModelChoice(model)
    from synthetic import read_render_tag

    tag = read_render_tag(video)
    if tag is not None and tag.matches(reader.source_frame_count, reader.width, reader.height):
        spec = "markers" if tag.layout == "coco17" else f"markers:{tag.layout}"
        return ModelChoice(spec, "a monocap synth render")
    return ModelChoice(DEFAULT_MODEL, "not a monocap synth render")


def load_pose_model(
    choice: ModelChoice, *, model_type: str | None, detector: str | None, threads: int | None, max_people: int = 1
) -> Any:
    """`capture.models.load_model` of ``choice``; a registry model (and its paired person detector) is downloaded
    first when it is not in the cache yet, each with a progress bar on stderr. ``max_people``: as `load_model`'s
    (the built-in marker model finds one person unless told more)."""
    from capture.models import REGISTRY, load_model

    spec = choice.spec
    entry = REGISTRY.get(spec)
    if entry is not None and entry.model_type != "yolox":
        spec = str(_fetch(spec))
        model_type = model_type or entry.model_type
        detector = detector or entry.detector
    if detector is not None and detector in REGISTRY:
        detector = str(_fetch(detector))
    return load_model(spec, model_type=model_type, detector=detector, threads=threads, max_people=max_people)


def _fetch(name: str) -> Path:
    """The local file of registry model ``name``, downloaded with a progress bar when it is not cached."""
    from capture.models import REGISTRY, cache_dir
    from capture.models.registry import fetch

    entry = REGISTRY[name]
    note = f"{entry.description}; from {entry.url} into {cache_dir()} (once)"
    with download_bar(f"download {name}", note) as advance:
        return fetch(name, progress=advance)
