"""What the solver keeps across processes, so that a second run neither traces nor compiles again.

Two caches under ``$MONOCAP_CACHE_DIR`` (default ``~/.cache/monocap``):

- ``jax/``: JAX's persistent compilation cache (compiled XLA executables). Every program is kept (no minimum
  compile time), since the solver's programs are few and each takes seconds to compile.
- ``exported/``: the traced programs of the solves (`jax.export`, serialized StableHLO), one file per function,
  skeleton, configuration and argument shapes (`StoredFunction`). Tracing optimistix's Levenberg-Marquardt through
  the objective costs 3-6 s per function in every new process even when the compiled code is cached; loading the
  stored program costs milliseconds, and its compilation is then served by the compilation cache.

A stored program is keyed by a fingerprint of the code that shapes it (the sources of the ``solver``, ``bvh`` and
``capture`` packages and the versions of jax, jaxlib, optimistix, equinox and lineax), so a changed solver never
loads a stale program. A cache that cannot be written (read-only home) is skipped; a corrupt file is traced again
and rewritten. Programs not used for `MAX_AGE_DAYS` (those of older versions) are deleted whenever a new one is
stored; loading a program marks it used.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

_done = False
_PACKAGES = ("solver", "bvh", "capture")
_VERSIONED = ("jax", "jaxlib", "optimistix", "equinox", "lineax")
MAX_AGE_DAYS = 30


def cache_root() -> Path:
    """``$MONOCAP_CACHE_DIR`` or ``~/.cache/monocap``."""
    base = os.environ.get("MONOCAP_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "monocap")
    return Path(base)


def cache_dir() -> Path:
    """JAX's persistent compilation cache."""
    return cache_root() / "jax"


def exported_dir() -> Path:
    """The stored traced programs (`StoredFunction`)."""
    return cache_root() / "exported"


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


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 over the sources that shape the traced programs, the versions of the JAX stack and the x64 flag."""
    from importlib import import_module
    from importlib.metadata import PackageNotFoundError, version

    import jax

    h = hashlib.sha256()
    for name in _VERSIONED:
        try:
            h.update(f"{name}={version(name)};".encode())
        except PackageNotFoundError:
            h.update(f"{name}=?;".encode())
    h.update(f"x64={jax.config.jax_enable_x64};".encode())
    for package in _PACKAGES:
        folder = Path(import_module(package).__file__).parent
        for path in sorted(folder.rglob("*.py")):
            h.update(str(path.relative_to(folder)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


class StoredFunction:
    """A jitted function whose traced program is kept on disk (see the module docstring).

    Called like the function it wraps (positional arguments: arrays or pytrees of arrays, outputs likewise). Per
    argument signature (tree structure, shapes, dtypes) the first call loads the stored program, or traces and
    exports the function and stores it; either way the program then runs jitted. A function that cannot be exported
    runs as plain `jax.jit`.
    """

    def __init__(self, fn: Callable[..., Any], key: str):
        """``fn``: a `jax.jit` function; ``key``: what else shapes its program (skeleton, config, name)."""
        self._fn = fn
        self._key = key
        self._calls: dict[tuple, Callable[..., Any]] = {}
        self.stored: list[Path] = []  # the files this function's programs were loaded from or written to
        self.unexported: list[tuple] = []  # signatures that could not be exported (they run as plain jit)

    def __call__(self, *args: Any) -> Any:
        import jax
        import jax.numpy as jnp

        leaves, tree = jax.tree.flatten(args)
        leaves = [jnp.asarray(leaf) for leaf in leaves]
        signature = (str(tree), tuple((leaf.shape, str(leaf.dtype)) for leaf in leaves))
        call = self._calls.get(signature)
        if call is None:
            call = self._calls[signature] = self._program(signature, leaves, tree)
        return call(*leaves)

    @property
    def signatures(self) -> list[tuple]:
        """Every argument signature called so far, in order."""
        return list(self._calls)

    def path_for(self, signature: tuple) -> Path:
        """The file holding the program for ``signature``."""
        digest = hashlib.sha256(f"{code_fingerprint()}|{self._key}|{signature}".encode()).hexdigest()
        return exported_dir() / f"{digest[:40]}.jaxexport"

    def _program(self, signature: tuple, leaves: list[Any], tree: Any) -> Callable[..., Any]:
        import jax
        from jax import export

        path = self.path_for(signature)
        try:
            program = jax.jit(export.deserialize(bytearray(path.read_bytes())).call)
            self.stored.append(path)
            _touch(path)
            return program
        except Exception:  # absent, corrupt or from an incompatible version: trace it (again) and store it
            pass

        def flat(*flat_args: Any) -> Any:
            return self._fn(*jax.tree.unflatten(tree, flat_args))

        try:
            exported = export.export(jax.jit(flat))(*[jax.ShapeDtypeStruct(a.shape, a.dtype) for a in leaves])
        except Exception:  # not exportable: run it as plain jit
            self.unexported.append(signature)
            return jax.jit(flat)
        if _write_atomically(path, exported.serialize()):
            self.stored.append(path)
            _prune(path.parent, keep=path)
        return jax.jit(exported.call)


def _write_atomically(path: Path, data: bytes | bytearray) -> bool:
    """Write ``data`` to ``path`` through a temporary file and a rename; False when the cache cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        return False
    return True


def _touch(path: Path) -> None:
    """Mark a stored program used (its modification time), so pruning keeps it."""
    with contextlib.suppress(OSError):
        os.utime(path)


def _prune(folder: Path, keep: Path) -> None:
    """Delete the stored programs of ``folder`` unused for `MAX_AGE_DAYS` (never ``keep``)."""
    import time

    oldest = time.time() - MAX_AGE_DAYS * 86400
    for old in folder.glob("*.jaxexport"):
        try:
            if old != keep and old.stat().st_mtime < oldest:
                old.unlink()
        except OSError:
            pass
