"""Pure-numpy (plus OpenCV resize/warp) pre-processing of frames for pose models, and the inverse maps.

Conventions: frames are BGR uint8 ``[H, W, 3]``; points are ``[..., 2]`` float ``(x, y)`` pixels. A letterbox maps
a frame point ``p`` to model-input ``p * r + (left, top)``; a top-down crop maps ``p`` to
``(p - centre) * (input_w / scale_w) + input_size / 2`` (no rotation), as mmpose / rtmlib do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAD_VALUE = 114
"""Grey used to pad letterboxed inputs (Ultralytics, YOLOX, RTMDet)."""

RTMPOSE_MEAN = np.array([123.675, 116.28, 103.53], dtype=np.float32)
"""ImageNet mean (RGB order, 0-255) that RTMPose and most heatmap models normalise with."""
RTMPOSE_STD = np.array([58.395, 57.12, 57.375], dtype=np.float32)
"""ImageNet std (RGB order, 0-255)."""


@dataclass(frozen=True)
class Letterbox:
    """How a frame was letterboxed: input = frame * ``ratio`` + ``(left, top)``.

    Attributes:
        ratio: scale factor from frame pixels to input pixels.
        left, top: padding in input pixels before the resized frame.
        size: ``(width, height)`` of the resized frame inside the input.
    """

    ratio: float
    left: int
    top: int
    size: tuple[int, int]


def letterbox_params(
    height: int, width: int, input_h: int = 640, input_w: int = 640, *, centred: bool = True
) -> Letterbox:
    """Ultralytics letterbox of a ``height x width`` frame into ``input_h x input_w``.

    ``r = min(input_h / h, input_w / w)``; resized to ``round(w r) x round(h r)``; padding split around it with
    ``top = round(dh - 0.1)``, ``left = round(dw - 0.1)`` (``dh, dw`` = half the padding) when ``centred``, else all
    at the bottom-right (YOLOX / RTMDet, which also size the resize with ``int``, not ``round``).
    """
    r = min(input_h / height, input_w / width)
    if centred:
        new_w, new_h = round(width * r), round(height * r)
        dw, dh = (input_w - new_w) / 2, (input_h - new_h) / 2
        return Letterbox(r, round(dw - 0.1), round(dh - 0.1), (new_w, new_h))
    return Letterbox(r, 0, 0, (int(width * r), int(height * r)))


def letterbox(
    frame: np.ndarray, input_h: int = 640, input_w: int = 640, *, centred: bool = True, pad: int = PAD_VALUE
) -> tuple[np.ndarray, Letterbox]:
    """Resize ``frame`` ``[H, W, 3]`` into an ``[input_h, input_w, 3]`` canvas of ``pad``; returns it and the map."""
    import cv2

    h, w = frame.shape[:2]
    lb = letterbox_params(h, w, input_h, input_w, centred=centred)
    out = np.full((input_h, input_w, frame.shape[2]), pad, dtype=frame.dtype)
    resized = frame if (w, h) == lb.size else cv2.resize(frame, lb.size, interpolation=cv2.INTER_LINEAR)
    out[lb.top : lb.top + lb.size[1], lb.left : lb.left + lb.size[0]] = resized
    return out, lb


def unletterbox(points: np.ndarray, lb: Letterbox) -> np.ndarray:
    """Model-input points ``[..., 2]`` back to frame pixels: ``(p - (left, top)) / ratio``."""
    p = np.asarray(points, dtype=np.float64)
    return (p - np.array([lb.left, lb.top], dtype=np.float64)) / lb.ratio


def to_nchw(images: list[np.ndarray], *, rgb: bool, scale: float = 1.0, mean=None, std=None) -> np.ndarray:
    """Stack BGR uint8 images ``[H, W, 3]`` into float32 ``[N, 3, H, W]``: optional BGR->RGB, ``* scale``, then
    ``(x - mean) / std`` (``mean``/``std`` in the channel order of the result)."""
    x = np.stack(images).astype(np.float32)
    if rgb:
        x = x[..., ::-1]
    if scale != 1.0:
        x *= np.float32(scale)
    if mean is not None:
        x = (x - np.asarray(mean, dtype=np.float32)) / np.asarray(std, dtype=np.float32)
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


@dataclass(frozen=True)
class Crop:
    """A top-down crop: the frame region of size ``scale`` centred on ``centre`` fills the model input.

    Attributes:
        centre: ``[2]`` ``(x, y)`` frame pixels.
        scale: ``[2]`` ``(width, height)`` frame pixels, with the model input's aspect ratio.
        input_size: ``(width, height)`` of the model input.
    """

    centre: np.ndarray
    scale: np.ndarray
    input_size: tuple[int, int]


def crop_for_box(box: np.ndarray, input_size: tuple[int, int], padding: float = 1.25) -> Crop:
    """The crop for a person ``box`` ``[4]`` (``x1, y1, x2, y2``): centre of the box, size ``box * padding`` grown
    (never shrunk) to the aspect ratio of ``input_size`` ``(width, height)``."""
    x1, y1, x2, y2 = (float(v) for v in box)
    centre = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
    w, h = (x2 - x1) * padding, (y2 - y1) * padding
    aspect = input_size[0] / input_size[1]
    if w > h * aspect:
        h = w / aspect
    else:
        w = h * aspect
    return Crop(centre, np.array([w, h]), (int(input_size[0]), int(input_size[1])))


def crop_matrix(crop: Crop) -> np.ndarray:
    """The ``[2, 3]`` affine map from frame pixels to model-input pixels."""
    s = crop.input_size[0] / crop.scale[0]
    tx = crop.input_size[0] / 2 - s * crop.centre[0]
    ty = crop.input_size[1] / 2 - s * crop.centre[1]
    return np.array([[s, 0.0, tx], [0.0, s, ty]])


def crop_image(frame: np.ndarray, crop: Crop) -> np.ndarray:
    """The model input ``[input_h, input_w, 3]`` cut from ``frame`` by ``crop`` (bilinear, black outside)."""
    import cv2

    return cv2.warpAffine(frame, crop_matrix(crop), crop.input_size, flags=cv2.INTER_LINEAR)


def uncrop(points: np.ndarray, crop: Crop) -> np.ndarray:
    """Model-input points ``[..., 2]`` back to frame pixels: ``p / input_size * scale + centre - scale / 2``."""
    p = np.asarray(points, dtype=np.float64)
    size = np.array(crop.input_size, dtype=np.float64)
    return p / size * crop.scale + crop.centre - crop.scale / 2
