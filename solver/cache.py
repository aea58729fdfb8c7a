"""JAX's persistent compilation cache, so a second run does not compile again.

The cache lives in ``$MONOCAP_CACHE_DIR/jax`` (default ``~/.cache/monocap/jax``). Every compiled program is kept
(no minimum compile time), since the solver's programs are few and each takes seconds to compile.
"""

from __future__ import annotations

import os
from pathlib import Path

_done = False


def cache_dir() -> Path:
    base = os.environ.get("MONOCAP_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "monocap")
    return Path(base) / "jax"


def enable_compilation_cache() -> None:
    """Point JAX at the persistent cache (once per process; a read-only home just disables it)."""
    global _done
    if _done:
        return
    import jax

    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        _done = True
        return
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _done = True
