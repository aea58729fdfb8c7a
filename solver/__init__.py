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
from .fit import fit as fit
from .model import BodyModel as BodyModel
from .model import build_model as build_model
from .runtime import configure as configure
from .warmup import warm_up as warm_up
