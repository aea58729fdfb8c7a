"""Progress bars for long work: frames done, frames/s and ETA, on stderr (rich).

Library code never prints: it takes an optional ``progress`` callback ``(frames_done_increment: int) -> None``.
The CLI makes one with `progress_bar` and passes it down. Bars are hidden when stderr is not a terminal unless
``MONOCAP_PROGRESS=1`` (so logs and tests stay clean); a final one-line summary is printed either way.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

ProgressCallback = Callable[[int], None]


class _RateColumn(ProgressColumn):
    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:6.1f} frames/s" if speed else "     - frames/s")


def _enabled() -> bool:
    flag = os.environ.get("MONOCAP_PROGRESS")
    if flag is not None:
        return flag not in ("0", "", "false", "no")
    return sys.stderr.isatty()


@contextlib.contextmanager
def progress_bar(description: str, total: int | None, *, unit: str = "frames") -> Iterator[ProgressCallback]:
    """A progress bar for ``total`` frames; yields the callback to advance it by a number of frames."""
    console = Console(stderr=True)
    start = time.perf_counter()
    done = 0
    bar = Progress(
        TextColumn("{task.description:>10}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        _RateColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        disable=not _enabled(),
    )
    with bar:
        task = bar.add_task(description, total=total)

        def advance(n: int = 1) -> None:
            nonlocal done
            done += n
            bar.advance(task, n)

        yield advance
    elapsed = time.perf_counter() - start
    rate = done / elapsed if elapsed > 0 else float("nan")
    console.print(f"{description}: {done} {unit} in {elapsed:.1f} s ({rate:.1f} {unit}/s)", highlight=False)
