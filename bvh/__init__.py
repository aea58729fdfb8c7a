"""The BVH format and skeleton maths.

Read and write BVH files (`load`, `loads`, `dump`, `dumps`), the `Skeleton` and `Motion` types, rotations in all
six Euler orders (`bvh.rotations`), forward kinematics (`forward_kinematics`, numpy or jax), unit and up-axis
guesses, and the built-in default skeleton. Conventions are stated at the top of each module; in short: channel
order is rotation order (intrinsic, R = R1 R2 R3), angles in files are degrees, position channels replace OFFSET.
"""

from . import rotations as rotations
from .default import default_motion as default_motion
from .default import default_skeleton_path as default_skeleton_path
from .errors import BVHError as BVHError
from .kinematics import forward_kinematics as forward_kinematics
from .kinematics import transform_points as transform_points
from .motion import Motion as Motion
from .motion import local_rotations_from_values as local_rotations_from_values
from .motion import local_translations_from_values as local_translations_from_values
from .motion import reference_rotations as reference_rotations
from .motion import rest_pose_spreads as rest_pose_spreads
from .parser import BVHWarning as BVHWarning
from .parser import load as load
from .parser import loads as loads
from .skeleton import CHANNEL_NAMES as CHANNEL_NAMES
from .skeleton import EndSite as EndSite
from .skeleton import Skeleton as Skeleton
from .units import UnitGuess as UnitGuess
from .units import guess_units as guess_units
from .writer import dump as dump
from .writer import dumps as dumps


def default_skeleton() -> Skeleton:
    """The built-in default skeleton (1.75 m, metres, Y up, ZXY; see `bvh.default`)."""
    return default_motion().skeleton
