"""The renderer: video with the stated fps, size and frame count; every visible marker's colour at its projected
keypoint (within 2 px); hidden markers not drawn; the body width slider widens the body."""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

import synthetic  # noqa: E402
from synthetic.render import BACKGROUND_BGR, Renderer  # noqa: E402

W, H, FPS = 640, 480, 24.0


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("video")
    motion = synthetic.builtin_motion("walk", duration=0.5, fps=FPS)
    capture = synthetic.make_capture(
        motion,
        placement=synthetic.CameraPlacement(azimuth_deg=50.0, width=W, height=H),
    )
    synthetic.write_capture(capture, out, video=True)
    return out, capture


def _near(img: np.ndarray, xy: np.ndarray, colour_bgr: np.ndarray, tol: float, radius: int = 2) -> bool:
    x, y = xy
    xs = np.arange(int(np.floor(x - radius)), int(np.ceil(x + radius)) + 1)
    ys = np.arange(int(np.floor(y - radius)), int(np.ceil(y + radius)) + 1)
    xs, ys = xs[(xs >= 0) & (xs < img.shape[1])], ys[(ys >= 0) & (ys < img.shape[0])]
    patch = img[np.ix_(ys, xs)].astype(np.float64)
    return bool(np.min(np.linalg.norm(patch - colour_bgr, axis=-1)) <= tol)


def test_video_has_the_stated_fps_size_and_frames(folder):
    out, capture = folder
    video = cv2.VideoCapture(str(out / "video.mp4"))
    assert video.isOpened()
    assert int(video.get(cv2.CAP_PROP_FRAME_WIDTH)) == W and int(video.get(cv2.CAP_PROP_FRAME_HEIGHT)) == H
    assert abs(video.get(cv2.CAP_PROP_FPS) - FPS) < 1e-3
    count = 0
    while True:
        ok, _ = video.read()
        if not ok:
            break
        count += 1
    video.release()
    assert count == capture.motion.num_frames == 12


def _separated(xy: np.ndarray, visible: np.ndarray, k: int, gap: float) -> bool:
    others = [j for j in np.nonzero(visible)[0] if j != k]
    return all(np.linalg.norm(xy[j] - xy[k]) > gap for j in others)


def test_each_visible_marker_colour_is_at_its_keypoint(folder):
    out, capture = folder
    info = json.loads((out / "capture.json").read_text())
    npz = np.load(out / "truth_joints.npz")
    visible = npz["marker_visible"]
    xy = npz["keypoints_clean"]
    colours = {k: np.array(v[::-1], dtype=np.float64) for k, v in info["marker_colors"].items()}  # RGB -> BGR
    renderer = Renderer(capture.motion, capture.camera, capture.joint_map)
    assert np.array_equal(renderer.marker_visible, visible)
    video = cv2.VideoCapture(str(out / "video.mp4"))
    found = checked = 0
    hidden_checked = 0
    names = capture.layout.keypoints
    for f in range(capture.motion.num_frames):
        ok, decoded = video.read()
        assert ok
        exact = renderer.render(f)
        for k, name in enumerate(names):
            if not np.all(np.isfinite(xy[f, k])):
                continue
            if visible[f, k] and _separated(xy[f], visible[f], k, 2.5 * renderer.marker_radius):
                checked += 1
                assert _near(exact, xy[f, k], colours[name], tol=0.0), (f, name)  # the drawn frame: exact colour
                found += _near(decoded, xy[f, k], colours[name], tol=80.0)  # after mp4v compression
            elif not visible[f, k] and _separated(xy[f], visible[f], k, 2.5 * renderer.marker_radius):
                hidden_checked += 1
                assert not _near(exact, xy[f, k], colours[name], tol=30.0, radius=3), (f, name)
    video.release()
    assert checked > 100 and found >= 0.95 * checked, (found, checked)
    assert hidden_checked > 5  # at 50 degrees some far-side markers are hidden behind the body


def test_background_body_and_width(folder):
    _, capture = folder
    thin = Renderer(capture.motion, capture.camera, capture.joint_map, body_width=0.6).render(5)
    wide = Renderer(capture.motion, capture.camera, capture.joint_map, body_width=1.6).render(5)
    background = np.all(thin == np.array(BACKGROUND_BGR, dtype=np.uint8), axis=-1)
    assert background.mean() > 0.5  # mostly background
    body_thin = np.sum(np.any(np.abs(thin.astype(int) - BACKGROUND_BGR) > 40, axis=-1))
    body_wide = np.sum(np.any(np.abs(wide.astype(int) - BACKGROUND_BGR) > 40, axis=-1))
    assert body_wide > 1.5 * body_thin
    with pytest.raises(synthetic.SyntheticError, match="body width"):
        Renderer(capture.motion, capture.camera, capture.joint_map, body_width=0.0)


def test_an_interrupted_write_leaves_nothing(folder, tmp_path):
    _, capture = folder
    calls = []

    def progress(n: int) -> None:
        calls.append(n)
        if len(calls) == 3:
            raise KeyboardInterrupt

    new = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt):
        synthetic.write_capture(capture, new, video=True, progress=progress)
    assert not new.exists()
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine")
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        synthetic.write_capture(capture, existing, video=True, progress=progress)
    assert [p.name for p in existing.iterdir()] == ["notes.txt"]
