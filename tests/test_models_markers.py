"""The built-in colour-marker model on frames drawn with OpenCV and passed through an mp4v encode/decode."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from helpers import read_frames

from capture import COCO17, HALPE26, load_model
from capture.markers import marker_colors
from capture.models import build_marker_graph

W, H, FRAMES = 640, 480, 12
RADIUS = 5


def spread_points(rng, n, min_gap=24.0, margin=20.0, size=(W, H)):
    pts = []
    while len(pts) < n:
        p = rng.uniform([margin, margin], [size[0] - margin, size[1] - margin])
        if all(np.hypot(*(p - q)) >= min_gap for q in pts):
            pts.append(p)
    return np.array(pts)


def draw_frame(rng, layout, points, hidden=(), size=(W, H), radius=RADIUS):
    """A grey scene with grey/blue capsules (the body), then one disc per visible keypoint in its colour."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), (118, 122, 126), np.uint8)  # BGR, neutral grey
    for _ in range(7):
        a = tuple(int(v) for v in rng.uniform([40, 40], [w - 40, h - 40]))
        b = tuple(int(v) for v in rng.uniform([40, 40], [w - 40, h - 40]))
        g = int(rng.integers(70, 190))
        cv2.line(img, a, b, (g + 35, g + 12, g), int(rng.integers(12, 34)), cv2.LINE_AA)  # low-saturation blue-grey
    colours = marker_colors(layout)
    for k, (x, y) in enumerate(points):
        if k in hidden:
            continue
        r, g, b = (int(v) for v in colours[k])
        # OpenCV's coordinates are pixel indices; ours put the centre of pixel j at j + 0.5
        cv2.circle(img, (round((x - 0.5) * 16), round((y - 0.5) * 16)), radius * 16, (b, g, r), -1, cv2.LINE_AA, 4)
    return img


@pytest.fixture(scope="module")
def mp4_frames(tmp_path_factory):
    """Frames through mp4v (MPEG-4 part 2, 4:2:0 chroma) and back; truth points and hidden markers per frame."""
    import cv2

    rng = np.random.default_rng(11)
    truth, hidden, frames = [], [], []
    for f in range(FRAMES):
        pts = spread_points(rng, COCO17.num_keypoints)
        hide = {int(f % COCO17.num_keypoints)} if f % 3 == 0 else set()
        truth.append(pts)
        hidden.append(hide)
        frames.append(draw_frame(rng, COCO17, pts, hide))
    frames.append(np.full((H, W, 3), (118, 122, 126), np.uint8))  # nobody
    path = tmp_path_factory.mktemp("markers") / "clip.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (W, H))
    assert writer.isOpened()
    for fr in frames:
        writer.write(fr)
    writer.release()
    decoded = read_frames(path)
    assert len(decoded) == len(frames)
    assert np.abs(decoded[1].astype(int) - frames[1]).max() > 20  # the codec really changed the pixels
    return decoded, truth, hidden


@pytest.fixture(scope="module")
def markers():
    return load_model("markers", threads=2)


def test_markers_found_within_2px_after_compression(markers, mp4_frames):
    decoded, truth, hidden = mp4_frames
    assert markers.layout is COCO17 and markers.name == "markers (coco17)"
    out = markers(decoded)
    assert len(out) == len(decoded)
    errors = []
    for people, pts, hide in zip(out[:FRAMES], truth, hidden, strict=True):
        assert len(people) == 1
        p = people[0]
        seen = np.array([k not in hide for k in range(COCO17.num_keypoints)])
        errors.append(np.hypot(*(p.xy[seen] - pts[seen]).T))
        assert (p.kp_score[seen] > 0.3).all()
        assert np.isnan(p.xy[~seen]).all() and (p.kp_score[~seen] == 0).all()  # occluded marker: missing
        assert np.allclose(p.box, [*pts[seen].min(0), *pts[seen].max(0)], atol=2.0)
        assert 0 < p.score <= 1
    err = np.concatenate(errors)
    assert err.max() < 2.0, f"worst marker error {err.max():.2f} px"
    assert np.mean(err) < 0.75
    assert out[FRAMES] == []  # an empty scene: nobody


def test_markers_graph_saved_and_loaded_from_a_file(tmp_path, mp4_frames):
    model = build_marker_graph(COCO17)
    assert model.opset_import[0].version == 17 and model.ir_version == 8
    path = tmp_path / "markers.onnx"
    onnx.save(model, str(path))
    loaded = load_model(str(path), threads=1)
    decoded, truth, _ = mp4_frames
    (people,) = loaded([decoded[1]])
    assert np.nanmax(np.hypot(*(people[0].xy - truth[1]).T)) < 2.0


def test_markers_other_layout():
    import numpy.testing as npt

    rng = np.random.default_rng(3)
    pts = spread_points(rng, HALPE26.num_keypoints)
    model = load_model("markers:halpe26", threads=1)
    assert model.layout is HALPE26
    (people,) = model([draw_frame(rng, HALPE26, pts)])
    npt.assert_array_less(np.hypot(*(people[0].xy - pts).T), 1.0)


def test_markers_at_720p_use_a_coarser_graph(markers):
    rng = np.random.default_rng(4)
    size = (1280, 720)
    pts = spread_points(rng, COCO17.num_keypoints, min_gap=36, size=size)
    img = draw_frame(rng, COCO17, pts, size=size, radius=8)  # 5 px at 480 lines, scaled as the renderer does
    (people,) = markers([img])
    assert markers.session(720)[1] == 3
    assert np.hypot(*(people[0].xy - pts).T).max() < 1.0
