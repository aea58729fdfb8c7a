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
