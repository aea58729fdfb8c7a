"""`Problem`: what every stage of a fit works on, in one place."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from capture import Camera

from .config import FitConfig
from .model import BodyModel
from .objective_inputs import CameraArrays, Observed


@dataclass(frozen=True, eq=False)
class Problem:
    """The stages' shared inputs.

    Attributes:
        solves: the compiled solves of the model (`solver.solve.Solves`); its ``obj`` is the `Objective`.
        model: the `BodyModel`; config: the `FitConfig`.
        camera: the camera the stages solve in (its extrinsics: the fit's world, or the provisional one);
            cam: the same as arrays.
        obs: every frame's observations (`Observed`: weights 0 on unusable frames; the prior's directions).
        fps: frames per second; noise_px: the track's measured keypoint noise (px per axis); gain: the reprojection
            term's weight from it (`solver.observations`).
    """

    solves: Any
    model: BodyModel
    config: FitConfig
    camera: Camera
    cam: CameraArrays
    obs: Observed
    fps: float
    noise_px: float
    gain: float

    @property
    def dim(self) -> int:
        """Unknowns per frame."""
        return int(self.solves.obj.dim)

    @property
    def frames(self) -> int:
        return int(self.obs.xy.shape[0])
