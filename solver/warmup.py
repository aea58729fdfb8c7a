"""Loading what a fit needs ahead of the fit, so that a caller can overlap it with other work.

A new process's first fit spends about 2.5 s importing JAX, optimistix and SciPy's signal module before it computes
anything. `warm_up` does those imports (and enables the persistent compilation cache); `monocap video` runs it in a
background thread while the video is being decoded and detected, where the Python work of the detection loop leaves
the interpreter idle most of the time (onnxruntime releases the GIL while it runs).
"""

from __future__ import annotations


def warm_up() -> None:
    """Import the fit's heavy dependencies. Safe to call from any thread and more than once; never raises (a
    missing or broken dependency is reported by the fit itself)."""
    try:
        import scipy.signal  # noqa: F401  (the track's low-pass; 1.4 s to import with SciPy 1.17)

        from . import descent, focal, objective, sequence, solve  # noqa: F401  (JAX, optimistix, equinox, lineax)
        from .cache import enable_compilation_cache

        enable_compilation_cache()
    except Exception:  # the fit imports these again and reports what is wrong
        return
