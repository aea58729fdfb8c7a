"""Loading what a fit needs ahead of the fit, so that a caller can overlap it with other work.

A new process's first fit spends about 2.5 s importing JAX, optimistix and SciPy's signal module, and about 1 s
loading its stored programs and their compiled code (`solver.cache`), before it computes anything. `warm_up` does
the imports and, given the skeleton, keypoint layout, joint map and config of the coming fit, loads and compiles
its programs (those that earlier fits of the same kind stored); `monocap video` runs it in a background thread
while the video is being decoded and detected, where the Python work of the detection loop leaves the interpreter
idle most of the time (onnxruntime releases the GIL while it runs). It computes nothing with XLA (two threads
running compiled solves at once were seen to hang, see `solver.fit`).
"""

from __future__ import annotations

import threading
from typing import Any


def warm_up(
    skeleton: Any = None,
    layout: Any = None,
    joint_map: Any = None,
    config: Any = None,
    *,
    cancel: threading.Event | None = None,
) -> int:
    """Import the fit's heavy dependencies; with ``skeleton`` (a `bvh.Skeleton` or a skeleton file's `bvh.Motion`)
    and ``layout`` (a `capture.Layout`), also make ready the compiled solves of that fit (``config``: a `FitConfig`,
    default ``FitConfig()``). Returns how many programs were made ready. Safe to call from any thread and more than
    once; never raises (a missing dependency or a bad skeleton is reported by the fit itself).

    Their compiled code comes from JAX's persistent cache where `solver.configure` enabled it.

    ``cancel``: set it to stop at the next step (each step is an import or one program, well under a second), then
    join the thread: a process must not exit while this thread is inside JAX's native code (that aborts it)."""
    try:
        import scipy.signal  # noqa: F401  (the track's low-pass; 1.4 s to import with SciPy 1.17)

        from . import descent, focal, objective, sequence, solve  # noqa: F401  (JAX, optimistix, equinox, lineax)

        if skeleton is None or layout is None or (cancel is not None and cancel.is_set()):
            return 0
        from .config import FitConfig
        from .fit import solves_for
        from .target import target

        config = config if config is not None else FitConfig()
        _, model = target(skeleton, layout, joint_map, config)
        return solves_for(model, config, layout.name)[1].prepare(cancel)
    except Exception:  # the fit imports these again and reports what is wrong
        return 0
