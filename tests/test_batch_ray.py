"""`monocap batch` on real Ray: a cluster started here (a head and a second node, each on 127.0.0.1 with one CPU),
synthetic renders (160x120, 24 frames) with a corrupt file and a clip with nobody in it among them, one worker
killed halfway through a clip; then ``--resume``; then Ctrl-C on a local instance.

Known answers: each good clip's BVH is byte for byte what `monocap video` (or `monocap fit`) writes for it alone;
the corrupt file and the empty clip fail with `monocap video`'s own one-line errors; the killed clip is converted
again and is right; ``--resume`` converts exactly the clip whose output was deleted (and the failed ones) and
leaves every other file untouched. The batch runs as the real command (a subprocess), its workers in Ray's own
worker processes. The references are made first, in this process, so that the workers load the compiled solver
from the persistent cache (as a batch on a warm machine does) instead of compiling it four times over.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("ray") is None:  # imported by the cluster fixture, once Ray's loopback mode is asked for
    pytest.skip("monocap batch needs Ray (pip install 'monocap[cluster]')", allow_module_level=True)
cv2 = pytest.importorskip("cv2")

FRAMES = 24
SIZE = "160x120"
MOTIONS = ("walk", "squat", "arm_raises")
LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
CONVERTING = "ray::BatchWorker.convert"  # the title Ray gives a worker process while it runs that method


def _run_cli(*args) -> tuple[int, str, str]:
    import contextlib
    import io

    from monocap.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def _processes(title: str, parents: set[int] | None = None) -> list[int]:
    """Processes whose title starts with ``title`` (children of ``parents`` only, when given)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            name = (entry / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if name.startswith(title) and (parents is None or parent in parents):
            found.append(int(entry.name))
    return found


def _batch(*args, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "monocap", "batch", *map(str, args)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _hidden(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*")]


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> Path:
    """``caps/``: three renders (``<motion>/video.mp4`` with ``keypoints.csv``), ``bad.mp4`` (the first 20 kB of a
    render: cut short), ``empty.mp4`` (frames with nobody in them) and ``takes.csv``, a manifest that gives the
    empty clip ``--model markers`` (it carries no render tag)."""
    root = tmp_path_factory.mktemp("batch")
    caps = root / "caps"
    for motion in MOTIONS:
        code, _, err = _run_cli("synth", "--motion", motion, "-o", caps / motion, "--frames", FRAMES, "--size", SIZE)
        assert code == 0, err
    (caps / "bad.mp4").write_bytes((caps / "walk" / "video.mp4").read_bytes()[:20000])
    writer = cv2.VideoWriter(str(caps / "empty.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (160, 120))
    for _ in range(FRAMES):
        writer.write(np.full((120, 160, 3), 40, np.uint8))
    writer.release()
    (caps / "takes.csv").write_text("input,model\nempty.mp4,markers\n")
    return root


@pytest.fixture(scope="module")
def references(clips) -> dict[str, bytes]:
    """What `monocap video` / `monocap fit` write for each good clip alone, by the batch's output name."""
    ref = clips / "ref"
    out = {}
    for motion in MOTIONS:
        code, _, err = _run_cli("video", clips / "caps" / motion / "video.mp4", "-o", ref / f"{motion}.bvh")
        assert code == 0, err
        out[f"{motion}/video.bvh"] = (ref / f"{motion}.bvh").read_bytes()
    code, _, err = _run_cli("fit", clips / "caps" / "walk" / "keypoints.csv", "-o", ref / "walk_keypoints.bvh")
    assert code == 0, err
    out["walk/keypoints.bvh"] = (ref / "walk_keypoints.bvh").read_bytes()
    return out


@pytest.fixture(scope="module")
def cluster():
    """A Ray cluster of two nodes on 127.0.0.1 (one CPU each), started for these tests and stopped after; started
    first, before this process starts JAX (Ray forks while it starts a node, which JAX warns against)."""
    saved = os.environ.get(LOCAL_ONLY_ENV)
    os.environ[LOCAL_ONLY_ENV] = "0"  # Ray's loopback mode (read when Ray is imported): the nodes on 127.0.0.1
    try:
        assert "ray" not in sys.modules, "Ray was imported before this module could ask for its loopback mode"
        from ray.cluster_utils import Cluster

        store = 96 * 1024**2  # each node's object store: only clip records pass through it
        cluster = Cluster(
            initialize_head=True,
            head_node_args={"num_cpus": 1, "include_dashboard": False, "object_store_memory": store},
        )
        cluster.add_node(num_cpus=1, object_store_memory=store)
    finally:
        if saved is None:
            os.environ.pop(LOCAL_ONLY_ENV)
        else:
            os.environ[LOCAL_ONLY_ENV] = saved
    raylets = {p.process.pid for node in cluster.list_all_nodes() for p in node.all_processes["raylet"]}
    yield cluster.address, raylets
    cluster.shutdown()


INPUTS = ("caps/walk/video.mp4", "caps/squat/video.mp4", "caps/arm_raises/video.mp4", "caps/walk/keypoints.csv")
EXTRA = ("caps/bad.mp4", "caps/takes.csv")


@pytest.fixture(scope="module")
def first_run(cluster, clips, references):
    """The batch on the cluster with two workers; one worker is killed (SIGKILL) while it converts a clip."""
    address, raylets = cluster
    proc = _batch(*INPUTS, *EXTRA, "-o", "out", "--address", address, "--workers", 2, cwd=clips)
    killed = None
    deadline = time.monotonic() + 240
    while killed is None and proc.poll() is None and time.monotonic() < deadline:
        busy = _processes(CONVERTING, raylets)
        if busy:
            killed = busy[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out, err, killed, json.loads((clips / "out" / "summary.json").read_text())


def _rows(summary: dict) -> dict[str, dict]:
    return {row["input"]: row for row in summary["clips"]}


def test_the_good_clips_are_what_monocap_video_writes_for_each_alone(clips, first_run, references) -> None:
    _code, out, _err, killed, summary = first_run
    assert killed is not None, "no worker was seen converting a clip"
    rows = _rows(summary)
    for name, expected in references.items():
        assert (clips / "out" / name).read_bytes() == expected, name
        sidecar = json.loads((clips / "out" / name).with_suffix(".fit.json").read_text())
        row = next(r for r in rows.values() if r["output"] == name)
        assert row["status"] == "done" and row["frames"] == FRAMES == sidecar["frames"]
        assert row["rmse_px"] == round(sidecar["rmse_px"], 4) and row["focal_px"] == round(sidecar["focal_px"], 2)
        assert 0.0 <= row["flagged_share"] <= 1.0 and row["seconds"] > 0 and row["error"] == ""
    assert "batch: 4 of 6 clips converted, 2 failed, 0 skipped" in out


def test_the_corrupt_and_the_empty_clip_fail_alone_with_their_one_line_errors(clips, first_run) -> None:
    code, _out, err, _killed, summary = first_run
    assert code == 2  # every failure is the input's
    rows = _rows(summary)
    bad, empty = rows["caps/bad.mp4"], rows["caps/empty.mp4"]
    assert bad["status"] == empty["status"] == "failed"
    assert bad["error"].startswith("caps/bad.mp4: not a video OpenCV/FFmpeg can read")
    assert empty["error"].startswith("no person found in caps/empty.mp4")
    assert bad["user_error"] and empty["user_error"]
    for row in (bad, empty):
        assert f"failed: {row['input']}: {row['error']}" in err.splitlines()  # told as it happened
    assert err.strip().splitlines()[-1] == (
        f"monocap: error: 2 of 6 clips failed: caps/bad.mp4, caps/empty.mp4 (see {clips / 'out' / 'summary.csv'})"
    )
    assert not (clips / "out" / "bad.bvh").exists() and not (clips / "out" / "empty.bvh").exists()
    with open(clips / "out" / "summary.csv", encoding="utf-8") as f:
        header, *lines = f.read().splitlines()
    assert header == "input,kind,output,status,attempts,frames,seconds,rmse_px,flagged_share,focal_px,error"
    assert len(lines) == 6 and lines[0].startswith("caps/walk/video.mp4,video,walk/video.bvh,done,")


def test_the_clip_whose_worker_was_killed_ran_again_and_nothing_half_written_is_left(clips, first_run) -> None:
    _code, _out, err, killed, summary = first_run
    rows = _rows(summary)
    again = [row for row in rows.values() if row["attempts"] == 2]
    assert len(again) == 1, [(r["input"], r["attempts"]) for r in rows.values()]
    assert f"{again[0]['input']}: the worker converting it died once" in err
    assert all(row["attempts"] == 1 for row in rows.values() if row is not again[0])
    assert again[0]["worker"]["pid"] != killed  # the second attempt ran in another process
    assert _hidden(clips / "out") == []  # no temporary file of the killed attempt


def test_the_cluster_is_two_nodes_on_loopback_and_both_worked(first_run) -> None:
    *_, summary = first_run
    nodes = summary["ray"]["nodes"]
    assert len(nodes) == 2 and {n["address"] for n in nodes} == {"127.0.0.1"} and not summary["ray"]["local"]
    assert summary["workers"] == 2
    started = summary["worker_processes"]  # each worker as it started (the killed one again if it restarted in time)
    assert len({w["node_id"] for w in started}) == 2 and len({w["pid"] for w in started}) == len(started) >= 2


def test_resume_converts_only_what_is_missing(clips, cluster, first_run, references) -> None:
    out = clips / "out"
    (out / "squat" / "video.bvh").unlink()
    kept = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and not p.name.startswith("summary")}
    address, _ = cluster
    proc = _batch(*INPUTS, *EXTRA, "-o", "out", "--address", address, "--resume", cwd=clips)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 2, stderr
    rows = _rows(json.loads((out / "summary.json").read_text()))
    status = {name: row["status"] for name, row in rows.items()}
    assert status == {
        "caps/walk/video.mp4": "skipped",
        "caps/squat/video.mp4": "done",
        "caps/arm_raises/video.mp4": "skipped",
        "caps/walk/keypoints.csv": "skipped",
        "caps/bad.mp4": "failed",
        "caps/empty.mp4": "failed",
    }
    assert (out / "squat" / "video.bvh").read_bytes() == references["squat/video.bvh"]
    assert rows["caps/walk/video.mp4"]["frames"] == FRAMES  # a skipped clip's figures come from its sidecar
    for path, mtime in kept.items():
        if path.parent.name != "squat":  # squat's sidecar and actor profile are written again with its BVH
            assert path.stat().st_mtime_ns == mtime, path
    assert "batch: 1 of 6 clips converted, 2 failed, 3 skipped" in stdout


def test_ctrl_c_stops_a_local_batch_cleanly(clips, references) -> None:
    """No --address: a local Ray instance (loopback only); Ctrl-C while a clip is being converted."""
    proc = _batch("caps", "-o", "out_local", "--workers", 2, cwd=clips)
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline and not _processes(CONVERTING):
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _out, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 20
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("monocap: error: interrupted;") and "--resume" in last
    summary = json.loads((clips / "out_local" / "summary.json").read_text())
    assert summary["ray"]["local"] and {n["address"] for n in summary["ray"]["nodes"]} == {"127.0.0.1"}
    statuses = [row["status"] for row in summary["clips"]]
    assert "interrupted" in statuses and "pending" in statuses
    assert _hidden(clips / "out_local") == []
    for row in summary["clips"]:
        if row["status"] in ("interrupted", "pending"):
            assert not (clips / "out_local" / row["output"]).exists()
    time.sleep(2)
    assert _processes("ray::BatchWorker") == []  # the local instance's workers are gone
