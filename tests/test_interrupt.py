"""Ctrl-C during detection stops within a second (issue 26.8; it took 6-8 s): a long onnxruntime call made from the
main thread no longer holds up the KeyboardInterrupt, and `monocap video` no longer waits for the solver's warm-up
thread (inside an import of JAX or a compilation on a fresh install) before it exits with code 130."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

GOAL_S = 1.0


def _slow_graph(nodes: int = 400) -> bytes:
    """An ONNX model whose one call takes seconds: ``nodes`` chained ``[256, 1024] x [1024, 1024]`` products."""
    from onnx import TensorProto, helper, numpy_helper

    weight = numpy_helper.from_array((np.eye(1024) * 0.5).astype(np.float32), name="w")
    chain, last = [], "x"
    for i in range(nodes):
        chain.append(helper.make_node("MatMul", [last, "w"], [f"m{i}"]))
        last = f"m{i}"
    chain.append(helper.make_node("Identity", [last], ["y"]))
    graph = helper.make_graph(
        chain,
        "slow",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [256, 1024])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [256, 1024])],
        [weight],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model.SerializeToString()


def test_ctrl_c_stops_a_long_model_call_from_the_main_thread():
    from capture.models.session import Session

    assert threading.current_thread() is threading.main_thread()
    session = Session(_slow_graph(), threads=1, source="<slow test model>")
    x = np.ones((256, 1024), np.float32)
    sent: list[float] = []

    def interrupt() -> None:
        time.sleep(0.8)  # the call is under way by then (it takes seconds)
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        session.run({"x": x})
    stopped = time.perf_counter()
    assert sent, f"the call returned after {stopped - start:.2f} s, before the interrupt: make the model slower"
    assert stopped - sent[0] < GOAL_S
    # the call itself was stopped too (RunOptions.terminate), not left to run on in its thread
    deadline = time.perf_counter() + GOAL_S
    while session._active and time.perf_counter() < deadline:
        time.sleep(0.01)
    assert not session._active


WRAPPER = textwrap.dedent(
    """
    # monocap video, with a solver warm-up that cannot be cancelled (as when it is inside an import of JAX) and a
    # pose model that takes 0.2 s a batch, so that the interrupt lands in the middle of detection
    import sys, time
    from pathlib import Path

    sys.path.insert(0, sys.argv[1])
    import capture
    import capture.models
    import solver
    from test_detect_cli import FakeModel

    started = Path(sys.argv[2])

    def stuck(*args, cancel=None, **kwargs):
        started.write_text("warming up")
        time.sleep(60)
        return 0

    class SlowModel(FakeModel):
        def __call__(self, frames, boxes=None):
            time.sleep(0.2)
            return super().__call__(frames, boxes)

    solver.warm_up = stuck
    capture.load_model = capture.models.load_model = lambda *args, **kwargs: SlowModel(batch_size=1)
    sys.argv = ["monocap", *sys.argv[3:]]
    from monocap.cli import main

    main()
    """
)


def test_ctrl_c_during_video_detection_exits_130_within_a_second(tmp_path):
    from test_video import write_video

    video = write_video(tmp_path / "clip.avi", "MJPG", 200)
    script = tmp_path / "wrapper.py"
    script.write_text(WRAPPER)
    started = tmp_path / "started"
    out = tmp_path / "out"
    out.mkdir()
    tests = Path(__file__).resolve().parent
    cmd = [sys.executable, str(script), str(tests), str(started), "video", str(video), "-o", str(out / "r.bvh"),
           "--model", "markers", "--keypoints-out", str(out / "k.csv")]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tests.parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.perf_counter() + 120
        while not started.exists() and proc.poll() is None and time.perf_counter() < deadline:
            time.sleep(0.05)
        assert started.exists(), proc.communicate()[1]
        time.sleep(0.5)  # detection under way, the warm-up stuck
        sent = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        took = time.perf_counter() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "monocap: error: interrupted; no output was written"
    assert "Traceback" not in err
    assert took < GOAL_S, f"{took:.2f} s from Ctrl-C to exit"
    assert list(out.iterdir()) == []
