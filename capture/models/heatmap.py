"""Heatmap top-down models (HRNet, SimpleBaseline, ViTPose): one output ``[N, K, H/s, W/s]`` (``s`` = 4 usually),
decoded with the MSRA argmax + quarter-pixel shift, times the stride. (ViTPose's UDP ``(W-1)/(w-1)`` mapping
differs from this by under one input pixel.)"""

from __future__ import annotations

import numpy as np

from .families import layout_for
from .postprocess import decode_heatmap
from .session import Session
from .topdown import TopDownModel


class HeatmapModel(TopDownModel):
    """A `PoseModel` over a heatmap ONNX file, with an optional YOLOX/RTMDet person detector."""

    family = "heatmap"

    def __init__(self, session: Session, *, detector: str | None = None, threads: int | None = None) -> None:
        super().__init__(session, detector=detector, threads=threads)
        shape = session.outputs[0].shape
        k = shape[1] if len(shape) == 4 else -1
        self.layout = layout_for(int(k) if isinstance(k, int) else -1, session.source)
        hm_w = shape[3] if isinstance(shape[3], int) and shape[3] > 0 else self.input_size[0] // 4
        self.stride = self.input_size[0] / hm_w

    def _decode(self, outputs: list[np.ndarray], index: int) -> tuple[np.ndarray, np.ndarray]:
        k = self.layout.num_keypoints
        xy, score = decode_heatmap(outputs[0][index][:k])
        return xy * self.stride, score
