"""The worker of a batch: one Ray actor per worker process, converting one clip at a time.

A worker imports the fit's dependencies once, when it starts (`solver.warm_up`), and keeps what the clips load: the
pose models (by what ``--model`` resolved to, its type, detector and threads) and the solver's compiled programs
(kept by `solver` within the process, loaded from the shared cache under ``$MONOCAP_CACHE_DIR`` on first use), so
only its first clip of a kind pays for them. A clip runs exactly as `monocap video` (or `monocap fit`) runs it:
`video_job.run_video` or `fit_job.run_fit`, writing its outputs through temporary files renamed when complete.

A clip's failure stays the clip's: a bad input (any of the packages' user errors) or an internal failure comes back
as a failed `ClipResult` with its one-line message, and the worker goes on to the next clip. This module does not
import Ray: the driver (`engine`) makes the class an actor.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import user_errors
from .plan import Clip


@dataclass(frozen=True)
class WorkerInfo:
    """Where a worker runs: ``host`` (name), ``node`` (the Ray node's address), ``node_id`` (Ray's id of the node:
    several nodes may share an address), ``pid`` (its process)."""

    host: str
    node: str
    node_id: str
    pid: int


@dataclass(frozen=True)
class ClipResult:
    """What a worker made of one clip.

    Attributes:
        index: the clip's `plan.Clip.index`.
        ok: whether every output was written.
        frames: frames fitted (None when it failed before the fit).
        seconds: wall time of the clip on the worker, from receiving it to its last output renamed.
        rmse_px: the fit's reprojection RMSE in pixels; flagged_share: share of frames flagged (0 to 1);
            focal_px: the focal length used, in pixels (each None when it failed).
        error: the one-line message of a failure ("" when ok).
        user_error: whether the failure was the input's (a corrupt video, nobody in view: exit code 2) rather than
            an internal one (exit code 1).
        warnings: one-line warnings (frames that failed to decode).
        worker: where it ran.
        rss_mb: the worker's resident memory after the clip, in MB (None where the system does not say).
        detail: for an internal failure, the traceback (kept in summary.json only).
    """

    index: int
    ok: bool
    frames: int | None = None
    seconds: float = 0.0
    rmse_px: float | None = None
    flagged_share: float | None = None
    focal_px: float | None = None
    error: str = ""
    user_error: bool = False
    warnings: tuple[str, ...] = ()
    worker: WorkerInfo | None = None
    rss_mb: float | None = None
    detail: str = ""


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) as one space, as the CLI prints errors."""
    return " ".join(str(text).split())


def resident_mb() -> float | None:
    """This process's resident memory (VmRSS) in MB, or None where ``/proc`` does not say."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


class BatchWorker:
    """A batch's worker (made a Ray actor by `engine`): ``convert`` one clip at a time."""

    def __init__(self, env: Mapping[str, str]) -> None:
        """``env``: environment settings for this process (the solver's CPU device count, the cache folder), set
        before JAX starts."""
        os.environ.update(env)
        import solver

        solver.warm_up()  # JAX, optimistix, SciPy: once per worker
        self._models: dict[tuple, Any] = {}
        self._info = WorkerInfo(socket.gethostname(), *_node(), os.getpid())

    def ready(self) -> WorkerInfo:
        """Where this worker runs (returns once it has started)."""
        return self._info

    def _load_model(self, choice: Any, *, model_type: str | None, detector: str | None, threads: int | None) -> Any:
        from ..model_choice import load_pose_model

        key = (choice.spec, model_type, detector, threads)
        if key not in self._models:
            self._models[key] = load_pose_model(choice, model_type=model_type, detector=detector, threads=threads)
        return self._models[key]

    def convert(self, clip: Clip) -> ClipResult:
        """Convert ``clip`` (its outputs written, or none of them); never raises for the clip's own failure."""
        from ..fit_job import run_fit
        from ..video_job import VideoJob, run_video

        t0 = time.perf_counter()
        warnings: list[str] = []
        try:
            if isinstance(clip.job, VideoJob):
                outcome: Any = run_video(clip.job, warn=warnings.append, load_model=self._load_model)
            else:
                outcome = run_fit(clip.job)
        except user_errors() as err:
            return self._failed(clip, _as_named(clip, str(err)), t0, warnings, user=True)
        except Exception as err:
            text = _as_named(clip, f"internal failure ({type(err).__name__}: {err}); please report it")
            return self._failed(clip, text, t0, warnings, user=False, detail=traceback.format_exc())
        d = outcome.result.diagnostics
        return ClipResult(
            index=clip.index,
            ok=True,
            frames=int(outcome.result.motion.num_frames),
            seconds=time.perf_counter() - t0,
            rmse_px=_number(d.rmse_px),
            flagged_share=_number(d.flagged_share),
            focal_px=_number(d.focal_px),
            warnings=tuple(_as_named(clip, w) for w in warnings),
            worker=self._info,
            rss_mb=resident_mb(),
        )

    def _failed(
        self, clip: Clip, error: str, t0: float, warnings: list[str], *, user: bool, detail: str = ""
    ) -> ClipResult:
        return ClipResult(
            index=clip.index,
            ok=False,
            seconds=time.perf_counter() - t0,
            error=error,
            user_error=user,
            warnings=tuple(_as_named(clip, w) for w in warnings),
            worker=self._info,
            rss_mb=resident_mb(),
            detail=detail,
        )


def _as_named(clip: Clip, text: str) -> str:
    """A message about ``clip`` on one line, naming its input as the user did (the job's path is absolute)."""
    return one_line(text.replace(str(clip.job.input), clip.input))


def _number(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if number == number and abs(number) != float("inf") else None


def _node() -> tuple[str, str]:
    """The Ray node's address and id ("" outside Ray)."""
    try:
        import ray

        return str(ray.util.get_node_ip_address()), str(ray.get_runtime_context().get_node_id())
    except Exception:  # not inside Ray (the worker called directly)
        return "", ""
