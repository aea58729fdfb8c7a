"""Each adapter decodes a small generated ONNX model of its family to known keypoints in frame pixels.

The generated models output a constant tensor (plus 0 x the input, so the input is used and the batch axis
follows it) that encodes known keypoints in model-input coordinates; the expected frame coordinates are worked
out here from the published pre-processing rules (FORMATS.md), independently of the adapter code.
"""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from capture import COCO17, CaptureError, load_model

K = 17
RNG = np.random.default_rng(5)


def save_model(path, inputs, outputs, consts, *, metadata=None, input_type=TensorProto.FLOAT):
    """A model whose output ``name`` is ``const + 0 * mean(input)`` for each ``(name, const)`` of ``consts``.

    ``inputs``: ``(name, shape)``; ``outputs``: ``[(name, shape)]`` (shapes may hold strings: dynamic axes).
    """
    in_name, in_shape = inputs
    nodes = [helper.make_node("Cast", [in_name], ["xf"], to=TensorProto.FLOAT)]
    nodes.append(helper.make_node("ReduceMean", ["xf"], ["m"], axes=list(range(1, len(in_shape))), keepdims=1))
    nodes.append(helper.make_node("Mul", ["m", "zero"], ["z"]))
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    for (name, _shape), const in zip(outputs, consts, strict=True):
        z = "z"
        if len(const.shape) != len(in_shape):  # reshape the [N, 1, 1, 1] zero so it broadcasts onto the output
            shape = np.array([-1] + [1] * (len(const.shape) - 1), np.int64)
            inits.append(numpy_helper.from_array(shape, f"s_{name}"))
            nodes.append(helper.make_node("Reshape", ["z", f"s_{name}"], [f"z_{name}"]))
            z = f"z_{name}"
        inits.append(numpy_helper.from_array(const.astype(np.float32), f"c_{name}"))
        nodes.append(helper.make_node("Add", [f"c_{name}", z], [name]))
    graph = helper.make_graph(
        nodes,
        "test",
        [helper.make_tensor_value_info(in_name, input_type, list(in_shape))],
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, list(s)) for n, s in outputs],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if metadata:
        helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def frame(h=300, w=500):
    return RNG.integers(0, 255, (h, w, 3), dtype=np.uint8)


def known_keypoints(x0, y0, x1, y1):
    return np.column_stack([RNG.uniform(x0, x1, K), RNG.uniform(y0, y1, K)])


# ---------------------------------------------------------------- YOLO-pose


def yolo_input_points(p, h, w):
    """Frame points -> 640 letterbox input points, by the FORMATS.md rule."""
    r = min(640 / h, 640 / w)
    dw, dh = (640 - round(w * r)) / 2, (640 - round(h * r)) / 2
    return p * r + [round(dw - 0.1), round(dh - 0.1)], r


@pytest.fixture(scope="module")
def yolo_case(tmp_path_factory):
    h, w = 301, 500  # padding 255 rows: dh = 127.5, so top = round(127.4) = 127 tests the rounding rule
    truth = known_keypoints(100, 50, 400, 280)
    box = np.array([90.0, 40, 410, 290])
    q, _ = yolo_input_points(truth, h, w)
    qb = yolo_input_points(box.reshape(2, 2), h, w)[0].reshape(4)
    raw = np.zeros((56, 8400), np.float32)
    cx, cy, bw, bh = (qb[0] + qb[2]) / 2, (qb[1] + qb[3]) / 2, qb[2] - qb[0], qb[3] - qb[1]
    vis = RNG.uniform(0.5, 1, K)
    raw[:, 1000] = [cx, cy, bw, bh, 0.92, *np.column_stack([q, vis]).ravel()]
    raw[:, 1001] = [cx + 2, cy, bw, bh, 0.80, *np.zeros(51)]  # duplicate of the same person: NMS drops it
    raw[:, 5000] = [100, 100, 50, 50, 0.1, *np.zeros(51)]  # under the score threshold
    folder = tmp_path_factory.mktemp("yolo")
    meta = {"task": "pose", "kpt_shape": "[17, 3]", "imgsz": "[640, 640]"}
    path = save_model(
        folder / "pose.onnx", ("images", (1, 3, 640, 640)), [("output0", (1, 56, 8400))], [raw[None]], metadata=meta
    )
    plain = save_model(
        folder / "plain.onnx", ("images", ("N", 3, 640, 640)), [("output0", ("N", 56, 8400))], [raw[None]]
    )
    dynamic = save_model(
        folder / "dynamic.onnx",
        ("images", ("N", 3, 640, 640)),
        [("output0", ("N", 56, "A"))],
        [raw[None]],
        metadata=meta,
    )
    nms_out = np.zeros((1, 300, 57), np.float32)
    nms_out[0, 0] = [*qb, 0.92, 0, *np.column_stack([q, vis]).ravel()]
    nms_out[0, 1] = [0, 0, 5, 5, 0.01, 0, *np.zeros(51)]
    nms_path = save_model(folder / "nms.onnx", ("images", (1, 3, 640, 640)), [("output0", (1, 300, 57))], [nms_out])
    return dict(h=h, w=w, truth=truth, box=box, vis=vis, path=path, plain=plain, nms=nms_path, dynamic=dynamic)


