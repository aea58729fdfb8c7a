"""``--model auto`` (issue 26.4): the marker detector for monocap's own renders, recognised by the tag `monocap synth`
writes into the MP4; the registry model rtmpose-m for any other video, downloaded once with a progress bar, from a
local HTTP server here (no test reaches the internet); offline, a one-line error saying where to put the file."""

from __future__ import annotations

import io
import socket
import zipfile
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from conftest import SHARED_VIDEO
from helpers import FileHandler, local_server, read_frames

import synthetic
from capture import open_video, read_keypoints
from capture.models import registry
from capture.models.markers import build_marker_graph
from capture.models.registry import RegistryEntry
from monocap.model_choice import DEFAULT_MODEL, choose_model
from synthetic.render_tag import TAG_UUID

cv2 = pytest.importorskip("cv2")


def _render(folder: Path, layout: str = "coco17", frames: int = 12) -> Path:
    motion = synthetic.builtin_motion("walk", duration=frames / 30.0, fps=30.0)
    cap = synthetic.make_capture(
        motion,
        layout=__import__("capture").get_layout(layout),
        placement=synthetic.CameraPlacement(width=320, height=240),
    )
    synthetic.write_capture(cap, folder, video=True)
    return folder / "video.mp4"


@pytest.fixture(scope="module")
def render(tmp_path_factory) -> Path:
    return _render(tmp_path_factory.mktemp("render"))


def _untagged(video: Path, out: Path) -> Path:
    """A copy of ``video`` without its tag: the same bytes up to where the tag box starts."""
    data = video.read_bytes()
    start = data.rindex(TAG_UUID) - 8
    out.write_bytes(data[:start])
    return out


def test_a_render_carries_its_tag_and_decodes_as_without_it(render, tmp_path):
    tag = synthetic.read_render_tag(render)
    assert tag == synthetic.RenderTag("coco17", 12, 320, 240, 30.0)
    plain = _untagged(render, tmp_path / "plain.mp4")
    assert synthetic.read_render_tag(plain) is None
    tagged, untagged = read_frames(render), read_frames(plain)
    assert len(tagged) == 12 and len(untagged) == 12
    assert all(np.array_equal(a, b) for a, b in zip(tagged, untagged, strict=True))
    reader = open_video(render)
    assert (reader.frame_count, reader.width, reader.height) == (12, 320, 240)


def test_auto_recognises_renders_and_only_them(render, tmp_path):
    assert choose_model("auto", render, open_video(render)).spec == "markers"
    assert choose_model("markers:halpe26", render, open_video(render)).spec == "markers:halpe26"  # as given
    halpe = _render(tmp_path / "halpe", layout="halpe26", frames=3)
    assert choose_model("auto", halpe, open_video(halpe)).spec == "markers:halpe26"
    plain = _untagged(render, tmp_path / "plain.mp4")
    assert choose_model("auto", plain, open_video(plain)).spec == DEFAULT_MODEL == "rtmpose-m"
    # a tag that does not match the video as opened (a render cut or edited in place) is not trusted
    data = render.read_bytes()
    lying = tmp_path / "lying.mp4"
    lying.write_bytes(data.replace(b'"frames":12', b'"frames":99'))
    assert synthetic.read_render_tag(lying).frames == 99
    assert choose_model("auto", lying, open_video(lying)).spec == DEFAULT_MODEL
    avi = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(avi), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    for i in range(3):
        writer.write(np.full((48, 64, 3), 40 * i, np.uint8))
    writer.release()
    assert choose_model("auto", avi, open_video(avi)).spec == DEFAULT_MODEL
    if SHARED_VIDEO.exists():
        assert choose_model("auto", SHARED_VIDEO, open_video(SHARED_VIDEO)).spec == DEFAULT_MODEL


def test_detect_without_model_on_a_halpe26_render_runs_its_markers(cli, tmp_path):
    """Before, the default `markers` meant COCO-17's colours whatever the render."""
    video = _render(tmp_path / "cap", layout="halpe26", frames=6)
    code, out, err = cli("detect", video, "-o", tmp_path / "k.csv")
    assert code == 0, err
    assert "--model auto chose markers:halpe26 (a monocap synth render)" in out
    track = read_keypoints(tmp_path / "k.csv")
    assert track.layout.name == "halpe26"
    clean = np.load(tmp_path / "cap" / "truth_joints.npz")["keypoints_clean"]
    assert np.nanmedian(np.linalg.norm(track.xy - clean, axis=-1)) < 1.5


# --- downloads from a local server ------------------------------------------------------------------------------
class _Files(FileHandler):
    files: ClassVar[dict[str, bytes]] = {}
    hits: ClassVar[list[str]] = []

    def do_GET(self):
        data = self.requested()
        if data is None:
            return
        self.send_response(200)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)


@pytest.fixture(scope="module")
def server():
    with local_server(_Files) as url:
        yield url


