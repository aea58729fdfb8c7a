"""RTMPose (SimCC) top-down models: outputs ``simcc_x [N, K, 2W]`` and ``simcc_y [N, K, 2H]``, decoded with
argmax / 2 and the mean of the two maxima as the keypoint score (rtmlib)."""

from __future__ import annotations

import numpy as np

from .families import layout_for
from .postprocess import decode_simcc
from .session import Session
from .topdown import TopDownModel


class RTMPoseModel(TopDownModel):
    """A `PoseModel` over an RTMPose ONNX file, with an optional YOLOX/RTMDet person detector."""

    family = "rtmpose"

    def __init__(self, session: Session, *, detector: str | None = None, threads: int | None = None) -> None:
        super().__init__(session, detector=detector, threads=threads)
        names = [o.name for o in session.outputs]
        self._ix = names.index("simcc_x") if "simcc_x" in names else 0
        self._iy = names.index("simcc_y") if "simcc_y" in names else 1
        k = session.outputs[self._ix].shape[1]
        self.layout = layout_for(int(k) if isinstance(k, int) else -1, session.source)
        self.split_ratio = 2.0
        wx = session.outputs[self._ix].shape[2]
        if isinstance(wx, int) and wx > 0:
            self.split_ratio = wx / self.input_size[0]

    def _decode(self, outputs: list[np.ndarray], index: int) -> tuple[np.ndarray, np.ndarray]:
        k = self.layout.num_keypoints
        xy, score = decode_simcc(outputs[self._ix][index][:k], outputs[self._iy][index][:k], self.split_ratio)
        return xy, score
