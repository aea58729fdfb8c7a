"""Running a batch's clips on Ray: one actor per worker (`worker.BatchWorker`), one clip at a time each.

Without an address, Ray starts a local instance on this machine, loopback only: Ray's own local mode (its default on
macOS and Windows, ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), in which every Ray server listens on 127.0.0.1 and
nothing is reachable from other machines. With ``--address auto|HOST:PORT`` the batch joins a running cluster
(`ray start`); its workers run wherever Ray places them, reading the inputs and writing the outputs at the same
paths (a shared folder), and this process only schedules. A cluster on this machine's loopback (``127.0.0.1:PORT``,
started in that local mode) is joined in the same mode.

Scheduling: each worker is sent its next clip when it returns the last (`ray.wait` over the clips in flight), so
long and short clips spread evenly. A worker that dies (its process killed, out of memory, its node lost) is
restarted by Ray (``max_restarts``) and the clip it held is sent once more, to whichever worker is free first; a
clip whose worker dies on both attempts fails with that message. A clip that fails by itself (a corrupt video,
nobody in view) is not retried: its worker reports the failure and goes on. Ctrl-C kills the workers, waits for the
clips in flight to stop, and removes what they left half-written.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from ..errors import MonocapError
from .plan import Clip
from .worker import BatchWorker, ClipResult, WorkerInfo, one_line

LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray's local mode, every server on 127.0.0.1
MAX_RESTARTS = 3  # times Ray restarts one worker that died
ATTEMPTS = 2  # a clip whose worker died is converted once more
OBJECT_STORE_BYTES = 128 * 1024**2  # a local instance's object store: only clip records and results pass through it
STOP_WAIT_S = 10.0  # after Ctrl-C, how long to wait for the killed workers' clips to stop
SLOW_START_S = 120.0  # say so when no worker has started after this long (a cluster without free CPUs)


@dataclass(frozen=True)
class EngineSettings:
    """How to run a batch on Ray.

    Attributes:
        address: a running cluster to join (``auto`` or ``HOST:PORT``); None: start a local instance (loopback).
        workers: how many workers (actors); None: one per CPU (this machine's, or the cluster's).
        cpus_per_worker: the CPUs Ray reserves for each worker; the solver and the pose model use as many threads.
    """

    address: str | None = None
    workers: int | None = None
    cpus_per_worker: int = 1


class Events(Protocol):
    """What the engine tells its caller as the batch goes."""

    def started(self, workers: int, cluster: dict[str, Any]) -> None: ...

    def ready(self, worker: WorkerInfo) -> None: ...

    def finished(self, clip: Clip, result: ClipResult, attempts: int, overhead_s: float) -> None: ...

    def lost(self, clip: Clip, attempts: int, error: str, again: bool) -> None: ...

    def interrupted(self, clip: Clip, attempts: int) -> None: ...

    def note(self, text: str) -> None: ...


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _import_ray(local: bool) -> Any:
    """Ray, imported; for a local instance with Ray's local (loopback) mode asked for first (Ray reads it once, on
    import; the environment is left as it was)."""
    saved = os.environ.get(LOCAL_ONLY_ENV)
    if local:
        os.environ[LOCAL_ONLY_ENV] = "0"
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report sent from a user's batch
    try:
        import ray
    except ImportError:
        raise MonocapError(
            "monocap batch runs on Ray, which is not installed; install it with: pip install 'monocap[cluster]'"
        ) from None
    finally:
        if saved is None:
            os.environ.pop(LOCAL_ONLY_ENV, None)
        else:
            os.environ[LOCAL_ONLY_ENV] = saved
    return ray


def _check_reachable(address: str) -> None:
    """MonocapError at once when ``HOST:PORT`` does not answer (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise MonocapError(f"--address {address}: expected auto or HOST:PORT (the head node's, from ray start --head)")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5.0).close()
    except OSError as err:
        raise MonocapError(
            f"--address {address}: no Ray head answers there ({err.strerror or err}); start one with "
            "ray start --head, or leave --address out to run on this machine"
        ) from None


