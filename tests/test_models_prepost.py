"""Pre- and post-processing of pose models as pure functions, against answers worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from capture.models.postprocess import (
    box_iou,
    decode_heatmap,
    decode_movenet,
    decode_simcc,
    decode_yolo_nms,
    decode_yolo_raw,
    keypoint_box,
    nms,
    refine_centroid,
)
from capture.models.preprocess import (
    crop_for_box,
    crop_image,
    crop_matrix,
    letterbox,
    letterbox_params,
    to_nchw,
    uncrop,
    unletterbox,
)


def test_letterbox_params_portrait_video():
    # 1088x1920 portrait: r = 640/1920 = 1/3; resized 363x640 (round(362.67)); dw = 138.5 -> left = round(138.4)
    lb = letterbox_params(1920, 1088)
    assert lb.ratio == pytest.approx(1 / 3)
    assert lb.size == (363, 640)
    assert (lb.left, lb.top) == (138, 0)


def test_letterbox_params_rounding_rule():
    # 300 x 501: r = 640/501; new_h = round(383.23) = 383, dh = 128.5 -> top = round(128.4) = 128 (bottom gets 129)
    lb = letterbox_params(300, 501)
    assert lb.size == (640, 383)
    assert (lb.left, lb.top) == (0, 128)
    # YOLOX / RTMDet style: top-left, int sizes
    tl = letterbox_params(300, 501, centred=False)
    assert (tl.left, tl.top, tl.size) == (0, 0, (640, int(300 * 640 / 501)))


def test_letterbox_image_and_inverse():
    frame = np.zeros((200, 400, 3), np.uint8)
    frame[100, 300] = 255  # one white pixel at x=300, y=100
    img, lb = letterbox(frame, 640, 640)
    assert img.shape == (640, 640, 3)
    assert lb.ratio == 1.6 and lb.top == 160 and lb.left == 0
    assert (img[:160] == 114).all() and (img[160 + 320 :] == 114).all()
    y, x = np.unravel_index(img[..., 0].astype(float).argmax(), img.shape[:2])
    back = unletterbox(np.array([x, y], float), lb)
    assert np.abs(back - [300, 100]).max() <= 1.0  # resampling moves a single pixel by under one source pixel
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 400, (10, 2))
    assert np.allclose(unletterbox(p * lb.ratio + [lb.left, lb.top], lb), p)


def test_to_nchw_orders_and_normalises():
    img = np.zeros((2, 3, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 10, 20, 30  # B, G, R
    x = to_nchw([img], rgb=True, scale=0.5)
    assert x.shape == (1, 3, 2, 3) and x.dtype == np.float32
    assert x[0, :, 0, 0].tolist() == [15, 10, 5]
    y = to_nchw([img], rgb=False, mean=(10, 20, 30), std=(1, 2, 5))
    assert np.allclose(y, 0)


def test_crop_for_box_grows_to_aspect():
    # box 100 wide, 100 tall; x1.25 -> 125 x 125; input 192x256 (aspect 0.75): width stays, height grows
    crop = crop_for_box(np.array([50, 100, 150, 200]), (192, 256))
    assert np.allclose(crop.centre, [100, 150])
    assert np.allclose(crop.scale, [125, 125 / 0.75])
    # a wide box: the height grows instead of the width shrinking
    wide = crop_for_box(np.array([0, 0, 400, 100]), (192, 256))
    assert np.allclose(wide.scale, [500, 500 / 0.75])


def test_crop_matrix_and_uncrop_are_inverse():
    crop = crop_for_box(np.array([30, 40, 130, 300]), (192, 256))
    m = crop_matrix(crop)
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 300, (20, 2))
    q = p @ m[:, :2].T + m[:, 2]
    assert np.allclose(uncrop(q, crop), p)
    # the box centre maps to the input centre
    assert np.allclose(m[:, :2] @ crop.centre + m[:, 2], [96, 128])


def test_crop_image_puts_pixels_where_the_matrix_says():
    frame = np.zeros((300, 200, 3), np.uint8)
    frame[120:123, 80:83] = 255  # a 3x3 white patch centred at (81, 121)
    crop = crop_for_box(np.array([20, 40, 160, 260]), (192, 256))
    img = crop_image(frame, crop)
    assert img.shape == (256, 192, 3)
    ys, xs = np.nonzero(img[..., 0] > 60)
    w = img[ys, xs, 0].astype(float)
    centroid = np.array([(xs * w).sum() / w.sum(), (ys * w).sum() / w.sum()])
    m = crop_matrix(crop)
    assert np.abs(centroid - (m[:, :2] @ [81, 121] + m[:, 2])).max() < 0.6


def test_box_iou_and_nms():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30], [0, 0, 10, 5]], float)
    assert box_iou(boxes[0], boxes).tolist() == pytest.approx([1.0, 90 / 110, 0.0, 0.5])
    keep = nms(boxes, np.array([0.9, 0.95, 0.5, 0.8]), 0.7)
    # box 1 (best) suppresses box 0 (IoU 0.82 > 0.7); box 3 overlaps box 1 by 45/105 < 0.7 and stays
    assert keep.tolist() == [1, 3, 2]


def _yolo_row(box_xyxy, score, kpts):
    x1, y1, x2, y2 = box_xyxy
    row = [(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1, score]
    for x, y, v in kpts:
        row += [x, y, v]
    return row


def test_decode_yolo_raw_threshold_and_nms():
    k = 2
    rows = np.zeros((20, 5 + 3 * k))
    rows[3] = _yolo_row((10, 20, 110, 220), 0.9, [(50, 60, 0.8), (70, 80, 0.7)])
    rows[4] = _yolo_row((12, 20, 112, 220), 0.6, [(0, 0, 0.1), (0, 0, 0.1)])  # duplicate: suppressed
    rows[7] = _yolo_row((300, 300, 400, 500), 0.5, [(350, 400, 0.9), (360, 410, 0.2)])
    rows[9] = _yolo_row((500, 500, 600, 600), 0.2, [(0, 0, 1), (0, 0, 1)])  # under 0.25: dropped
    det = decode_yolo_raw(rows.T, k)
    assert det.scores.tolist() == pytest.approx([0.9, 0.5])
    assert np.allclose(det.boxes[0], [10, 20, 110, 220])
    assert np.allclose(det.xy[0], [[50, 60], [70, 80]]) and np.allclose(det.kp_score[1], [0.9, 0.2])


def test_decode_yolo_nms_layout():
    k = 1
    out = np.zeros((5, 6 + 3 * k))
    out[0] = [1, 2, 3, 4, 0.3, 0, 5, 6, 0.5]
    out[1] = [10, 20, 30, 40, 0.8, 0, 15, 25, 1.5]  # visibility > 1 is clipped
    det = decode_yolo_nms(out, k)
    assert det.scores.tolist() == pytest.approx([0.8, 0.3])
    assert np.allclose(det.boxes, [[10, 20, 30, 40], [1, 2, 3, 4]])
    assert np.allclose(det.xy[:, 0], [[15, 25], [5, 6]]) and det.kp_score[0, 0] == 1.0


def test_decode_simcc():
    sx, sy = np.zeros((2, 384)), np.zeros((2, 512))
    sx[0, 101], sy[0, 300] = 0.9, 0.7
    sx[1, 0], sy[1, 511] = 0.4, 0.2
    xy, s = decode_simcc(sx, sy)
    assert np.allclose(xy, [[50.5, 150], [0, 255.5]])
    assert np.allclose(s, [0.8, 0.3])
    _, smin = decode_simcc(sx, sy, score="min")
    assert np.allclose(smin, [0.7, 0.2])


def test_decode_heatmap_quarter_shift():
    hm = np.zeros((3, 64, 48))
    hm[0, 30, 20], hm[0, 30, 21], hm[0, 30, 19] = 1.0, 0.5, 0.2  # right neighbour higher: x + 0.25
    hm[0, 29, 20], hm[0, 31, 20] = 0.6, 0.1  # upper neighbour higher: y - 0.25
    hm[1, 10, 5], hm[1, 10, 4], hm[1, 10, 6], hm[1, 9, 5], hm[1, 11, 5] = 0.5, 0.3, 0.3, 0.3, 0.3  # symmetric
    hm[2, 0, 47] = 0.9  # on the border: no shift on either axis
    xy, s = decode_heatmap(hm)
    assert np.allclose(xy, [[20.25, 29.75], [5, 10], [47, 0]])
    assert np.allclose(s, [1.0, 0.5, 0.9])


def test_refine_centroid_recovers_subpixel_centre():
    yy, xx = np.mgrid[0:40, 0:50]
    centre = (17.3, 22.6)
    blob = np.clip(1 - np.hypot(xx - centre[0], yy - centre[1]) / 3.0, 0, None)
    peak = np.array([[round(centre[0]), round(centre[1])]])
    got = refine_centroid(blob[None], peak, 4)
    assert np.abs(got[0] - centre).max() < 0.05


def test_decode_movenet_swaps_yx():
    out = np.array([[0.25, 0.5, 0.9], [1.0, 0.0, 1.2]])
    xy, s = decode_movenet(out)
    assert np.allclose(xy, [[0.5, 0.25], [0.0, 1.0]]) and np.allclose(s, [0.9, 1.0])


def test_keypoint_box_ignores_missing():
    xy = np.array([[1, 5], [np.nan, np.nan], [4, 2], [100, 100]], float)
    assert keypoint_box(xy, np.array([True, True, True, False])).tolist() == [1, 2, 4, 5]
    assert np.isnan(keypoint_box(np.full((2, 2), np.nan))).all()


def test_decode_yolox_raw_grid():
    from capture.models.detector import decode_yolox_raw

    # a 64x64 input has 8x8 + 4x4 + 2x2 = 84 anchors; anchor 8*3 + 5 = 29 is cell (x=5, y=3) of stride 8
    rows = np.zeros((84, 6))
    rows[29] = [0.5, 0.25, np.log(4.0), np.log(2.0), 0.9, 0.8]  # centre ((5.5, 3.25) * 8), size (32, 16)
    rows[64 + 2] = [0.0, 0.0, 0.0, 0.0, 0.5, 0.5]  # score 0.25 < 0.3: dropped
    dets = decode_yolox_raw(rows, 64, 64)
    assert dets.shape == (1, 5)
    assert np.allclose(dets[0], [44 - 16, 26 - 8, 44 + 16, 26 + 8, 0.72])
