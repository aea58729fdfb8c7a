"""The viewer without a browser: binary packing decoded and compared with `bvh`'s FK, the HTTP routes, CLI errors."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest
from conftest import SHARED_BVH, require
from test_view_motions import all_points_m, moving_motion, zup_cm_copy

import bvh
from monocap import viewer
from monocap.viewer import server as server_module


def test_positions_blob_decodes_to_bvh_world_positions():
    m = moving_motion(30)
    packed = viewer.pack_motion("take.bvh", m)
    raw = np.frombuffer(packed.positions, dtype="<f4")  # decoded by hand: the layout is the contract
    sk = m.skeleton
    points = sk.num_joints + len(sk.end_sites)
    assert raw.size == 30 * points * 3
    np.testing.assert_allclose(raw.reshape(30, points, 3), all_points_m(m), atol=2e-6)
    np.testing.assert_array_equal(viewer.unpack_positions(packed), raw.reshape(30, points, 3))
    h = packed.header
    assert h["names"][: sk.num_joints] == list(sk.names)
    assert h["parents"] == list(sk.parents) + [s.parent for s in sk.end_sites]
    assert (h["frames"], h["frame_time"], h["up_axis"], h["unit"], h["metres_per_unit"]) == (
        30,
        m.frame_time,
        "+Y",
        "m",
        1.0,
    )
    json.dumps(h)  # the header is JSON-ready


def test_values_blob_holds_the_channels_in_file_order():
    m = moving_motion(12)
    packed = viewer.pack_motion("take.bvh", m)
    values = np.frombuffer(packed.values, dtype="<f4").reshape(12, m.skeleton.num_channels)
    np.testing.assert_allclose(values, m.values, rtol=1e-6, atol=1e-6)
    h = packed.header
    j = m.skeleton.index("LeftForeArm")
    start = h["channel_start"][j]
    assert h["channels"][j] == ["Zrotation", "Xrotation", "Yrotation"]
    np.testing.assert_allclose(values[:, start : start + 3], m.joint_values(j), atol=1e-5)


def test_zup_centimetre_file_is_packed_upright_in_metres():
    m = moving_motion(15)
    packed = viewer.pack_motion("zup.bvh", zup_cm_copy(m, shift_x_m=0.7))
    h = packed.header
    assert (h["up_axis"], h["unit"], h["metres_per_unit"]) == ("+Z", "cm", 0.01)
    assert "cm" in h["unit_note"] and "m" in h["unit_note"]
    expected = all_points_m(m) + np.array([0.7, 0.0, 0.0])
    np.testing.assert_allclose(viewer.unpack_positions(packed), expected, atol=1e-5)
    assert h["height_m"] == pytest.approx(bvh.guess_units(m).height, rel=1e-9)


def test_large_file_is_packed_in_batches_with_progress():
    m = moving_motion(10_000)
    seen: list[int] = []
    packed = viewer.pack_motion("long.bvh", m, seen.append)
    assert sum(seen) == 10_000 and len(seen) > 1
    pos = viewer.unpack_positions(packed)
    np.testing.assert_allclose(
        pos[[0, 4095, 4096, 9999]], all_points_m(m.slice(0, 10_000))[[0, 4095, 4096, 9999]], atol=2e-6
    )


@pytest.fixture(scope="module")
def served():
    m = moving_motion(20)
    packed = [viewer.pack_motion("a.bvh", m), viewer.pack_motion("b.bvh", zup_cm_copy(m))]
    url, stop = viewer.serve_in_background(packed, port=0)
    yield url, packed
    stop()


def _get(url: str) -> tuple[int, str, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.headers["Content-Type"], r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, "", b""


def test_server_routes_serve_page_scripts_headers_and_blobs(served):
    url, packed = served
    assert url.startswith("http://127.0.0.1:")
    status, kind, body = _get(url)
    assert status == 200 and kind.startswith("text/html") and b"/static/viewer.js" in body
    for script in ("viewer.js", "three/three.module.js", "three/three.core.js", "three/OrbitControls.js"):
        status, kind, body = _get(url + "static/" + script)
        assert status == 200 and kind.startswith("text/javascript") and len(body) > 1000, script
    status, _, body = _get(url + "api/files.json")
    listing = json.loads(body)
    assert [f["id"] for f in listing] == [0, 1] and [f["name"] for f in listing] == ["a.bvh", "b.bvh"]
    for i, p in enumerate(packed):
        assert _get(f"{url}api/{i}/positions.bin")[2] == p.positions
        assert _get(f"{url}api/{i}/values.bin")[2] == p.values


def test_server_refuses_unknown_paths(served):
    url, _ = served
    for path in ("static/../data.py", "static/%2e%2e/data.py", "api/2/positions.bin", "etc/passwd", "static/"):
        assert _get(url + path)[0] == 404, path


def test_server_listens_on_loopback_only(served):
    url, _ = served
    port = int(url.rsplit(":", 1)[1].strip("/"))
    srv = viewer.make_server([], 0)
    try:
        assert srv.server_address[0] == "127.0.0.1"
    finally:
        srv.server_close()
    with socket.create_connection(("127.0.0.1", port), timeout=5):
        pass


@pytest.fixture
def take(tmp_path):
    path = tmp_path / "take.bvh"
    bvh.dump(moving_motion(5), path)
    return path


def test_bad_file_gives_the_info_error_before_serving(cli, take, tmp_path, monkeypatch):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n}\n")
    import monocap.commands.view as command

    monkeypatch.setattr(command, "make_server", lambda *a, **k: pytest.fail("a server was started"))
    code, _, err = cli("view", take, bad, "--no-browser", "--port", "0")
    info_code, _, info_err = cli("info", bad)
    assert code == 2 == info_code
    assert err == info_err and err.startswith("monocap: error: ") and err.count("\n") == 1
    assert "bad.bvh" in err
    code, _, err = cli("view", tmp_path / "missing.bvh", "--no-browser")
    assert code == 2 and err.count("\n") == 1 and "missing.bvh" in err


def test_port_in_use_names_a_free_port(cli, take):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, out, err = cli("view", take, "--port", port, "--no-browser")
    assert code == 2 and out == ""
    assert err.startswith(f"monocap: error: port {port} ") and err.count("\n") == 1
    suggested = int(re.search(r"--port (\d+) \(free now\)", err).group(1))
    assert suggested != port
    with socket.socket() as s:  # it was free when suggested; nobody should have taken it since
        s.bind(("127.0.0.1", suggested))


def test_bad_port_number_is_a_user_error(cli, take):
    code, _, err = cli("view", take, "--port", "70000", "--no-browser")
    assert code == 2 and "70000" in err and err.count("\n") == 1


def test_view_opens_the_browser_at_the_printed_url_and_stops_cleanly(cli, take, monkeypatch):
    opened: list[str] = []

    def fake_open(url: str) -> bool:
        opened.append(url)
        return True

    def interrupted(self, poll_interval: float = 0.5) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("webbrowser.open", fake_open)
    monkeypatch.setattr(server_module._Server, "serve_forever", interrupted)
    code, out, err = cli("view", take, "--port", "0")
    url = re.search(r"http://127\.0\.0\.1:\d+/", out).group(0)
    assert code == 0 and opened == [url] and "stopped" in out and "Traceback" not in err


# `python -m monocap`, with Ctrl-C's default action first: a suite started in the background by a non-interactive
# shell inherits SIGINT ignored, and the command would then never see Ctrl-C (a preexec_fn would do the same, but
# forking a process that has JAX loaded is refused with a warning).
_MONOCAP_WITH_SIGINT = (
    "import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "runpy.run_module('monocap', run_name='__main__', alter_sys=True)"
)


def test_ctrl_c_stops_the_real_command_without_a_traceback(take):
    env = {**os.environ, "MONOCAP_PROGRESS": "0"}
    proc = subprocess.Popen(
        [sys.executable, "-c", _MONOCAP_WITH_SIGINT, "view", str(take), "--port", "0", "--no-browser"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line).group(0)
        assert _get(url + "api/files.json")[0] == 200
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode in (0, 130) and "Traceback" not in err


@pytest.mark.parametrize(
    "name", ["makehuman/walk1.bvh", "bandai_namco/dataset-1_bow_old_001.bvh", "cmu_cgspeed/01_01.bvh"]
)
def test_real_files_stand_upright_in_metres(name):
    path = require(SHARED_BVH / name)  # Z up in decimetres, Y up in centimetres, Y up in CMU units
    motion = bvh.load(path)
    points = viewer.unpack_positions(viewer.pack_motion(path, motion))[0]
    head = motion.skeleton.index("Head")
    rise = points[head] - points[motion.skeleton.roots[0]]
    assert rise[1] > 2 * max(abs(rise[0]), abs(rise[2]))  # the head is above the root
    assert 1.2 < points[head, 1] - points[:, 1].min() < 2.1  # a person's head height, in metres


def test_the_frame_rate_reads_as_people_write_it():
    """Issue 26.8: the page showed "30.0000 fps" (a BVH's frame time 0.033333 s)."""
    from pathlib import Path

    from monocap.viewer.data import pack_motion, rate_text

    motion = bvh.default_motion()
    for frame_time, text in (
        (0.033333, "30 fps"),
        (1 / 29.97, "29.97 fps"),
        (0.0416667, "24 fps"),
        (0.008333, "120 fps"),
    ):
        assert rate_text(frame_time) == text
    assert pack_motion("a.bvh", bvh.Motion(motion.skeleton, 0.033333, motion.values)).header["rate_note"] == "30 fps"
    script = (Path(__file__).resolve().parents[1] / "monocap" / "viewer" / "static" / "viewer.js").read_text()
    assert "fig.h.rate_note" in script and "toFixed(4)} fps" not in script
