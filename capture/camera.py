"""`Camera`: a pinhole camera with optional OpenCV distortion and world extrinsics.

Conventions: OpenCV camera axes (x right, y down, z forward), ``x_cam = R_cam_world @ x_world + t_cam_world``;
pixels with origin top-left; focal lengths and principal point in pixels; distortion is OpenCV's
``(k1, k2, p1, p2, k3)``. World units are whatever the points are in (metres for fitted motions).
Stored as ``camera.json`` with exactly the keys ``width height fx fy cx cy distortion R_cam_world t_cam_world``.

`project_points` uses only arithmetic on its arguments, so it runs on numpy arrays and, unchanged, on jax arrays
inside the solver.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import CaptureError

CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "distortion", "R_cam_world", "t_cam_world")


def project_points(points_cam: Any, fx: Any, fy: Any, cx: Any, cy: Any, distortion: Any = None) -> Any:
    """Camera-frame points ``[..., 3]`` to pixels ``[..., 2]`` (OpenCV model). numpy or jax.

    Points behind the camera are not treated specially (their projection is mirrored); callers check depth.
    """
    x = points_cam[..., 0] / points_cam[..., 2]
    y = points_cam[..., 1] / points_cam[..., 2]
    if distortion is not None:
        k1, k2, p1, p2, k3 = (distortion[i] for i in range(5))
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x, y = xd, yd
    u = fx * x + cx
    v = fy * y + cy
    return _stack_last(u, v)


def _stack_last(u: Any, v: Any) -> Any:
    if type(u).__module__.startswith(("jax", "jaxlib")):
        import jax.numpy as jnp

        return jnp.stack([u, v], axis=-1)
    return np.stack([u, v], axis=-1)


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels; cx, cy: principal point in pixels.
        distortion: ``[5]`` OpenCV ``(k1, k2, p1, p2, k3)`` or None for an ideal pinhole.
        R_cam_world: ``[3, 3]`` rotation world -> camera; t_cam_world: ``[3]`` translation (world units).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: np.ndarray | None = None
    R_cam_world: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_cam_world: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R = np.array(self.R_cam_world, dtype=np.float64).reshape(3, 3)
        t = np.array(self.t_cam_world, dtype=np.float64).reshape(3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise CaptureError("R_cam_world is not a rotation matrix (orthonormal, determinant +1)")
        for name in ("fx", "fy"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise CaptureError(f"camera {name} must be a positive number of pixels, got {v!r}")
        for name in ("cx", "cy"):
            if not np.isfinite(float(getattr(self, name))):
                raise CaptureError(f"camera {name} must be a finite number of pixels, got {getattr(self, name)!r}")
        if not np.all(np.isfinite(t)):
            raise CaptureError(f"t_cam_world must be 3 finite numbers, got {t.tolist()}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise CaptureError(f"camera image size must be positive, got {self.width}x{self.height}")
        dist = None
        if self.distortion is not None:
            dist = np.array(self.distortion, dtype=np.float64).reshape(-1)
            if dist.size != 5:
                raise CaptureError(f"distortion needs 5 numbers (k1 k2 p1 p2 k3), got {dist.size}")
            dist.flags.writeable = False
            if not np.any(dist):
                dist = None
        for a in (R, t):
            a.flags.writeable = False
        object.__setattr__(self, "R_cam_world", R)
        object.__setattr__(self, "t_cam_world", t)
        object.__setattr__(self, "distortion", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # --- construction helpers ----------------------------------------------------------------------------------
    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float, *, axis: str = "horizontal") -> Camera:
        """A centred pinhole whose field of view along ``axis`` (``horizontal``, ``vertical`` or ``diagonal``)
        is ``fov_deg`` degrees."""
        if not 1.0 <= fov_deg < 179.0:
            raise CaptureError(f"field of view must be between 1 and 179 degrees, got {fov_deg}")
        span = {"horizontal": width, "vertical": height, "diagonal": math.hypot(width, height)}.get(axis)
        if span is None:
            raise CaptureError(f"unknown fov axis {axis!r}; valid: horizontal, vertical, diagonal")
        f = 0.5 * span / math.tan(math.radians(fov_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    @classmethod
    def from_focal_mm(cls, width: int, height: int, focal_mm: float, sensor_width_mm: float) -> Camera:
        """A centred pinhole from a lens focal length and the sensor width, both in millimetres."""
        if focal_mm <= 0 or sensor_width_mm <= 0:
            raise CaptureError("focal length and sensor width must be positive millimetres")
        f = focal_mm / sensor_width_mm * width
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    def look_at(self, eye: Any, target: Any, up: Any = (0.0, 1.0, 0.0)) -> Camera:
        """The same intrinsics, placed at ``eye`` looking at ``target`` with ``up`` (world) pointing up in the
        image."""
        eye_v, target_v, up_v = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
        forward = target_v - eye_v
        if np.linalg.norm(forward) < 1e-12:
            raise CaptureError("look_at: eye and target are the same point")
        z = forward / np.linalg.norm(forward)
        x = np.cross(z, up_v)
        if np.linalg.norm(x) < 1e-9:
            raise CaptureError("look_at: the up vector is parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])
        return replace(self, R_cam_world=R, t_cam_world=-R @ eye_v)

    # --- use ---------------------------------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix ``[3, 3]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Camera centre in world coordinates ``[3]``."""
        return -self.R_cam_world.T @ self.t_cam_world

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points ``[..., 3]`` to the camera frame ``[..., 3]``."""
        return np.asarray(points_world) @ self.R_cam_world.T + self.t_cam_world

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """World points ``[..., 3]`` to pixels ``[..., 2]`` (distortion applied when set)."""
        return project_points(self.to_camera(points_world), self.fx, self.fy, self.cx, self.cy, self.distortion)

    def with_image_size(self, width: int, height: int) -> Camera:
        """Intrinsics rescaled to another image size (same field of view)."""
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=self.cx * sx,
            cy=self.cy * sy,
        )

    # --- files -------------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion": None if self.distortion is None else [float(v) for v in self.distortion],
            "R_cam_world": [[float(v) for v in row] for row in self.R_cam_world],
            "t_cam_world": [float(v) for v in self.t_cam_world],
        }

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "camera") -> Camera:
        if not isinstance(data, dict):
            raise CaptureError(f"{source}: expected a JSON object with keys {', '.join(CAMERA_KEYS)}")
        unknown = sorted(set(data) - set(CAMERA_KEYS))
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in data]
        if unknown or missing:
            raise CaptureError(
                f"{source}: "
                + (f"missing keys {', '.join(missing)}; " if missing else "")
                + (f"unknown keys {', '.join(unknown)}; " if unknown else "")
                + f"valid keys: {', '.join(CAMERA_KEYS)}"
            )
        try:
            return cls(
                width=int(data["width"]),
                height=int(data["height"]),
                fx=float(data["fx"]),
                fy=float(data["fy"]),
                cx=float(data["cx"]),
                cy=float(data["cy"]),
                distortion=data.get("distortion"),
                R_cam_world=np.asarray(data.get("R_cam_world", np.eye(3)), dtype=np.float64),
                t_cam_world=np.asarray(data.get("t_cam_world", np.zeros(3)), dtype=np.float64),
            )
        except CaptureError as err:
            raise CaptureError(f"{source}: {err}") from None
        except (TypeError, ValueError) as err:
            raise CaptureError(f"{source}: bad value ({err}); see the camera.json format in docs/formats.md") from None

    def save(self, path: str | os.PathLike[str]) -> None:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=2)
            f.write("\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Camera:
        p = os.fspath(path)
        try:
            with open(p, encoding="utf-8") as f:
                data = json.load(f)
        except FileNotFoundError:
            raise CaptureError(f"{p}: no such camera file") from None
        except json.JSONDecodeError as err:
            raise CaptureError(f"{p}:{err.lineno}:{err.colno}: not valid JSON ({err.msg})") from None
        except (OSError, UnicodeDecodeError) as err:
            raise CaptureError(f"{p}: cannot read the camera file ({err})") from None
        return cls.from_dict(data, source=p)