def _zip(name: str, data: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr(f"sdk/{name}", data)
    return buf.getvalue()


def test_a_real_video_downloads_rtmpose_m_once_with_a_progress_bar(cli, server, render, tmp_path, monkeypatch):
    """The registry's rtmpose-m is served here as a zip of the marker graph (a model that finds the markers of an
    untagged render), so the whole path runs: choice, download with its bar, cache, extraction, detection."""
    graph = build_marker_graph(downscale=1)  # the render is 240 lines high: full resolution for its small markers
    _Files.files["/sdk/rtmpose-m.zip"] = _zip("end2end.onnx", graph.SerializeToString())
    entry = RegistryEntry("rtmpose-m", server + "/sdk/rtmpose-m.zip", None, "markers", None, "test stand-in")
    monkeypatch.setitem(registry.REGISTRY, "rtmpose-m", entry)
    cache = tmp_path / "cache"
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(cache))
    video = _untagged(render, tmp_path / "phone.mp4")
    _Files.hits.clear()
    code, out, err = cli("detect", video, "-o", tmp_path / "k.csv")
    assert code == 0, err
    assert _Files.hits == ["/sdk/rtmpose-m.zip"]
    lines = err.splitlines()
    assert lines[0] == f"download rtmpose-m: test stand-in; from {entry.url} into {cache} (once)"
    assert any(line.startswith("download rtmpose-m: 0.0 MB in ") for line in lines), err
    assert "--model auto chose rtmpose-m (not a monocap synth render)" in out
    assert read_keypoints(tmp_path / "k.csv").num_frames == 12
    assert sorted(p.name for p in cache.iterdir()) == ["rtmpose-m.onnx", "rtmpose-m.zip", "rtmpose-m.zip.sha256"]
    code, _, err = cli("detect", video, "-o", tmp_path / "k2.csv")
    assert code == 0, err
    assert _Files.hits == ["/sdk/rtmpose-m.zip"] and "download" not in err  # from the cache


def test_the_paired_person_detector_is_downloaded_too(cli, server, render, tmp_path, monkeypatch):
    from test_detect_cli import FakeModel

    import capture.models

    _Files.files["/sdk/pose.zip"] = _zip("end2end.onnx", b"pose bytes")
    _Files.files["/sdk/det.zip"] = _zip("end2end.onnx", b"detector bytes")
    monkeypatch.setitem(
        registry.REGISTRY,
        "rtmpose-m",
        RegistryEntry("rtmpose-m", server + "/sdk/pose.zip", None, "rtmpose", "yolox-m", ""),
    )
    monkeypatch.setitem(
        registry.REGISTRY, "yolox-m", RegistryEntry("yolox-m", server + "/sdk/det.zip", None, "yolox", None, "")
    )
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(tmp_path / "cache"))
    made = []

    def load_model(spec, *, model_type=None, detector=None, threads=None, max_people=1):
        assert max_people == 1
        made.append((spec, model_type, detector, threads))
        return FakeModel()

    monkeypatch.setattr(capture.models, "load_model", load_model)
    from test_video import write_video

    video = write_video(tmp_path / "clip.avi", "MJPG", 4)
    code, _, err = cli("detect", video, "-o", tmp_path / "k.csv")
    assert code == 0, err
    cache = tmp_path / "cache"
    assert made == [(str(cache / "pose.onnx"), "rtmpose", str(cache / "det.onnx"), None)]
    assert (cache / "pose.onnx").read_bytes() == b"pose bytes" and (
        cache / "det.onnx"
    ).read_bytes() == b"detector bytes"
    assert "download rtmpose-m" in err and "download yolox-m" in err


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("command", ["detect", "video"])
def test_offline_is_one_line_saying_where_to_put_the_file(cli, render, tmp_path, monkeypatch, command):
    url = f"http://127.0.0.1:{_closed_port()}/sdk/rtmpose-m.zip"
    monkeypatch.setitem(registry.REGISTRY, "rtmpose-m", RegistryEntry("rtmpose-m", url, None, "markers", None, ""))
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(tmp_path / "cache"))
    video = _untagged(render, tmp_path / "phone.mp4")
    out = tmp_path / "out" / ("k.csv" if command == "detect" else "r.bvh")
    code, _, err = cli(command, video, "-o", out)
    lines = [line for line in err.strip().splitlines() if not line.startswith("download rtmpose-m")]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("monocap: error: download of " + url), err
    assert f"put it at {tmp_path / 'cache' / 'rtmpose-m.zip'}, then run again" in lines[0]
    assert not out.parent.exists()
    cache = tmp_path / "cache"
    assert sorted(p.name for p in tmp_path.iterdir()) in (["phone.mp4"], ["cache", "phone.mp4"])
    assert not cache.exists() or list(cache.iterdir()) == []  # no partial download left