@pytest.mark.parametrize("which", ["path", "plain", "nms", "dynamic"])
def test_yolo_pose_decodes_to_frame_pixels(yolo_case, which):
    model = load_model(str(yolo_case[which]), threads=1)
    assert model.layout is COCO17 and "yolo-pose" in model.name
    (people,) = model([frame(yolo_case["h"], yolo_case["w"])])
    assert len(people) == 1
    p = people[0]
    assert p.score == pytest.approx(0.92, abs=1e-6)
    assert np.allclose(p.xy, yolo_case["truth"], atol=1e-3)
    assert np.allclose(p.box, yolo_case["box"], atol=1e-3)
    assert np.allclose(p.kp_score, yolo_case["vis"], atol=1e-6)


def test_yolo_dynamic_batch_runs_several_frames_per_call(yolo_case):
    fixed = load_model(str(yolo_case["path"]), threads=1)
    dynamic = load_model(str(yolo_case["plain"]), threads=1)
    assert fixed.batch_size == 1 and dynamic.batch_size > 1
    frames = [frame(yolo_case["h"], yolo_case["w"]) for _ in range(dynamic.batch_size + 1)]
    for model in (fixed, dynamic):
        out = model(frames)
        assert len(out) == len(frames)
        for people in out:
            assert len(people) == 1 and np.allclose(people[0].xy, yolo_case["truth"], atol=1e-3)


