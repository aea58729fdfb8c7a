"""Model downloads against a local HTTP server (no test reaches the internet)."""

from __future__ import annotations

import hashlib
import io
import zipfile
from itertools import pairwise
from typing import ClassVar

import numpy as np
import pytest
from helpers import FileHandler, local_server

from capture import CaptureError, load_model
from capture.models import registry
from capture.models.markers import build_marker_graph
from capture.models.registry import RegistryEntry, download, fetch


class _Handler(FileHandler):
    files: ClassVar[dict[str, bytes]] = {}
    hits: ClassVar[list[str]] = []
    cut_after: ClassVar[dict[str, int]] = {}  # path -> bytes sent before the connection drops

    def do_GET(self):
        data = self.requested()
        if data is None:
            return
        start = 0
        rng = self.headers.get("Range")
        if rng:
            start = int(rng.removeprefix("bytes=").split("-")[0])
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        cut = self.cut_after.pop(self.path, None)
        self.wfile.write(body if cut is None else body[:cut])
        if cut is not None:
            self.close_connection = True


@pytest.fixture(scope="module")
def server():
    with local_server(_Handler) as url:
        yield url, _Handler


@pytest.fixture(scope="module")
def model_bytes():
    return build_marker_graph().SerializeToString()


def _zip(name: str, data: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr(f"folder/{name}", data)
    return buf.getvalue()


def test_first_call_downloads_second_uses_cache(server, model_bytes, tmp_path, monkeypatch):
    base, handler = server
    handler.files["/m/tiny.onnx"] = model_bytes
    digest = hashlib.sha256(model_bytes).hexdigest()
    entry = RegistryEntry("tiny", base + "/m/tiny.onnx", digest, "markers", None, "test model")
    monkeypatch.setitem(registry.REGISTRY, "tiny", entry)
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(tmp_path / "cache"))
    seen = []
    model = load_model("tiny", threads=1, download_progress=lambda done, total: seen.append((done, total)))
    assert model.layout.name == "coco17"
    assert (tmp_path / "cache" / "tiny.onnx").read_bytes() == model_bytes
    assert seen[-1] == (len(model_bytes), len(model_bytes)) and seen[0][0] == 0
    assert all(a[0] <= b[0] for a, b in pairwise(seen))
    n = len(handler.hits)
    load_model("tiny", threads=1)
    assert len(handler.hits) == n  # served from the cache
    assert list((tmp_path / "cache").iterdir()) == [tmp_path / "cache" / "tiny.onnx"]


def test_corrupt_download_is_rejected_and_leaves_nothing(server, model_bytes, tmp_path):
    base, handler = server
    bad = bytearray(model_bytes)
    bad[len(bad) // 2] ^= 0xFF
    handler.files["/m/bad.onnx"] = bytes(bad)
    dest = tmp_path / "bad.onnx"
    with pytest.raises(CaptureError, match="is corrupt: sha256") as e:
        download(base + "/m/bad.onnx", dest, sha256=hashlib.sha256(model_bytes).hexdigest())
    assert "\n" not in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_http_error_is_one_line(server, tmp_path):
    base, _ = server
    with pytest.raises(CaptureError, match=r"failed: HTTP 404") as e:
        download(base + "/m/absent.onnx", tmp_path / "x.onnx")
    assert "\n" not in str(e.value)
    assert not (tmp_path / "x.onnx").exists()


def test_unreachable_server_is_one_line(tmp_path):
    with pytest.raises(CaptureError, match="failed") as e:
        download("http://127.0.0.1:9/none.onnx", tmp_path / "n.onnx", timeout=5)
    assert "\n" not in str(e.value)


def test_interrupted_download_resumes(server, model_bytes, tmp_path):
    base, handler = server
    handler.files["/m/resume.onnx"] = model_bytes
    handler.cut_after["/m/resume.onnx"] = 1000
    dest = tmp_path / "resume.onnx"
    with pytest.raises(CaptureError, match="cut short"):
        download(base + "/m/resume.onnx", dest)
    assert not dest.exists() and (tmp_path / "resume.onnx.part").stat().st_size == 1000
    handler.hits.clear()
    download(base + "/m/resume.onnx", dest, sha256=hashlib.sha256(model_bytes).hexdigest())
    assert dest.read_bytes() == model_bytes and not (tmp_path / "resume.onnx.part").exists()
    assert handler.hits == ["/m/resume.onnx"]


def test_zip_archive_without_published_checksum(server, model_bytes, tmp_path, monkeypatch):
    base, handler = server
    archive = _zip("end2end.onnx", model_bytes)
    handler.files["/m/pose.zip"] = archive
    monkeypatch.setitem(
        registry.REGISTRY, "zipped", RegistryEntry("zipped", base + "/m/pose.zip", None, "markers", None, "")
    )
    path = fetch("zipped", cache=tmp_path)
    assert path == tmp_path / "pose.onnx" and path.read_bytes() == model_bytes
    record = tmp_path / "pose.zip.sha256"
    assert record.read_text().strip() == hashlib.sha256(archive).hexdigest()  # trust on first use
    (tmp_path / "pose.zip").write_bytes(archive[:-10] + b"0123456789")  # the cached file changes afterwards
    with pytest.raises(CaptureError, match="does not match its sha256"):
        fetch("zipped", cache=tmp_path)


def test_registry_entries_are_well_formed():
    for name, e in registry.REGISTRY.items():
        assert e.name == name and e.url.startswith("https://")
        assert e.sha256 is None or len(e.sha256) == 64
        assert e.detector is None or e.detector in registry.REGISTRY
    with pytest.raises(CaptureError, match="person detector, not a pose model"):
        load_model("yolox-m")
    assert np.all(
        [registry.REGISTRY[e.detector].model_type == "yolox" for e in registry.REGISTRY.values() if e.detector]
    )
