"""A batch's record: ``OUTDIR/summary.csv`` and ``OUTDIR/summary.json``, one row per clip, rewritten (atomically)
as clips finish, so that the folder always says where the batch stands.

Columns (both files): ``input`` (as named), ``kind`` (``video`` / ``keypoints``), ``output`` (the BVH, relative to
OUTDIR), ``status`` (``done``; ``failed``; ``skipped``: complete from an earlier run, kept by ``--resume``;
``pending``: not converted yet; ``interrupted``: being converted when Ctrl-C stopped the batch), ``attempts``
(2 when the worker died and the clip ran again), ``frames``, ``seconds`` (the clip's time on its worker),
``rmse_px`` (reprojection RMSE, pixels), ``flagged_share`` (share of frames flagged, 0 to 1), ``focal_px`` (the
focal length used, pixels) and ``error`` (a failure's one-line message). summary.json adds per clip ``origin``,
``warnings``, ``worker`` (host, Ray node, process id), ``worker_rss_mb`` (the worker's memory after the clip),
``overhead_s`` (the engine's share of the clip's time: scheduling and transfer, the time from sending the clip to
receiving its result less the worker's own time) and ``traceback`` (internal failures), and at the top: the
version, the start and end times, the command's options, the Ray cluster (address, nodes), the number of workers
and each worker process as it started (``worker_processes``: a restarted worker appears again).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..outputs import atomic_output
from .plan import Clip
from .worker import ClipResult

FIELDS = (
    "input",
    "kind",
    "output",
    "status",
    "attempts",
    "frames",
    "seconds",
    "rmse_px",
    "flagged_share",
    "focal_px",
    "error",
)
STATUSES = ("done", "failed", "skipped", "pending", "interrupted")


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _rounded(value: Any, digits: int) -> Any:
    return None if value is None else round(float(value), digits)


class Summary:
    """The rows of a batch (one per clip, in the batch's order) and the files they are written to."""

    def __init__(self, outdir: Path, clips: Sequence[Clip], options: Mapping[str, Any]) -> None:
        self.outdir = outdir
        self.meta: dict[str, Any] = {"monocap_version": __version__, "started": _now(), "options": dict(options)}
        self.rows: list[dict[str, Any]] = [
            {
                "input": c.input,
                "kind": c.kind,
                "output": c.output,
                "status": "pending",
                "attempts": 0,
                "frames": None,
                "seconds": None,
                "rmse_px": None,
                "flagged_share": None,
                "focal_px": None,
                "error": "",
                "origin": c.origin,
            }
            for c in clips
        ]

    def skipped(self, clip: Clip, sidecar: Mapping[str, Any]) -> None:
        """``clip`` was complete from an earlier run: its figures from its sidecar."""
        self.rows[clip.index].update(
            status="skipped",
            frames=sidecar.get("frames"),
            rmse_px=_rounded(sidecar.get("rmse_px"), 4),
            flagged_share=_rounded(sidecar.get("flagged_share"), 4),
            focal_px=_rounded(sidecar.get("focal_px"), 2),
        )

    def finished(self, clip: Clip, result: ClipResult, attempts: int, overhead_s: float) -> None:
        """``clip`` came back from its worker (converted, or failed with its message)."""
        row = self.rows[clip.index]
        row.update(
            status="done" if result.ok else "failed",
            attempts=attempts,
            frames=result.frames,
            seconds=_rounded(result.seconds, 3),
            rmse_px=_rounded(result.rmse_px, 4),
            flagged_share=_rounded(result.flagged_share, 4),
            focal_px=_rounded(result.focal_px, 2),
            error=result.error,
            warnings=list(result.warnings),
            worker=None if result.worker is None else vars(result.worker),
            worker_rss_mb=_rounded(result.rss_mb, 1),
            overhead_s=round(overhead_s, 4),
        )
        row["user_error"] = result.user_error if not result.ok else None
        if result.detail:
            row["traceback"] = result.detail

    def lost(self, clip: Clip, attempts: int, error: str) -> None:
        """``clip`` failed because its worker died on every attempt."""
        self.rows[clip.index].update(status="failed", attempts=attempts, error=error, user_error=False)

    def interrupted(self, clip: Clip, attempts: int) -> None:
        """``clip`` was being converted when the batch was stopped."""
        self.rows[clip.index].update(status="interrupted", attempts=attempts)

    def count(self, status: str) -> int:
        return sum(row["status"] == status for row in self.rows)

    def failures(self) -> list[dict[str, Any]]:
        return [row for row in self.rows if row["status"] == "failed"]

    def write(self, **meta: Any) -> None:
        """Write both files (each to a temporary file renamed when complete); ``meta`` is added to the JSON's top."""
        self.meta.update(meta)
        self.meta["updated"] = _now()
        self.meta["counts"] = {status: self.count(status) for status in STATUSES}
        with atomic_output(self.outdir / "summary.csv") as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(FIELDS)
            for row in self.rows:
                writer.writerow(["" if row.get(k) is None else row.get(k) for k in FIELDS])
        with atomic_output(self.outdir / "summary.json") as tmp, open(tmp, "w", encoding="utf-8") as f:
            json.dump({**self.meta, "clips": self.rows}, f, indent=1, allow_nan=False)
            f.write("\n")
