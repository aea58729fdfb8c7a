"""Test configuration: warnings are errors (pyproject), JAX set deliberately, shared data located or skipped."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# the CPU as two devices, as `solver.devices` sets it up on a machine with two or more cores (CI has two), so the
# tests run the programs a user's fit runs, split over both; set before any test starts JAX's backend
os.environ.setdefault("MONOCAP_CPU_DEVICES", "2")
import jax

jax.config.update("jax_num_cpu_devices", int(os.environ["MONOCAP_CPU_DEVICES"]))

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SHARED_BVH = SHARED / "data" / "bvh"
SHARED_VIDEO = SHARED / "data" / "video" / "pose2sim_single_cam03.mp4"
SHARED_MODEL = SHARED / "models" / "yolo11n-pose.onnx"


def shared_bvh_files() -> list[Path]:
    """Every BVH file of the shared corpus (empty when ../shared is absent)."""
    return sorted(SHARED_BVH.glob("*/*.bvh")) if SHARED_BVH.is_dir() else []


def require(path: Path) -> Path:
    """Skip the calling test, saying why, when a file of ../shared is absent."""
    if not path.exists():
        pytest.skip(f"{path} is absent (the shared test material lives in ../shared beside the project)")
    return path


@pytest.fixture
def cli(capsys):
    """Run the monocap CLI in-process: returns (exit code, stdout, stderr)."""
    from monocap.cli import main

    def run(*args: str) -> tuple[int, str, str]:
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


@pytest.fixture(autouse=True)
def _no_internet(monkeypatch):
    """No test reaches the internet: a download from anywhere but this machine fails as it does offline (tests of
    the download path serve their files from a local HTTP server)."""
    import urllib.error
    import urllib.parse
    import urllib.request

    real = urllib.request.urlopen

    def local_only(request, *args, **kwargs):
        url = request.full_url if isinstance(request, urllib.request.Request) else str(request)
        if urllib.parse.urlsplit(url).hostname not in ("127.0.0.1", "localhost", "::1"):
            raise urllib.error.URLError(f"tests do not reach the internet ({url})")
        return real(request, *args, **kwargs)

    monkeypatch.setattr(urllib.request, "urlopen", local_only)
