"""`FitSetup`: what a fit needs besides the keypoints (target skeleton, joint map, camera or lens, stature, smoothing,
contacts, the subject's body), and the checks of those options made before any work: `FitSetup.check`, `camera_for`
(a ``--camera`` file for an image size), `check_map_file`. `fit_config` turns a setup into the solver's `FitConfig`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from capture import Camera, CaptureError
from capture.joint_map import read_map_toml

from .body import check_body_options
from .errors import MonocapError
from .options import Lens, check_camera_choice
from .outputs import Named

MAX_SMOOTH = 100.0  # --smooth: beyond this the fit is a static pose whatever the keypoints
MAX_SLOW_ERROR = 0.2  # --slow-error: a fifth of the body, beyond any detector that finds the person at all


@dataclass(frozen=True)
class FitSetup:
    """What a fit needs besides the keypoints.

    Attributes:
        skeleton: target BVH file (None: `bvh.default_skeleton`); the output uses its hierarchy unchanged.
        joint_map: ``MAP.toml`` (keypoint -> joint, optional offset); None: by name rules.
        camera: calibrated ``camera.json`` (output in its world frame); exclusive with the lens fields below.
        fov_deg: field of view in degrees across the image's long side (``--fov``); focal_px: focal length in
            pixels (``--focal``); fov_h_deg / fov_v_deg: across the width / height (``--fov-h`` / ``--fov-v``);
            focal_35mm: 35 mm-equivalent focal length in mm (``--focal-35mm``). See `options.Lens`: each becomes a
            focal length in pixels here, for the track's image size. None of them and no camera: the focal length
            is estimated from the track.
        height_m: stature in metres to scale the skeleton to (None: its own).
        smooth: the temporal smoothing's weight relative to the default (`solver.FitConfig.smoothing`; 0: none).
        contacts: hold a foot still where its ankle stands still in the image (`solver.contacts`); False for motion
            whose feet slide on purpose (skating, a dance's spins and slides).
        slow_error: the keypoints' slow error (`solver.FitConfig.slow_error`; None: the default, a learned
            detector's): 0 for keypoints without one (``--model markers``, the demo's synthetic projections).
    """

    skeleton: Path | None = None
    joint_map: Path | None = None
    camera: Path | None = None
    fov_deg: float | None = None
    focal_px: float | None = None
    height_m: float | None = None
    smooth: float = 1.0
    contacts: bool = True
    fov_h_deg: float | None = None
    fov_v_deg: float | None = None
    focal_35mm: float | None = None
    # `monocap.body`: measure the subject's proportions (``--fit-proportions``); None: when no skeleton is given
    fit_proportions: bool | None = None
    actor: Path | None = None  # an actor profile to reuse (``--actor``, `monocap.actor`)
    retarget: bool = True  # with a skeleton and the subject's proportions: retarget onto it (``--no-retarget``)
    slow_error: float | None = None

    @property
    def lens(self) -> Lens:
        """The lens options as one `options.Lens` (which turns them into a focal length in pixels)."""
        return Lens(self.fov_deg, self.fov_h_deg, self.fov_v_deg, self.focal_px, self.focal_35mm)

    def check(self) -> None:
        """MonocapError on contradictory or invalid options (before any work is done)."""
        check_camera_choice(self.camera, self.lens)
        check_body_options(self)
        if self.height_m is not None and not 0.3 <= self.height_m <= 3.0:
            raise MonocapError(f"--height {self.height_m:g}: expected a stature in metres, between 0.3 and 3")
        if not 0.0 <= self.smooth <= MAX_SMOOTH:
            raise MonocapError(
                f"--smooth {self.smooth:g}: expected a weight between 0 (no smoothing) and {MAX_SMOOTH:g}; 1 is the "
                "default, more for slow motions, less for fast ones"
            )
        if self.slow_error is not None and not 0.0 <= self.slow_error <= MAX_SLOW_ERROR:
            raise MonocapError(
                f"--slow-error {self.slow_error:g}: expected a fraction of the body's size in the image between 0 "
                f"(keypoints without a detector's slow error) and {MAX_SLOW_ERROR:g}; the default suits a learned "
                "detector"
            )

    def inputs(self) -> list[Named]:
        """The input files, labelled as the user named them."""
        return [("--skeleton", self.skeleton), ("--map", self.joint_map), ("--camera", self.camera),
                ("--actor", self.actor)]  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items()}


def fit_config(setup: FitSetup) -> Any:
    """The `solver.FitConfig` a fit of ``setup`` runs with."""
    import solver

    extra = {} if setup.contacts else {"contact_speed": 0.0}
    if setup.slow_error is not None:
        extra["slow_error"] = setup.slow_error
    return solver.FitConfig(height=setup.height_m, smoothing=setup.smooth, **extra)


def camera_for(path: Path | None, width: int, height: int, what: str = "the keypoints") -> Camera | None:
    """The camera of ``path`` (None: none given) for images of ``width`` x ``height``: as it is, or rescaled from
    another size of the same aspect ratio; MonocapError (CaptureError for the file itself) otherwise."""
    if path is None:
        return None
    cam = Camera.load(path)
    if (cam.width, cam.height) == (width, height):
        return cam
    if abs(cam.width / cam.height - width / height) > 0.01:
        raise MonocapError(
            f"{path}: the camera is {cam.width}x{cam.height} but {what} are {width}x{height} (another aspect "
            "ratio); give the camera of this video, or --fov / --focal"
        )
    return cam.with_image_size(width, height)


def check_map_file(path: Path) -> None:
    """MonocapError when the joint map file is missing or not TOML (its keypoint names are checked against the
    model's layout once the model is loaded)."""
    try:
        read_map_toml(path)
    except CaptureError as err:
        raise MonocapError(str(err)) from None
