"""Everything about the camera's view: keypoint layouts, `Track2D`, keypoint files, `Camera`, joint maps, video
reading, ONNX pose-model adapters, person tracking and 2D filtering.

Heavy dependencies (opencv, onnxruntime) are imported only by the modules that need them.
"""

from .camera import CAMERA_KEYS as CAMERA_KEYS
from .camera import Camera as Camera
from .camera import project_points as project_points
from .errors import CaptureError as CaptureError
from .joint_map import JointMap as JointMap
from .joint_map import JointMapEntry as JointMapEntry
from .joint_map import joint_map_by_rules as joint_map_by_rules
from .layouts import BLAZEPOSE33 as BLAZEPOSE33
from .layouts import COCO17 as COCO17
from .layouts import HALPE26 as HALPE26
from .layouts import LAYOUTS as LAYOUTS
from .layouts import Layout as Layout
from .layouts import get_layout as get_layout
from .track import Track2D as Track2D
