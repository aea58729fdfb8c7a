"""The built-in colour-marker detector: an ONNX graph, built here with `onnx.helper`, that turns a frame of a
synthetic render (`synthetic`, markers coloured by `capture.markers.marker_colors`) into one heatmap per keypoint.

Graph (opset 17, IR 8), input ``frames`` uint8 ``[N, H, W, 3]`` BGR exactly as OpenCV decodes them:
1. cast to float, NHWC -> NCHW, ``s x s`` average pool (``s`` = 2 at 480 lines, 3 at 720, 4 at 1080: `downscale_for`;
   markers stay about 2.5 heatmap pixels in radius, the work drops by ``s^2`` and the pool averages away some of
   the codec's chroma noise);
2. squared RGB distance ``D_k^2`` of every pixel to each marker colour ``k`` (a 1x1 convolution gives
   ``-2 p.c_k + |c_k|^2``, plus ``|p|^2``), scaled so that ``q_k = (1 + a) D_k^2 / T^2 - 1``;
3. response ``Relu(1 - ((1 + a) D_k^2 - a min_j D_j^2) / T^2)``: ``1 - D_k^2 / T^2`` for the nearest marker
   colour, pushed down by ``a`` times the gap for the others, so two similar marker colours do not both answer;
4. a 3x3 box filter, so a disc gives a blob peaking at its centre and single stray pixels are damped.
Output ``heatmaps`` float32 ``[N, K, H // s, W // s]``, about 1 at a clean marker, 0 where its colour is absent.
Cost: about 7 ms of one core per 640x480 frame (onnxruntime profile: the box filter, the distance convolution and
the element-wise ops over ``K`` channels dominate).

Decoding (`MarkerModel`): the argmax of each heatmap is the marker's score; the weighted centroid of the heatmap
around it gives sub-pixel positions; heatmap pixel ``j`` covers frame pixels ``[s j, s j + s)``, so
``x = s (j + 0.5)`` in the project's pixel convention (origin at the top-left corner of the image, the centre of pixel
``(row i, column j)`` at ``(j + 0.5, i + 0.5)``, as `synthetic` renders and `Camera` projects).
Markers scoring under `MIN_SCORE` are missing: ``xy = NaN``, score 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..layouts import COCO17, Layout, get_layout
from ..markers import marker_colors
from .base import Person
from .postprocess import keypoint_box, refine_centroid
from .session import Session

THRESHOLD = 70.0
"""RGB distance ``T`` (0-255 units) at which a pixel stops answering to a marker colour."""
SEPARATION = 2.0
"""``a`` above: how strongly a pixel nearer another marker colour is suppressed."""
DOWNSCALE = 2
"""Default downscale: the graph works at 1 / DOWNSCALE of the frame's resolution."""
LINES_PER_STEP = 240
"""`downscale_for` is ``round(height / LINES_PER_STEP)``: markers (drawn 5 px in radius at 480 lines, scaled with
the height, by `synthetic`) stay about 2.5 heatmap pixels in radius at any frame size."""
MIN_SCORE = 0.3
"""Heatmap peak under which a marker counts as absent (occluded)."""
CENTROID_RADIUS = 4
"""Half-size, in heatmap pixels, of the window of the weighted centroid."""
BATCH = 1
"""Frames per inference call: one is fastest (measured: batches of 8 run ~15% slower, their [N, K, h, w] float
intermediates no longer fit in cache); the graph itself accepts any batch."""


def downscale_for(height: int) -> int:
    """The graph's downscale factor for frames ``height`` lines high (2 at 480, 3 at 720, 4 at 1080)."""
    return max(1, round(height / LINES_PER_STEP))


