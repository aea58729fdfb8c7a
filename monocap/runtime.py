"""The process's runtime settings for fitting, set by the app (never by a library call): `solver.configure` once,
before the first JAX computation: the persistent compilation cache (``$MONOCAP_CACHE_DIR`` or
``~/.cache/monocap``), the CPU devices the solves split over, BLAS on one thread."""

from __future__ import annotations

import threading
from typing import Any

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
