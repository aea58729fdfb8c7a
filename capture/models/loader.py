"""`load_model`: from ``--model`` / ``--model-type`` / ``--detector`` to a ready `PoseModel`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import CaptureError
from ..layouts import COCO17, get_layout
from .base import PoseModel
from .detector import DETECTOR_KINDS
from .families import FAMILIES, check_family, recognise
from .registry import REGISTRY, fetch
from .session import Session

TOP_DOWN = ("rtmpose", "heatmap")


def _resolve(spec: str, progress: Callable[[int, int | None], None] | None) -> str:
    """A local file for a path or a registry name."""
    if spec in REGISTRY:
        return str(fetch(spec, progress=progress))
    path = Path(spec).expanduser()
    if not path.exists():
        if path.suffix == "" and "/" not in spec and "\\" not in spec:
            raise CaptureError(
                f"model {spec!r} is neither a file nor a known name; names: markers, {', '.join(REGISTRY)}"
            )
        raise CaptureError(f"model file not found: {path}")
    return str(path)


def load_model(
    spec: str,
    *,
    model_type: str | None = None,
    detector: str | None = None,
    threads: int | None = None,
    download_progress: Callable[[int, int | None], None] | None = None,
    max_people: int = 1,
) -> PoseModel:
    """Load a pose model.

    Args:
        spec: a path to an ``.onnx`` file, ``"markers"`` (the built-in colour-marker model, COCO-17 colours) or
            ``"markers:LAYOUT"``, or a registry name (`registry.REGISTRY`, downloaded on first use).
        model_type: force the family (one of `families.FAMILIES`) instead of recognising it.
        detector: person detector (YOLOX / RTMDet ``.onnx`` path or registry name) for top-down families; a
            registry pose model brings its own paired detector when this is None.
        threads: onnxruntime intra-op threads (default: the number of cores).
        download_progress: ``(bytes_so_far, total_or_None)`` callback while a registry model downloads.
        max_people: for the built-in marker model, the most people it finds per frame (1: one, as it always did;
            see `MarkerModel`). Other families find everyone they can when given no hint box, whatever this says.
    """
    from .heatmap import HeatmapModel
    from .markers import MarkerModel
    from .movenet import MoveNetModel
    from .rtmpose import RTMPoseModel
    from .yolo_pose import YoloPoseModel

    family = check_family(model_type) if model_type else None
    name, _, layout_name = spec.partition(":")
    if name == "markers" and not Path(spec).exists():
        if detector:
            raise CaptureError("--detector applies to top-down models (rtmpose, heatmap), not to markers")
        layout = get_layout(layout_name) if layout_name else COCO17
        return MarkerModel(layout, threads=threads, max_people=max_people)
    entry = REGISTRY.get(spec)
    if entry is not None:
        if entry.model_type not in FAMILIES:
            raise CaptureError(
                f"{spec} is a {entry.model_type} person detector, not a pose model; pass it as --detector"
            )
        family = family or entry.model_type
        detector = detector or entry.detector
    session = Session(_resolve(spec, download_progress), threads=threads)
    family = family or recognise(session)
    if detector and family not in TOP_DOWN:
        raise CaptureError(f"--detector applies to top-down models ({', '.join(TOP_DOWN)}), not to {family}")
    det = None
    if detector:
        kind, sep, rest = detector.partition(":")
        if sep and kind.lower() in DETECTOR_KINDS:
            det = f"{kind.lower()}:{_resolve(rest, download_progress)}"
        else:
            det = _resolve(detector, download_progress)
    try:
        if family == "yolo-pose":
            return YoloPoseModel(session)
        if family == "rtmpose":
            return RTMPoseModel(session, detector=det, threads=threads)
        if family == "heatmap":
            return HeatmapModel(session, detector=det, threads=threads)
        if family == "movenet":
            return MoveNetModel(session)
        return MarkerModel(session=session, max_people=max_people)
    except (IndexError, KeyError, TypeError, ValueError) as e:
        raise CaptureError(
            f"{session.source} does not look like a {family} model ({session.describe()}): {e}"
        ) from None