def build_marker_graph(
    layout: Layout = COCO17, *, downscale: int = DOWNSCALE, threshold: float = THRESHOLD, separation: float = SEPARATION
):
    """The marker detector for ``layout``'s marker colours, as an `onnx.ModelProto` (see the module docstring)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rgb = marker_colors(layout).astype(np.float32)
    bgr = rgb[:, ::-1]
    k = layout.num_keypoints

    def const(name: str, value) -> onnx.TensorProto:
        return numpy_helper.from_array(np.asarray(value, dtype=np.float32), name)

    g = (1.0 + separation) / threshold**2
    inits = [
        const("conv_w", (-2.0 * g * bgr).reshape(k, 3, 1, 1)),
        const("conv_b", g * (bgr**2).sum(axis=1) - 1.0),
        const("gain", g),
        const("share", separation / (1.0 + separation)),
        const("one", 1.0),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis1"),
    ]
    nodes = [
        helper.make_node("Cast", ["frames"], ["f"], to=TensorProto.FLOAT),
        helper.make_node("Transpose", ["f"], ["x"], perm=[0, 3, 1, 2]),
        helper.make_node("AveragePool", ["x"], ["xs"], kernel_shape=[downscale] * 2, strides=[downscale] * 2),
        helper.make_node("Conv", ["xs", "conv_w", "conv_b"], ["cross"]),
        helper.make_node("Mul", ["xs", "xs"], ["sq"]),
        helper.make_node("ReduceSum", ["sq", "axis1"], ["p2"], keepdims=1),
        helper.make_node("Mul", ["p2", "gain"], ["p2g"]),
        helper.make_node("Add", ["cross", "p2g"], ["q"]),  # (1 + a) D_k^2 / T^2 - 1
        helper.make_node("ReduceMin", ["q"], ["qmin"], axes=[1], keepdims=1),
        helper.make_node("Add", ["qmin", "one"], ["qmin1"]),  # (1 + a) min D^2 / T^2
        helper.make_node("Mul", ["qmin1", "share"], ["m"]),  # a min D^2 / T^2
        helper.make_node("Sub", ["m", "q"], ["e"]),
        helper.make_node("Relu", ["e"], ["resp"]),
        helper.make_node("AveragePool", ["resp"], ["heatmaps"], kernel_shape=[3, 3], strides=[1, 1], pads=[1] * 4),
    ]
    graph = helper.make_graph(
        nodes,
        "monocap_markers",
        [helper.make_tensor_value_info("frames", TensorProto.UINT8, ["N", "H", "W", 3])],
        [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, ["N", k, "h", "w"])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="monocap")
    model.ir_version = 8
    helper.set_model_props(model, {"monocap_family": "markers", "layout": layout.name, "downscale": str(downscale)})
    onnx.checker.check_model(model)
    return model


def decode_markers(heatmaps: np.ndarray, downscale: int = DOWNSCALE) -> tuple[np.ndarray, np.ndarray]:
    """One frame's marker heatmaps ``[K, h, w]`` -> keypoints ``[K, 2]`` in frame pixels (NaN when absent) and
    scores ``[K]`` (0 when absent)."""
    hm = np.asarray(heatmaps, dtype=np.float64)
    k, _, w = hm.shape
    flat = hm.reshape(k, -1)
    idx = flat.argmax(axis=1)
    score = np.clip(flat[np.arange(k), idx], 0.0, 1.0)
    peaks = np.stack([idx % w, idx // w], axis=1)
    xy = (refine_centroid(hm, peaks, CENTROID_RADIUS) + 0.5) * downscale
    absent = score < MIN_SCORE
    xy[absent] = np.nan
    score[absent] = 0.0
    return xy, score


class MarkerModel:
    """The colour-marker `PoseModel` (hint boxes are ignored). Built in memory for ``layout``, one graph per
    downscale factor (`downscale_for` the frame height, built on first use); or over ``session``, a saved copy of
    the graph, whose downscale is fixed.

    ``max_people`` 1 (the default): one person per frame, each keypoint at its colour's strongest response
    (`decode_markers`). More: every marker of every colour, grouped into at most that many people by
    `capture.models.marker_people` (for renders of several bodies, all wearing the same colours).
    """

    def __init__(
        self,
        layout: Layout = COCO17,
        *,
        threads: int | None = None,
        session: Session | None = None,
        max_people: int = 1,
    ) -> None:
        self._sessions: dict[int, Session] = {}
        self._fixed: int | None = None
        if session is not None:
            layout = get_layout(session.metadata.get("layout", layout.name))
            self._fixed = int(session.metadata.get("downscale", DOWNSCALE))
            self._sessions[self._fixed] = session
        self.layout = layout
        self.threads = threads
        self.batch_size = BATCH
        self.max_people = max(1, int(max_people))
        self.name = f"markers ({layout.name})"

    def session(self, height: int) -> tuple[Session, int]:
        """The session for frames ``height`` lines high, and its downscale factor."""
        ds = self._fixed or downscale_for(height)
        if ds not in self._sessions:
            model = build_marker_graph(self.layout, downscale=ds)
            source = f"<built-in markers {self.layout.name} /{ds}>"
            self._sessions[ds] = Session(model.SerializeToString(), threads=self.threads, source=source)
        return self._sessions[ds], ds

    def __call__(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None] | None = None
    ) -> list[list[Person]]:
        if not len(frames):
            return []
        x = np.ascontiguousarray(np.stack(frames))
        session, ds = self.session(x.shape[1])
        (heatmaps,) = session.run_batched("frames", x, self.batch_size)
        results = []
        for hm, frame in zip(heatmaps, x, strict=True):
            if self.max_people > 1:
                from .marker_people import PEAK_SCORE, group_markers, marker_peaks

                peaks = marker_peaks(hm, ds, self.max_people, PEAK_SCORE, frame)
                results.append(group_markers(peaks, self.layout)[: self.max_people])
                continue
            xy, score = decode_markers(hm, ds)
            found = score > 0
            if not found.any():
                results.append([])
                continue
            results.append([Person(keypoint_box(xy), float(score[found].mean()), xy, score)])
        return results
