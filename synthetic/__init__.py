"""Synthetic captures: known motions (built-in or BVH files) seen by a placed camera, with noise, video and truth.

`builtin_motion` makes a procedural motion on the default skeleton; `make_capture` places a camera
(`place_camera`), projects the keypoints (`project_motion`) and adds detector-like noise (`add_noise`);
`write_capture` writes the capture folder (keypoints, video, truth BVH, camera, ground truth, description).
"""

from .body import RenderBody as RenderBody
from .body import render_body as render_body
from .capture_files import CAPTURE_FILES as CAPTURE_FILES
from .capture_files import capture_description as capture_description
from .capture_files import write_capture as write_capture
from .dataset import SyntheticCapture as SyntheticCapture
from .dataset import default_joint_map as default_joint_map
from .dataset import make_capture as make_capture
from .errors import SyntheticError as SyntheticError
from .metrics import acceleration_error as acceleration_error
from .metrics import clip_aligned_mpjpe as clip_aligned_mpjpe
from .metrics import contact_slide as contact_slide
from .metrics import foot_sliding as foot_sliding
from .metrics import jitter as jitter
from .metrics import joint_errors as joint_errors
from .metrics import mean_acceleration as mean_acceleration
from .metrics import mpjpe as mpjpe
from .metrics import mpjpe_per_frame as mpjpe_per_frame
from .metrics import mpjpe_per_joint as mpjpe_per_joint
from .metrics import pa_mpjpe as pa_mpjpe
from .metrics import procrustes_align as procrustes_align
from .metrics import reprojection_rmse as reprojection_rmse
from .metrics import similarity_align as similarity_align
from .motion_comparison import MotionComparison as MotionComparison
from .motion_comparison import compare_motions as compare_motions
from .motion_comparison import rules_joint_map as rules_joint_map
from .motions import BUILTIN_MOTIONS as BUILTIN_MOTIONS
from .motions import DESCRIPTIONS as DESCRIPTIONS
from .motions import builtin_motion as builtin_motion
from .noise import NoiseConfig as NoiseConfig
from .noise import NoiseTruth as NoiseTruth
from .noise import add_noise as add_noise
from .noise import torso_occlusion as torso_occlusion
from .placement import CameraPlacement as CameraPlacement
from .placement import Framing as Framing
from .placement import SyntheticWarning as SyntheticWarning
from .placement import framing as framing
from .placement import place_camera as place_camera
from .projection import SubjectFrame as SubjectFrame
from .projection import keypoint_positions as keypoint_positions
from .projection import project_motion as project_motion
from .projection import subject_frame as subject_frame
from .proportions import SEGMENTS as SEGMENTS
from .proportions import Proportions as Proportions
from .proportions import lengths_of_points as lengths_of_points
from .proportions import proportioned as proportioned
from .proportions import random_proportions as random_proportions
from .proportions import segment_chains as segment_chains
from .proportions import segment_lengths as segment_lengths
from .render_tag import RenderTag as RenderTag
from .render_tag import read_render_tag as read_render_tag