def doubling_model(path, batch):
    """``y = 2 x`` with input ``x [batch, 4]`` (``batch`` an int: fixed, or a string: dynamic)."""
    graph = helper.make_graph(
        [helper.make_node("Mul", ["x", "two"], ["y"])],
        "double",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [batch, 4])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [batch, 4])],
        initializer=[numpy_helper.from_array(np.array(2.0, np.float32), "two")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def test_fixed_batch_model_runs_calls_in_flight_in_order(tmp_path, yolo_case):
    """A fixed-batch model gets one intra-op thread per call and several calls at once (one more than the cores
    by default, ``threads`` when given); the outputs come back in input order. Dynamic-batch models run whole
    batches, one call at a time, on all the threads."""
    from capture.models.session import Session, default_threads

    fixed = Session(doubling_model(tmp_path / "fixed.onnx", 1))
    assert fixed.in_flight == default_threads() + 1
    assert fixed._session.get_session_options().intra_op_num_threads == 1
    x = RNG.normal(size=(7, 4)).astype(np.float32)
    (y,) = fixed.run_batched("x", x, max_batch=7)
    np.testing.assert_array_equal(y, 2 * x)
    assert Session(doubling_model(tmp_path / "fixed1.onnx", 1), threads=1).in_flight == 1
    dynamic = Session(doubling_model(tmp_path / "dynamic.onnx", "N"), threads=2)
    assert dynamic.in_flight == 1 and dynamic._session.get_session_options().intra_op_num_threads == 2
    np.testing.assert_array_equal(dynamic.run_batched("x", x, max_batch=3)[0], 2 * x)
    # the YOLO adapter hands the detection loop as many frames per call as are in flight
    assert load_model(str(yolo_case["path"])).batch_size == default_threads() + 1


# ---------------------------------------------------------------- top-down


def crop_of(box, in_w=192, in_h=256):
    """centre and scale of the rtmlib crop of a box, worked out from the FORMATS.md rule."""
    x1, y1, x2, y2 = box
    c = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
    s = np.array([(x2 - x1) * 1.25, (y2 - y1) * 1.25])
    if s[0] / s[1] > in_w / in_h:
        s[1] = s[0] * in_h / in_w
    else:
        s[0] = s[1] * in_w / in_h
    return c, s


def simcc_model(path, bins_xy, fixed_batch=False, names=("simcc_x", "simcc_y")):
    sx, sy = np.zeros((1, K, 384), np.float32), np.zeros((1, K, 512), np.float32)
    for j, (bx, by) in enumerate(bins_xy):
        sx[0, j, bx], sy[0, j, by] = 0.9, 0.7
    n = 1 if fixed_batch else "N"
    outputs = [(names[0], (n, K, 384)), (names[1], (n, K, 512))]
    return save_model(path, ("input", (n, 3, 256, 192)), outputs, [sx, sy])


@pytest.fixture(scope="module")
def rtm_case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rtm")
    bins = np.column_stack([RNG.integers(0, 384, K), RNG.integers(0, 512, K)])
    return dict(
        bins=bins, path=simcc_model(folder / "rtm.onnx", bins), fixed=simcc_model(folder / "f.onnx", bins, True)
    )


def expected_from_crop(input_xy, box):
    c, s = crop_of(box)
    return input_xy / [192, 256] * s + c - s / 2


def test_rtmpose_with_hint_box(rtm_case):
    model = load_model(str(rtm_case["path"]), threads=1)
    assert "rtmpose" in model.name and model.layout is COCO17
    box = np.array([120.0, 30, 260, 290])
    (people,) = model([frame()], [box])
    assert len(people) == 1
    assert np.allclose(people[0].xy, expected_from_crop(rtm_case["bins"] / 2, box), atol=1e-6)
    assert np.allclose(people[0].kp_score, 0.8) and people[0].score == pytest.approx(0.8)


def test_rtmpose_without_detector_uses_the_whole_frame(rtm_case):
    model = load_model(str(rtm_case["fixed"]), threads=1)
    out = model([frame(), frame()], [None, np.array([0.0, 0, 100, 100])])
    assert np.allclose(out[0][0].xy, expected_from_crop(rtm_case["bins"] / 2, (0, 0, 500, 300)), atol=1e-6)
    assert np.allclose(out[1][0].xy, expected_from_crop(rtm_case["bins"] / 2, (0, 0, 100, 100)), atol=1e-6)


def test_rtmpose_with_a_yolox_detector(rtm_case, tmp_path):
    h, w = 300, 500
    r = min(640 / h, 640 / w)  # YOLOX letterbox: top-left, no offset
    boxes = np.array([[100.0, 20, 200, 280], [300, 50, 420, 250]])
    dets = np.zeros((1, 4, 5), np.float32)
    dets[0, 0] = [*(boxes[0] * r), 0.9]
    dets[0, 1] = [*(boxes[1] * r), 0.6]
    dets[0, 2] = [0, 0, 10, 10, 0.1]  # too weak
    dets[0, 3] = [0, 0, 300, 300, 0.95]  # not a person (label 1)
    labels = np.array([[0, 0, 0, 1]], np.float32)
    det = save_model(
        tmp_path / "yolox.onnx", ("input", (1, 3, 640, 640)), [("dets", (1, 4, 5)), ("labels", (1, 4))], [dets, labels]
    )
    model = load_model(str(rtm_case["path"]), detector=str(det), threads=1)
    (people,) = model([frame(h, w)])
    assert [p.score for p in people] == pytest.approx([0.9, 0.6])
    for p, b in zip(people, boxes, strict=True):
        assert np.allclose(p.box, b, atol=1e-3)
        assert np.allclose(p.xy, expected_from_crop(rtm_case["bins"] / 2, b), atol=1e-3)


def test_heatmap_model_msra_decoding(tmp_path):
    hm = np.zeros((1, K, 64, 48), np.float32)
    peaks = np.column_stack([RNG.integers(1, 47, K), RNG.integers(1, 63, K)])
    for j, (x, y) in enumerate(peaks):
        hm[0, j, y, x] = 0.9
        hm[0, j, y, x + 1] = 0.5  # right neighbour higher than the left: +0.25 in x
        hm[0, j, y - 1, x] = 0.4  # upper neighbour higher than the lower: -0.25 in y
    path = save_model(tmp_path / "hrnet.onnx", ("input", ("N", 3, 256, 192)), [("heatmaps", ("N", K, 64, 48))], [hm])
    model = load_model(str(path), threads=1)
    assert "heatmap" in model.name
    box = np.array([50.0, 60, 150, 290])
    (people,) = model([frame()], [box])
    expected = expected_from_crop((peaks + [0.25, -0.25]) * 4, box)
    assert np.allclose(people[0].xy, expected, atol=1e-6)
    assert np.allclose(people[0].kp_score, 0.9, atol=1e-6)


def test_rtmpose_recognised_by_shapes_alone(rtm_case, tmp_path):
    path = simcc_model(tmp_path / "anon.onnx", rtm_case["bins"], names=("out_a", "out_b"))
    model = load_model(str(path), threads=1)
    assert "rtmpose" in model.name
    box = np.array([10.0, 10, 90, 200])
    (people,) = model([frame()], [box])
    assert np.allclose(people[0].xy, expected_from_crop(rtm_case["bins"] / 2, box), atol=1e-6)


@pytest.mark.parametrize("input_type", [TensorProto.INT32, TensorProto.FLOAT])
def test_movenet_nhwc(tmp_path, input_type):
    truth_norm = np.column_stack([RNG.uniform(0.1, 0.9, K), RNG.uniform(0.3, 0.7, K)])  # (x, y) in the 192 input
    out = np.zeros((1, 1, K, 3), np.float32)
    out[0, 0, :, 0], out[0, 0, :, 1], out[0, 0, :, 2] = truth_norm[:, 1], truth_norm[:, 0], 0.8
    out[0, 0, 3, 2] = 0.1  # one keypoint under MoveNet's 0.3 threshold
    path = save_model(
        tmp_path / "movenet.onnx",
        ("input", (1, 192, 192, 3)),
        [("output_0", (1, 1, K, 3))],
        [out],
        input_type=input_type,
    )
    model = load_model(str(path), threads=1)
    assert "movenet" in model.name and model.batch_size == 1
    h, w = 300, 500
    (people,) = model([frame(h, w)])
    r = 192 / 500  # letterbox to 192x192: width fills, height padded, centred
    top = round((192 - round(h * r)) / 2 - 0.1)
    expected = (truth_norm * 192 - [0, top]) / r
    assert np.allclose(people[0].xy, expected, atol=1e-4)
    ok = np.arange(K) != 3
    assert np.allclose(people[0].box, [*expected[ok].min(0), *expected[ok].max(0)], atol=1e-4)
    assert people[0].kp_score[3] == pytest.approx(0.1)
    # with the default threads, several frames per call (run in flight), each decoded the same way
    many = load_model(str(path))
    assert many.batch_size == many.session.in_flight > 1
    out_many = many([frame(h, w) for _ in range(many.batch_size + 1)])
    assert len(out_many) == many.batch_size + 1
    assert all(np.allclose(p[0].xy, expected, atol=1e-4) for p in out_many)


def test_top_down_model_with_a_fixed_batch_runs_crops_in_flight(rtm_case):
    model = load_model(str(rtm_case["fixed"]))
    assert model.batch_size == model.session.in_flight > 1
    boxes = [np.array([120.0, 30, 260, 290]), np.array([20.0, 10, 200, 250]), np.array([300.0, 40, 480, 280])]
    out = model([frame() for _ in boxes], boxes)
    for people, box in zip(out, boxes, strict=True):
        assert len(people) == 1
        assert np.allclose(people[0].xy, expected_from_crop(rtm_case["bins"] / 2, box), atol=1e-6)


# ---------------------------------------------------------------- recognition and errors


def test_model_type_overrides_recognition(tmp_path):
    # stride-1 "heatmaps" are not recognised as a heatmap model ...
    hm = np.zeros((1, K, 64, 48), np.float32)
    hm[0, :, 10, 20] = 1.0
    path = save_model(tmp_path / "odd.onnx", ("x", (1, 3, 64, 48)), [("y", (1, K, 64, 48))], [hm])
    with pytest.raises(CaptureError, match="not a pose model of a known family"):
        load_model(str(path))
    # ... but --model-type heatmap forces it: (20, 10) x stride 1 in the crop of the full frame
    model = load_model(str(path), model_type="heatmap", threads=1)
    (people,) = model([frame(64, 48)])
    c, s = crop_of((0, 0, 48, 64), 48, 64)
    assert np.allclose(people[0].xy[0], np.array([20, 10]) / [48, 64] * s + c - s / 2)


def test_unknown_family_message_describes_the_model(tmp_path):
    path = save_model(tmp_path / "cls.onnx", ("pixels", (1, 3, 32, 32)), [("logits", (1, 10))], [np.zeros((1, 10))])
    with pytest.raises(CaptureError) as e:
        load_model(str(path))
    msg = str(e.value)
    assert "\n" not in msg
    for part in ("pixels [1,3,32,32]", "logits [1,10]", "yolo-pose", "rtmpose", "heatmap", "movenet"):
        assert part in msg


def test_unknown_model_type():
    with pytest.raises(CaptureError, match="unknown model type 'ssd'; valid: yolo-pose"):
        load_model("markers", model_type="ssd")


def test_non_onnx_truncated_and_missing_files(tmp_path, yolo_case):
    text = tmp_path / "notes.onnx"
    text.write_text("this is not a model\n")
    truncated = tmp_path / "cut.onnx"
    truncated.write_bytes(yolo_case["path"].read_bytes()[:5000])
    for bad in (text, truncated):
        with pytest.raises(CaptureError, match=r"^not an ONNX model: ") as e:
            load_model(str(bad))
        assert "\n" not in str(e.value)
    with pytest.raises(CaptureError, match="model file not found"):
        load_model(str(tmp_path / "absent.onnx"))
    with pytest.raises(CaptureError, match="neither a file nor a known name"):
        load_model("no-such-model")


def test_detector_with_a_bottom_up_model_is_refused(yolo_case):
    with pytest.raises(CaptureError, match="--detector applies to top-down"):
        load_model(str(yolo_case["path"]), detector=str(yolo_case["path"]))
