"""Fitting a known BVH skeleton to 2D keypoints with JAX and optimistix.

`fit(track, skeleton, camera=None, joint_map=None, config=FitConfig())` returns a `FitResult` with the motion on
exactly the given skeleton, the camera used or estimated, and per-frame diagnostics. JAX is imported only when a
fit runs; `configure` sets the process up for fitting (caches, CPU devices, BLAS threads), as the command line does.
Units: the skeleton's; angles in radians inside, degrees in the written BVH.
"""

from .config import FitConfig as FitConfig
from .diagnostics import FitDiagnostics as FitDiagnostics
from .errors import SolverError as SolverError
from .fit import FitResult as FitResult
from .fit import find_focal as find_focal
from .fit import fit as fit
from .model import BodyModel as BodyModel
from .model import build_model as build_model
from .proportions import SEGMENTS as SEGMENTS
from .proportions import SubjectLengths as SubjectLengths
from .proportions import segment_lengths as segment_lengths
from .proportions import with_lengths as with_lengths
from .runtime import configure as configure
from .subject import measure_subject as measure_subject
from .subject import subject_skeleton as subject_skeleton
from .subject import target_joint_map as target_joint_map
from .warmup import warm_up as warm_up