def _is_loopback(address: str | None) -> bool:
    """Whether ``HOST:PORT`` names this machine's loopback (a cluster of this machine only, started in Ray's local
    mode: joined in the same mode, or Ray would look for it at this machine's network address instead)."""
    host = (address or "").rpartition(":")[0].strip("[]").lower()
    return host == "localhost" or host == "::1" or host.startswith("127.")


def worker_env(cpus: int) -> dict[str, str]:
    """The settings a worker process starts with: the solver's CPU devices (this process's
    ``MONOCAP_CPU_DEVICES``, else the worker's CPUs) and the compilation cache (``MONOCAP_CACHE_DIR``, when set
    here; a folder all nodes share lets the whole cluster compile once)."""
    env = {"MONOCAP_CPU_DEVICES": os.environ.get("MONOCAP_CPU_DEVICES") or str(cpus)}
    if os.environ.get("MONOCAP_CACHE_DIR"):
        env["MONOCAP_CACHE_DIR"] = os.path.abspath(os.environ["MONOCAP_CACHE_DIR"])
    return env


@contextlib.contextmanager
def ray_session(settings: EngineSettings, wanted: int) -> Iterator[tuple[Any, dict[str, Any]]]:
    """Ray started locally or joined (see the module docstring), and a description of the cluster (address,
    nodes); shut down (the local instance stopped, or this process's workers ended) on the way out."""
    local = settings.address is None
    if not local and settings.address != "auto":
        _check_reachable(settings.address)
    ray = _import_ray(local or _is_loopback(settings.address))
    common = {"log_to_driver": False, "logging_level": logging.WARNING, "namespace": "monocap-batch"}
    try:  # shut down on any way out, Ctrl-C while Ray starts included (a local instance would outlive this process)
        if local:
            cpus = max(_cores(), wanted * settings.cpus_per_worker)
            ray.init(  # "local": a new instance even where RAY_ADDRESS names a cluster (--address joins one)
                address="local",
                num_cpus=cpus,
                include_dashboard=False,
                object_store_memory=OBJECT_STORE_BYTES,
                **common,
            )
        else:
            ray.init(address=settings.address, **common)
    except ConnectionError as err:
        ray.shutdown()
        raise MonocapError(f"--address {settings.address}: cannot join a Ray cluster ({one_line(err)})") from None
    except BaseException:
        ray.shutdown()
        raise
    try:
        nodes = [
            {"address": n.get("NodeManagerAddress"), "cpus": n.get("Resources", {}).get("CPU", 0)}
            for n in ray.nodes()
            if n.get("Alive")
        ]
        address = ray.get_runtime_context().gcs_address
        yield ray, {"address": address, "local": local, "nodes": nodes}
    finally:
        ray.shutdown()


