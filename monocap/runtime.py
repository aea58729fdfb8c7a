"""The process's runtime settings for fitting, set by the app (never by a library call): `solver.configure` once,
before the first JAX computation: the persistent compilation cache (``$MONOCAP_CACHE_DIR`` or
``~/.cache/monocap``), the CPU devices the solves split over, BLAS on one thread. `WarmUps`: the solver's warm-up
in background threads while a run detects, and stopped as a failing run must stop it."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

WARM_UP_GRACE_S = 0.2  # after Ctrl-C, how long a run waits for the solver's warm-up threads to stop

_lock = threading.Lock()
_done = False


def configure_solver() -> None:
    """`solver.configure` with its defaults, once per process (any thread)."""
    global _done
    with _lock:
        if _done:
            return
        import solver

        solver.configure()
        _done = True


def warm_up(*args: Any, **kwargs: Any) -> int:
    """`configure_solver`, then `solver.warm_up` (for a background thread: both import JAX)."""
    import solver

    configure_solver()
    return int(solver.warm_up(*args, **kwargs))


class WarmUps:
    """The solver's warm-ups of one run (`warm_up`), each in a background thread while the run does other work."""

    def __init__(self) -> None:
        self._cancel = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self, *args: Any) -> None:
        """`warm_up` with ``args`` (skeleton, layout, joint map, config) in a new daemon thread."""
        thread = threading.Thread(
            target=warm_up, args=args, kwargs={"cancel": self._cancel}, name="solver warm-up", daemon=True
        )
        thread.start()
        self._threads.append(thread)

    def join(self) -> None:
        """Wait until every warm-up has finished."""
        for thread in self._threads:
            thread.join()

    @contextlib.contextmanager
    def stopped_on_error(self) -> Iterator[None]:
        """Stop the warm-ups when the body raises. On Ctrl-C, wait at most `WARM_UP_GRACE_S` for them (one may be
        inside an import of JAX or a compilation for seconds; `monocap.cli.main` ends the process with os._exit,
        which no native thread can abort); on an error, until they have stopped (exiting while one is inside JAX's
        native code aborts the process)."""
        try:
            yield
        except KeyboardInterrupt:
            self._cancel.set()
            for thread in self._threads:
                thread.join(timeout=WARM_UP_GRACE_S)
            raise
        except BaseException:
            self._cancel.set()
            self.join()
            raise
