"""Progress bars for long work: frames done, frames/s and ETA, on stderr (rich).

Library code never prints: it takes an optional ``progress`` callback ``(frames_done_increment: int) -> None``.
The CLI makes one with `progress_bar` and passes it down. Bars are hidden when stderr is not a terminal unless
``MONOCAP_PROGRESS=1`` (so logs and tests stay clean); a final one-line summary is printed either way.
`download_bar` is the same for a download (bytes, MB/s), whose callback is ``(bytes_so_far, total_or_None)``.
The pipelines take a `Bars` factory (`progress_bar` is one; `quiet_bars` draws nothing).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager

from rich.console import Console
from rich.progress import (
    BarColumn,
    DownloadColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
    TransferSpeedColumn,
)
from rich.text import Text

ProgressCallback = Callable[[int], None]
DownloadCallback = Callable[[int, int | None], None]
# a factory of bars, as the pipelines take one: ``bars(description, total)`` -> a context manager of the callback
Bars = Callable[[str, "int | None"], AbstractContextManager[ProgressCallback]]


@contextlib.contextmanager
def quiet_bars(description: str, total: int | None) -> Iterator[ProgressCallback]:
    """A `Bars` factory that shows nothing."""
    yield lambda n=1: None


class _RateColumn(ProgressColumn):
    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:6.1f} frames/s" if speed else "     - frames/s")


def _enabled() -> bool:
    flag = os.environ.get("MONOCAP_PROGRESS")
    if flag is not None:
        return flag not in ("0", "", "false", "no")
    return sys.stderr.isatty()


def _counting_bar(console: Console, unit: str, rate: ProgressColumn) -> Progress:
    """A bar of things counted: description, bar, ``done/total unit``, ``rate``, elapsed time, ETA; hidden unless
    `_enabled`."""
    return Progress(
        TextColumn("{task.description:>10}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        rate,
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        disable=not _enabled(),
    )


@contextlib.contextmanager
def progress_bar(description: str, total: int | None, *, unit: str = "frames") -> Iterator[ProgressCallback]:
    """A progress bar for ``total`` frames; yields the callback to advance it by a number of frames."""
    console = Console(stderr=True)
    start = time.perf_counter()
    done = 0
    bar = _counting_bar(console, unit, _RateColumn())
    with bar:
        task = bar.add_task(description, total=total)

        def advance(n: int = 1) -> None:
            nonlocal done
            done += n
            bar.advance(task, n)

        yield advance
    elapsed = time.perf_counter() - start
    rate = done / elapsed if elapsed > 0 else float("nan")
    count = f"{done} {unit.removesuffix('s')}" if done == 1 else f"{done} {unit}"
    console.print(f"{description}: {count} in {elapsed:.1f} s ({rate:.1f} {unit}/s)", highlight=False)


class _Download:
    """The state of one `download_bar`: started on the first callback."""

    def __init__(self, bar: Progress, console: Console, description: str, note: str) -> None:
        self.bar, self.console, self.description, self.note = bar, console, description, note
        self.task: TaskID | None = None
        self.start = time.perf_counter()
        self.first = self.done = 0

    def __call__(self, done: int, total: int | None) -> None:
        if self.task is None:
            line = f"{self.description}{': ' + self.note if self.note else ''}"
            self.console.print(line, highlight=False, soft_wrap=True)
            self.bar.start()
            self.task = self.bar.add_task(self.description, total=total)
            self.start, self.first = time.perf_counter(), done
        self.bar.update(self.task, completed=done, total=total)
        self.done = done


@contextlib.contextmanager
def download_bar(description: str, note: str = "") -> Iterator[DownloadCallback]:
    """A progress bar for one download; yields the ``(bytes_so_far, total_or_None)`` callback. Nothing is shown
    unless the callback is called (not for a file already in the cache): then a first line (``description`` and
    ``note``, e.g. where from and to), the bar, and a summary line at the end."""
    console = Console(stderr=True)
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        DownloadColumn(),
        TransferSpeedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        disable=not _enabled(),
    )
    state = _Download(bar, console, description, note)
    try:
        yield state
    finally:
        if state.task is not None:
            bar.stop()
    if state.task is not None:
        elapsed = time.perf_counter() - state.start
        got = (state.done - state.first) / 1e6
        console.print(f"{description}: {got:.1f} MB in {elapsed:.1f} s", highlight=False)


class _FramesRateColumn(ProgressColumn):
    """Frames per second over the whole of a batch's bar (its ``frames`` field over the elapsed time)."""

    def render(self, task: Task) -> Text:
        elapsed = task.elapsed or 0.0
        frames = task.fields.get("frames", 0)
        return Text(f"{frames / elapsed:6.1f} frames/s" if elapsed > 0 and frames else "     - frames/s")


class BatchBar:
    """The callbacks of a `batch_bar`: ``advance(frames)`` when a clip is done (converted, failed or skipped, with
    the frames it fitted), ``note(text)`` for a line above the bar (a failure as it happens)."""

    def __init__(self, bar: Progress, task: TaskID, console: Console) -> None:
        self._bar, self._task, self._console = bar, task, console
        self.frames = 0
        self.clips = 0

    def advance(self, frames: int = 0) -> None:
        self.frames += frames
        self.clips += 1
        self._bar.update(self._task, advance=1, frames=self.frames)

    def note(self, text: str) -> None:
        self._console.print(text, highlight=False, markup=False, soft_wrap=True)


@contextlib.contextmanager
def batch_bar(total: int, description: str = "batch") -> Iterator[BatchBar]:
    """One bar for a whole batch of ``total`` clips: clips done, frames/s over the batch, elapsed time and ETA (by
    the clips' rate); notes print above it. Hidden as `progress_bar` is; the notes are printed either way."""
    console = Console(stderr=True)
    bar = _counting_bar(console, "clips", _FramesRateColumn())
    with bar:
        task = bar.add_task(description, total=total, frames=0)
        yield BatchBar(bar, task, console)
