"""A batch from start to end: the plan's clips through the engine, the summary kept up to date, one progress bar.

`run_batch` writes ``summary.csv`` / ``summary.json`` before the first clip (every clip ``pending``, or ``skipped``
when ``--resume`` found it complete) and again as each clip finishes, prints each failure as it happens (above the
bar), and returns the counts; Ctrl-C stops the workers, removes what the clips in flight left half-written, writes
the summary (those clips ``interrupted``) and raises `errors.Interrupted` with what was kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

from ..errors import EXIT_INTERNAL, EXIT_OK, EXIT_USER, Interrupted
from ..progress import BatchBar, batch_bar
from ..summaries import plural
from .engine import EngineSettings, run_clips
from .plan import Clip, Plan, remove_empty_folders, remove_partial
from .summary import Summary
from .worker import ClipResult, WorkerInfo


@dataclass(frozen=True)
class BatchOutcome:
    """How a batch ended: clips ``done``, ``failed`` (``user_failed`` of them by their input), ``skipped``
    (complete from an earlier run), the frames fitted, the seconds it took and the summary's rows."""

    done: int
    failed: int
    user_failed: int
    skipped: int
    frames: int
    seconds: float
    rows: tuple[dict[str, Any], ...]

    @property
    def exit_code(self) -> int:
        """0 when every clip is complete; 2 when some failed, each by its input (a corrupt video, nobody in view);
        1 when any failed otherwise (an internal failure, a worker that died twice)."""
        if not self.failed:
            return EXIT_OK
        return EXIT_USER if self.user_failed == self.failed else EXIT_INTERNAL


class _Record:
    """The engine's events, into the summary, the bar and the notes."""

    def __init__(self, summary: Summary, bar: BatchBar) -> None:
        self.summary, self.bar = summary, bar
        self.info: dict[str, Any] = {}

    def started(self, workers: int, cluster: dict[str, Any]) -> None:
        self.info = {"workers": workers, "ray": cluster}
        if cluster.get("local") and any(not str(n["address"]).startswith("127.") for n in cluster["nodes"]):
            self.note(
                "monocap: warning: the local Ray instance is not on 127.0.0.1 only (Ray was imported in this process "
                "before monocap batch could ask for its local mode)"
            )
        self.summary.write(**self.info)

    def ready(self, worker: WorkerInfo) -> None:
        self.info.setdefault("worker_processes", []).append(vars(worker))

    def finished(self, clip: Clip, result: ClipResult, attempts: int, overhead_s: float) -> None:
        self.summary.finished(clip, result, attempts, overhead_s)
        for text in result.warnings:
            self.note(f"monocap: warning: {clip.input}: {text}")
        if not result.ok:
            self.note(f"failed: {clip.input}: {result.error}")
        self.bar.advance(result.frames or 0)
        self.summary.write()

    def lost(self, clip: Clip, attempts: int, error: str, again: bool) -> None:
        if again:
            self.note(f"{clip.input}: {error}; converting it again")
            return
        self.summary.lost(clip, attempts, error)
        self.note(f"failed: {clip.input}: {error}")
        self.bar.advance(0)
        self.summary.write()

    def interrupted(self, clip: Clip, attempts: int) -> None:
        self.summary.interrupted(clip, attempts)

    def note(self, text: str) -> None:
        self.bar.note(text)


def run_batch(
    plan: Plan,
    settings: EngineSettings,
    options: Mapping[str, Any],
    bars: Callable[[int], AbstractContextManager[BatchBar]] = batch_bar,
) -> BatchOutcome:
    """Run ``plan`` (see the module docstring); ``options`` are recorded in summary.json."""
    outdir = plan.outdir
    summary = Summary(outdir, plan.clips, options)
    for clip, sidecar in plan.skipped:
        summary.skipped(clip, sidecar)
    t0 = time.perf_counter()
    summary.write()
    with bars(len(plan.to_run)) as bar:
        record = _Record(summary, bar)
        try:
            run_clips(plan.to_run, settings, record, remove_partial)
        except KeyboardInterrupt:
            summary.write(finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **record.info)
            remove_empty_folders(plan.new_folders)
            kept = summary.count("done")
            raise Interrupted(
                f"interrupted; {plural(kept, 'clip')} converted in this run kept, "
                f"{plural(summary.count('interrupted') + summary.count('pending'), 'clip')} not converted (none "
                f"half-written); {outdir / 'summary.csv'} says which; rerun with --resume to convert the rest"
            ) from None
    summary.write(finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **record.info)
    remove_empty_folders(plan.new_folders)
    failed = summary.failures()
    frames = sum(row["frames"] or 0 for row in summary.rows if row["status"] == "done")
    return BatchOutcome(
        done=summary.count("done"),
        failed=len(failed),
        user_failed=sum(bool(row.get("user_error")) for row in failed),
        skipped=summary.count("skipped"),
        frames=frames,
        seconds=time.perf_counter() - t0,
        rows=tuple(dict(row) for row in summary.rows),
    )
