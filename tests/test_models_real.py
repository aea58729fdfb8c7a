"""The real YOLO11n-pose model (../shared/models) on a few frames of the shared clip."""

from __future__ import annotations

import pytest
from conftest import SHARED_MODEL, SHARED_VIDEO, require

from capture import COCO17, load_model

FRAMES = 3  # the model runs about 6 frames/s on 2 cores


@pytest.fixture(scope="module")
def clip_frames():
    import cv2

    cap = cv2.VideoCapture(str(require(SHARED_VIDEO)))
    frames = []
    while len(frames) < FRAMES:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == FRAMES
    return frames


def test_yolo11n_pose_finds_the_person(clip_frames):
    model = load_model(str(require(SHARED_MODEL)), threads=2)
    assert model.layout is COCO17 and model.name == "yolo11n-pose.onnx (yolo-pose)"
    h, w = clip_frames[0].shape[:2]
    for people in model(clip_frames):
        assert people, "nobody found"
        best = max(people, key=lambda p: p.score)
        assert best.score > 0.5
        assert best.xy.shape == (17, 2) and best.kp_score.shape == (17,)
        inside = (best.xy[:, 0] >= 0) & (best.xy[:, 0] < w) & (best.xy[:, 1] >= 0) & (best.xy[:, 1] < h)
        assert inside.all()
        # the keypoints lie in (or within a margin of) the person's box, which is a real region of the frame
        x1, y1, x2, y2 = best.box
        assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h and (y2 - y1) > 0.2 * h
        margin = 0.1 * (x2 - x1)
        assert (best.xy[:, 0] > x1 - margin).all() and (best.xy[:, 0] < x2 + margin).all()
        # anatomy: shoulders above hips above ankles (image y grows downwards)
        y = best.xy[:, 1]
        assert y[[5, 6]].mean() < y[[11, 12]].mean() < y[[15, 16]].mean()
