"""ONNX pose models: the `PoseModel` interface, family adapters (YOLO-pose, RTMPose, heatmap, MoveNet), the
built-in colour-marker model, the registry of named public models, and `load_model`.

onnxruntime, onnx and OpenCV are imported only when a model is loaded or run.
"""

from .base import Person as Person
from .base import PoseModel as PoseModel
from .families import FAMILIES as FAMILIES
from .loader import load_model as load_model
from .markers import build_marker_graph as build_marker_graph
from .registry import REGISTRY as REGISTRY
from .registry import cache_dir as cache_dir
