"""Recognising a pose model's family from its inputs, outputs and metadata, and its keypoint layout.

Families (`FAMILIES`): ``yolo-pose`` (Ultralytics v8/11 pose, raw ``[1, 5 + 3K, anchors]`` or NMS-inside
``[1, max_det, 6 + 3K]``), ``rtmpose`` (SimCC outputs ``simcc_x [1, K, 2W]`` / ``simcc_y [1, K, 2H]``), ``heatmap``
(HRNet / ViTPose: one ``[1, K, H/s, W/s]`` output), ``movenet`` (single-pose, NHWC ``[1, S, S, 3]`` input,
``[1, 1, 17, 3]`` output) and ``markers`` (the built-in colour-marker graph, recognised by its metadata).
"""

from __future__ import annotations

import ast

from ..errors import CaptureError
from ..layouts import BLAZEPOSE33, COCO17, HALPE26, Layout
from .session import Session

FAMILIES = ("yolo-pose", "rtmpose", "heatmap", "movenet", "markers")

_LAYOUT_BY_COUNT = {17: COCO17, 26: HALPE26, 33: BLAZEPOSE33, 133: COCO17}


def layout_for(num_keypoints: int, where: str) -> Layout:
    """The layout of a model with ``num_keypoints`` outputs (17 COCO, 26 Halpe, 33 BlazePose; 133 COCO-WholeBody is
    read as its first 17, which are COCO-17)."""
    if num_keypoints not in _LAYOUT_BY_COUNT:
        raise CaptureError(
            f"{where}: {num_keypoints} keypoints per person matches no known layout (valid: 17 COCO, 26 Halpe, "
            "33 BlazePose, 133 COCO-WholeBody)"
        )
    return _LAYOUT_BY_COUNT[num_keypoints]


def literal_metadata(session: Session, key: str):
    """The metadata value ``key`` parsed as a Python literal (Ultralytics stores ``"[17, 3]"``), or None."""
    raw = session.metadata.get(key)
    if raw is None:
        return None
    try:
        return ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        return raw


def _dims(shape: tuple) -> list[int | None]:
    return [d if isinstance(d, int) and d > 0 else None for d in shape]


def _is_yolo_pose(s: Session) -> bool:
    if literal_metadata(s, "task") == "pose" or "kpt_shape" in s.metadata:
        return True
    if len(s.outputs) != 1 or len(s.inputs) != 1:
        return False
    ins, out = _dims(s.inputs[0].shape), _dims(s.outputs[0].shape)
    if len(ins) != 4 or ins[1] != 3 or len(out) != 3:
        return False
    c, n = out[1], out[2]
    raw = c is not None and n is not None and c > 5 and (c - 5) % 3 == 0 and n > c  # [1, 5 + 3K, anchors]
    nms = n is not None and n > 6 and (n - 6) % 3 == 0 and (n - 6) // 3 in _LAYOUT_BY_COUNT  # [1, max_det, 6 + 3K]
    return raw or nms


def _is_rtmpose(s: Session) -> bool:
    names = {o.name for o in s.outputs}
    if {"simcc_x", "simcc_y"} <= names:
        return True
    if len(s.outputs) != 2 or len(s.inputs) != 1:
        return False
    ins = _dims(s.inputs[0].shape)
    ox, oy = (_dims(o.shape) for o in s.outputs)
    return (
        len(ins) == 4
        and len(ox) == 3
        and len(oy) == 3
        and None not in (ins[2], ins[3], ox[2], oy[2])
        and ox[2] == 2 * ins[3]
        and oy[2] == 2 * ins[2]
    )


def _is_heatmap(s: Session) -> bool:
    if len(s.outputs) != 1 or len(s.inputs) != 1:
        return False
    ins, out = _dims(s.inputs[0].shape), _dims(s.outputs[0].shape)
    if len(ins) != 4 or len(out) != 4 or ins[1] != 3 or None in (ins[2], ins[3], out[2], out[3]):
        return False
    return ins[2] % out[2] == 0 and ins[3] % out[3] == 0 and ins[2] // out[2] == ins[3] // out[3] >= 2


def _is_movenet(s: Session) -> bool:
    if len(s.inputs) != 1 or len(s.outputs) != 1:
        return False
    ins, out = _dims(s.inputs[0].shape), _dims(s.outputs[0].shape)
    return len(ins) == 4 and ins[3] == 3 and ins[1] == ins[2] and len(out) == 4 and out[2:] == [17, 3]


def recognise(session: Session) -> str:
    """The family (one of `FAMILIES`) of the model in ``session``; CaptureError, describing the model, if none."""
    if session.metadata.get("monocap_family") == "markers":
        return "markers"
    for family, test in (
        ("rtmpose", _is_rtmpose),
        ("movenet", _is_movenet),
        ("yolo-pose", _is_yolo_pose),
        ("heatmap", _is_heatmap),
    ):
        if test(session):
            return family
    raise CaptureError(
        f"{session.source}: not a pose model of a known family ({session.describe()}); known families: "
        f"{', '.join(FAMILIES)} (see --model-type to force one)"
    )


def check_family(model_type: str) -> str:
    """``model_type`` normalised; CaptureError listing the families if it is not one."""
    key = model_type.strip().lower().replace("_", "-")
    key = {"yolo": "yolo-pose", "yolov8-pose": "yolo-pose", "yolo11-pose": "yolo-pose", "rtm": "rtmpose"}.get(key, key)
    if key not in FAMILIES:
        raise CaptureError(f"unknown model type {model_type!r}; valid: {', '.join(FAMILIES)}")
    return key
