"""`Camera`: construction helpers against analytic focal lengths, look_at geometry, projection against OpenCV,
camera.json round trip and errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from capture import CAMERA_KEYS, Camera, CaptureError, project_points


# --- intrinsics helpers -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("axis", "fov", "expected_f"),
    [
        ("horizontal", 90.0, 320.0),  # half width / tan(45 deg)
        ("vertical", 90.0, 240.0),
        ("diagonal", 90.0, 400.0),  # 640x480 has an 800 px diagonal
        ("horizontal", 60.0, 320.0 * math.sqrt(3.0)),  # 320 / tan(30 deg)
    ],
)
def test_from_fov_focal_length(axis: str, fov: float, expected_f: float) -> None:
    cam = Camera.from_fov(640, 480, fov, axis=axis)
    assert cam.fx == pytest.approx(expected_f, rel=1e-12) and cam.fy == cam.fx
    assert (cam.cx, cam.cy, cam.width, cam.height) == (320.0, 240.0, 640, 480)


def test_from_fov_edge_ray_hits_the_image_edge() -> None:
    cam = Camera.from_fov(1920, 1080, 70.0)
    half = math.radians(35.0)
    uv = cam.project(np.array([[math.tan(half), 0.0, 1.0], [-math.tan(half), 0.0, 1.0]]))
    np.testing.assert_allclose(uv, [[1920.0, 540.0], [0.0, 540.0]], atol=1e-9)


def test_from_focal_mm() -> None:
    cam = Camera.from_focal_mm(6000, 4000, 50.0, 36.0)  # a 50 mm lens on a full-frame sensor
    assert cam.fx == pytest.approx(50.0 / 36.0 * 6000.0) and cam.fy == cam.fx
    # equivalent horizontal field of view: 2 atan(18 / 50)
    assert Camera.from_fov(6000, 4000, math.degrees(2 * math.atan(18.0 / 50.0))).fx == pytest.approx(cam.fx)
    with pytest.raises(CaptureError, match="positive millimetres"):
        Camera.from_focal_mm(640, 480, 0.0, 36.0)


def test_bad_intrinsics() -> None:
    with pytest.raises(CaptureError, match="between 1 and 179"):
        Camera.from_fov(640, 480, 180.0)
    with pytest.raises(CaptureError, match="unknown fov axis 'sideways'; valid: horizontal, vertical, diagonal"):
        Camera.from_fov(640, 480, 60.0, axis="sideways")
    with pytest.raises(CaptureError, match="fx must be a positive number"):
        Camera(640, 480, -1.0, 1.0, 0.0, 0.0)
    with pytest.raises(CaptureError, match="cx must be a finite number"):
        Camera(640, 480, 1.0, 1.0, float("nan"), 0.0)
    with pytest.raises(CaptureError, match="image size must be positive"):
        Camera(0, 480, 1.0, 1.0, 0.0, 0.0)
    with pytest.raises(CaptureError, match="distortion needs 5 numbers"):
        Camera(640, 480, 1.0, 1.0, 0.0, 0.0, distortion=[0.1, 0.0])
    with pytest.raises(CaptureError, match="not a rotation matrix"):
        Camera(640, 480, 1.0, 1.0, 0.0, 0.0, R_cam_world=np.diag([1.0, 1.0, -1.0]))


def test_with_image_size_keeps_the_field_of_view() -> None:
    cam = Camera.from_fov(640, 480, 60.0).with_image_size(1280, 960)
    assert cam.fx == pytest.approx(Camera.from_fov(1280, 960, 60.0).fx) and (cam.cx, cam.cy) == (640.0, 480.0)


# --- look_at ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("azimuth_deg", [0.0, 37.0, 90.0, 200.0, -75.0])
def test_look_at_geometry(azimuth_deg: float) -> None:
    """Camera on a circle around a target at height 1 (Y up), looking at it from slightly above."""
    a = math.radians(azimuth_deg)
    target = np.array([0.3, 1.0, -0.2])
    eye = target + np.array([4.0 * math.sin(a), 0.5, 4.0 * math.cos(a)])
    cam = Camera.from_fov(640, 480, 60.0).look_at(eye, target)
    R = cam.R_cam_world
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(cam.position, eye, atol=1e-12)
    # the target projects to the principal point, in front of the camera
    np.testing.assert_allclose(cam.project(target), (cam.cx, cam.cy), atol=1e-9)
    assert cam.to_camera(target)[2] == pytest.approx(np.linalg.norm(target - eye))
    # world up points up in the image (smaller v), and stays on the centre column
    u_up, v_up = cam.project(target + [0.0, 0.5, 0.0])
    assert v_up < cam.cy - 10 and u_up == pytest.approx(cam.cx, abs=1e-9)
    # the camera's right: for a camera at azimuth a (seen from above, Y up) it is +X turned by a about Y
    right = np.array([math.cos(a), 0.0, -math.sin(a)])
    u_right, v_right = cam.project(target + 0.5 * right)
    assert u_right > cam.cx + 10
    assert v_right == pytest.approx(cam.cy, abs=1e-9)


def test_look_at_from_the_front_sees_the_figure_left_on_the_image_right() -> None:
    # A figure facing +Z (the default skeleton): a camera in front of it at +Z sees the figure's left (+X) on the
    # right side of the image.
    cam = Camera.from_fov(640, 480, 60.0).look_at([0.0, 1.0, 5.0], [0.0, 1.0, 0.0])
    assert cam.project(np.array([0.3, 1.0, 0.0]))[0] > 320.0


def test_look_at_errors() -> None:
    cam = Camera.from_fov(640, 480, 60.0)
    with pytest.raises(CaptureError, match="same point"):
        cam.look_at([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    with pytest.raises(CaptureError, match="parallel"):
        cam.look_at([0.0, 5.0, 0.0], [0.0, 0.0, 0.0])


# --- projection -------------------------------------------------------------------------------------------------
def random_points(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([-1.0, 0.0, -1.0], [1.0, 2.0, 1.0], (n, 3))


def placed_camera(distortion=None) -> Camera:
    base = Camera(1280, 720, 900.0, 910.0, 650.5, 355.25, distortion=distortion)
    return base.look_at([2.0, 1.6, 4.0], [0.0, 1.0, 0.0])


def test_pinhole_projection_formula() -> None:
    cam = placed_camera()
    pts = random_points()
    cam_pts = pts @ cam.R_cam_world.T + cam.t_cam_world
    expected = np.stack([900.0 * cam_pts[:, 0] / cam_pts[:, 2] + 650.5, 910.0 * cam_pts[:, 1] / cam_pts[:, 2] + 355.25])
    np.testing.assert_allclose(cam.project(pts), expected.T, atol=1e-9)
    np.testing.assert_allclose(cam.project(pts.reshape(10, 20, 3)), expected.T.reshape(10, 20, 2), atol=1e-9)


def test_projection_with_distortion_equals_cv2_project_points() -> None:
    cv2 = pytest.importorskip("cv2")
    dist = np.array([-0.21, 0.05, 0.0012, -0.0017, 0.013])
    cam = placed_camera(dist)
    pts = random_points()
    rvec, _ = cv2.Rodrigues(cam.R_cam_world)
    ref, _ = cv2.projectPoints(pts, rvec, cam.t_cam_world, cam.K, dist)
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-8)
    # and it differs from the pinhole, so the test would catch distortion being ignored
    assert np.abs(cam.project(pts) - placed_camera().project(pts)).max() > 1.0
    # project_points on camera-frame points is the same function
    np.testing.assert_allclose(
        project_points(cam.to_camera(pts), cam.fx, cam.fy, cam.cx, cam.cy, dist), ref.reshape(-1, 2), atol=1e-8
    )


# --- camera.json ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("distortion", [None, [-0.2, 0.05, 0.001, -0.002, 0.01]])
def test_camera_json_round_trip_and_key_set(tmp_path: Path, distortion) -> None:
    cam = placed_camera(distortion)
    path = tmp_path / "camera.json"
    cam.save(path)
    data = json.loads(path.read_text())
    assert list(data) == list(CAMERA_KEYS)
    assert set(CAMERA_KEYS) == {"width", "height", "fx", "fy", "cx", "cy", "distortion", "R_cam_world", "t_cam_world"}
    assert data["distortion"] == distortion
    back = Camera.load(path)
    for key in ("width", "height", "fx", "fy", "cx", "cy"):
        assert getattr(back, key) == getattr(cam, key)
    np.testing.assert_array_equal(back.R_cam_world, cam.R_cam_world)
    np.testing.assert_array_equal(back.t_cam_world, cam.t_cam_world)
    if distortion is None:
        assert back.distortion is None
    else:
        np.testing.assert_array_equal(back.distortion, distortion)
    np.testing.assert_array_equal(back.project(random_points(5)), cam.project(random_points(5)))


GOOD = {"width": 640, "height": 480, "fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{", r"camera.json:1:2: not valid JSON"),
        ("[1, 2, 3]", r"expected a JSON object with keys width, height"),
        (json.dumps({"width": 640}), r"missing keys height, fx, fy, cx, cy; valid keys: width"),
        (json.dumps(GOOD | {"focal": 3}), r"unknown keys focal; valid keys: width"),
        (json.dumps(GOOD | {"fx": -5}), r"fx must be a positive number"),
        (json.dumps(GOOD | {"width": "wide"}), r"bad value"),
        (json.dumps(GOOD | {"R_cam_world": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}), r"not a rotation matrix"),
        (json.dumps(GOOD | {"R_cam_world": [[1, 0], [0, 1]]}), r"bad value"),
        (json.dumps(GOOD | {"distortion": [0.1, 0.2]}), r"distortion needs 5 numbers"),
        (json.dumps(GOOD | {"distortion": ["a", 0, 0, 0, 0]}), r"bad value"),
        (json.dumps(GOOD | {"t_cam_world": [0, 0]}), r"bad value"),
        (json.dumps(GOOD | {"cy": None}), r"bad value"),
    ],
)
def test_bad_camera_json_is_one_line(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "camera.json"
    path.write_text(content)
    with pytest.raises(CaptureError, match=message) as err:
        Camera.load(path)
    assert "\n" not in str(err.value) and str(err.value).startswith(str(path))


def test_camera_json_missing_unreadable(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="no such camera file"):
        Camera.load(tmp_path / "nope.json")
    with pytest.raises(CaptureError, match="cannot read the camera file"):
        Camera.load(tmp_path)  # a folder
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x81")
    with pytest.raises(CaptureError, match="cannot read the camera file"):
        Camera.load(tmp_path / "bin.json")
