"""Everything about the camera's view: keypoint layouts, `Track2D`, keypoint files, `Camera`, joint maps, video
reading, ONNX pose-model adapters, person tracking and 2D filtering.

Heavy dependencies (opencv, onnxruntime) are imported only by the modules that need them.
"""

from .camera import CAMERA_KEYS as CAMERA_KEYS
from .camera import Camera as Camera
from .camera import project_points as project_points
from .detect import DetectReport as DetectReport
from .detect import detect_video as detect_video
from .errors import CaptureError as CaptureError
from .filtering import butterworth as butterworth
from .filtering import fill_gaps as fill_gaps
from .filtering import one_euro as one_euro
from .joint_map import JointMap as JointMap
from .joint_map import JointMapEntry as JointMapEntry
from .joint_map import joint_map_by_rules as joint_map_by_rules
from .keypoint_files import csv_form as csv_form
from .keypoint_files import read_keypoints as read_keypoints
from .keypoint_files import write_keypoints as write_keypoints
from .keypoint_meta import sidecar_path as sidecar_path
from .keypoint_meta import write_sidecar as write_sidecar
from .layout_conversion import convert_layout as convert_layout
from .layouts import BLAZEPOSE33 as BLAZEPOSE33
from .layouts import BODY25 as BODY25
from .layouts import COCO17 as COCO17
from .layouts import COCO18 as COCO18
from .layouts import HALPE26 as HALPE26
from .layouts import LAYOUTS as LAYOUTS
from .layouts import Layout as Layout
from .layouts import get_layout as get_layout
from .models import Person as Person
from .models import PoseModel as PoseModel
from .models import load_model as load_model
from .track import Track2D as Track2D
from .tracking import PersonChoice as PersonChoice
from .tracking import SubjectTracker as SubjectTracker
from .tracking import parse_person as parse_person
from .video import VideoReader as VideoReader
from .video import open_video as open_video