def worker_count(ray: Any, settings: EngineSettings, clips: int) -> int:
    """How many workers to start: ``--workers``, else one per CPU (at most one per clip, at least one)."""
    if settings.workers is not None:
        return max(1, min(settings.workers, clips))
    cpus = _cores() if settings.address is None else int(ray.cluster_resources().get("CPU", 1))
    return max(1, min(cpus // settings.cpus_per_worker, clips))


@dataclass
class _InFlight:
    actor: Any
    clip: Clip
    attempt: int
    sent: float


def run_clips(clips: Sequence[Clip], settings: EngineSettings, events: Events, cleanup: Any) -> None:
    """Convert ``clips`` on Ray (see the module docstring), telling ``events`` as each finishes;
    ``cleanup(clip)`` removes what an attempt that did not finish left behind. KeyboardInterrupt after the workers
    were stopped and cleaned up after."""
    if not clips:
        return
    with ray_session(settings, settings.workers or 1) as (ray, cluster):
        n = worker_count(ray, settings, len(clips))
        events.started(n, cluster)
        _schedule(ray, clips, settings, n, events, cleanup)


def _schedule(ray: Any, clips: Sequence[Clip], settings: EngineSettings, n: int, events: Events, cleanup: Any) -> None:
    from ray.exceptions import RayError, RayTaskError

    actor_class = ray.remote(BatchWorker).options(num_cpus=settings.cpus_per_worker, max_restarts=MAX_RESTARTS)
    env = worker_env(settings.cpus_per_worker)
    actors = [actor_class.remote(env) for _ in range(n)]
    starting = {actor.ready.remote(): actor for actor in actors}
    idle: list[Any] = []
    running: dict[Any, _InFlight] = {}
    queue = deque((clip, 1) for clip in clips)
    last_start_error = ""
    t0 = time.perf_counter()
    told_slow = False
    try:
        while queue or running:
            while idle and queue:
                actor = idle.pop()
                clip, attempt = queue.popleft()
                running[actor.convert.remote(clip)] = _InFlight(actor, clip, attempt, time.perf_counter())
            if not running and not starting:  # every worker is gone: what is left cannot run
                why = f"no worker could start ({last_start_error})" if last_start_error else "no worker is left"
                for clip, attempt in queue:
                    events.lost(clip, attempt - 1, why, again=False)
                return
            done, _ = ray.wait([*running, *starting], num_returns=1, timeout=1.0)
            if not done and not idle and not running and not told_slow and time.perf_counter() - t0 > SLOW_START_S:
                told_slow = True
                events.note(
                    f"no worker has started after {SLOW_START_S:.0f} s; the cluster has "
                    f"{ray.available_resources().get('CPU', 0):g} CPUs free for {n} workers"
                )
            for ref in done:
                if ref in starting:
                    actor = starting.pop(ref)
                    try:
                        events.ready(ray.get(ref))
                        idle.append(actor)
                    except RayError as err:  # could not start (or died again while starting): Ray gave up on it
                        last_start_error = _short(err)
                    continue
                job = running.pop(ref)
                try:
                    result = ray.get(ref)
                except RayTaskError as err:  # the worker's method itself raised: a bug, not the clip's input
                    result = ClipResult(job.clip.index, False, error=f"internal failure ({_short(err)})")
                except RayError as err:  # the worker died while converting the clip (Ray's other errors)
                    cleanup(job.clip)
                    again = job.attempt < ATTEMPTS
                    events.lost(job.clip, job.attempt, _died(err, job.attempt), again=again)
                    if again:
                        queue.appendleft((job.clip, job.attempt + 1))
                    starting[job.actor.ready.remote()] = job.actor  # back once Ray has restarted it
                    continue
                idle.append(job.actor)
                events.finished(job.clip, result, job.attempt, time.perf_counter() - job.sent - result.seconds)
    except KeyboardInterrupt:
        _stop(ray, actors, running, cleanup)
        for job in running.values():
            events.interrupted(job.clip, job.attempt)
        raise


def _stop(ray: Any, actors: Sequence[Any], running: dict[Any, _InFlight], cleanup: Any) -> None:
    """Kill every worker, wait (a while) for the clips in flight to end, then remove what they left."""
    for actor in actors:
        with contextlib.suppress(Exception):
            ray.kill(actor, no_restart=True)
    if running:
        with contextlib.suppress(Exception):
            ray.wait(list(running), num_returns=len(running), timeout=STOP_WAIT_S)
    for job in running.values():
        cleanup(job.clip)


def _short(err: BaseException) -> str:
    """The first line of a Ray error's message (of its cause, for an error raised inside a worker), with its type."""
    err = getattr(err, "cause", None) or err
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def _died(err: BaseException, attempt: int) -> str:
    times = "twice" if attempt >= ATTEMPTS else "once"
    return (
        f"the worker converting it died {times} (its process was killed, ran out of memory or lost its node: "
        f"{type(err).__name__})"
    )
