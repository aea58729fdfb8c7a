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

Each function also keeps the list of argument signatures it was called with (a ``.signatures`` file beside its
programs), so that a new process can load and compile its programs ahead of the first call
(`StoredFunction.prepare`), for example while the video is being detected.

The stored programs compile with `compiler_options` (on CPU: XLA's YNNPACK fusions off, see `CPU_OPTIONS`).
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
# XLA:CPU options for the solver's programs. By default XLA hands dots and their neighbouring element-wise
# operations to YNNPACK, one library call each; a frame's solve is made of small ones (the 48x48 normal equations,
# 3x3 rotations), where the call costs more than the arithmetic. Without them (measured on this 2-core machine, in
# one process, same programs): a batched solve of 128 frames 192 -> 122-132 ms, 112 frames tracked 187 -> 153 ms;
# the fit of the real 100-frame clip 1.58-1.70 -> 1.30-1.31 s (old and new code run in turn, fastest of 5 each).
# Other XLA:CPU options tried on top (XNNPACK off, the concurrency scheduler off, 128-bit vectors, the FAST_RUNTIME
# preset) changed nothing beyond the noise; YNNPACK for single dots only was no faster than none, and its dot or
# element-wise fusions alone failed to compile ("unsupported layout in YNN fusion").
CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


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
    """Point JAX at the persistent cache (once per process; a read-only home just disables it). Called by
    `solver.configure`."""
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
def compiler_options() -> dict[str, Any] | None:
    """`CPU_OPTIONS` when JAX runs on CPU and its XLA knows them (checked once by compiling a trivial program: an
    XLA that dropped an option refuses it), else None (XLA's defaults)."""
    import jax

    if jax.default_backend() != "cpu":
        return None
    try:
        jax.jit(lambda x: x + 1, compiler_options=CPU_OPTIONS).lower(1.0).compile()
    except Exception:  # an XLA without these options: its defaults
        return None
    return dict(CPU_OPTIONS)


def jit(fn: Callable[..., Any]) -> Any:
    """`jax.jit` with `compiler_options`."""
    import jax

    return jax.jit(fn, compiler_options=compiler_options())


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

    def __init__(self, fn: Callable[..., Any], key: str, split: tuple[bool, ...] | None = None):
        """``fn``: a `jax.jit` function; ``key``: what else shapes its program (skeleton, config, name).

        ``split``: per positional argument, whether its arrays are split along their first axis over the solver's
        devices (`solver.devices.mesh`; the others go whole to every device). ``fn`` is then the program of one
        device's share (first axes divided by the device count), run on every device at once (`jax.shard_map`),
        and every output is joined along its first axis; the stored program is that of the share. With one device,
        or first axes the count does not divide, ``fn`` runs on the whole arguments."""
        self._fn = fn
        self._key = key
        self._split = split
        self._calls: dict[tuple, Callable[..., Any]] = {}
        self.stored: list[Path] = []  # the files this function's programs were loaded from or written to
        self.unexported: list[tuple] = []  # signatures that could not be exported (they run as plain jit)

    def __call__(self, *args: Any) -> Any:
        import jax
        import jax.numpy as jnp

        leaves, tree = jax.tree.flatten(args)
        leaves = [jnp.asarray(leaf) for leaf in leaves]
        flags = self._leaf_flags(args)
        shapes = tuple((leaf.shape, str(leaf.dtype)) for leaf in leaves)
        signature = (str(tree), shapes, flags, self._devices_for(flags, shapes))
        call = self._calls.get(signature)
        if call is None:
            call = self._calls[signature] = self._program(signature, tree)
            self._remember(signature)
        return call(*leaves)

    def _leaf_flags(self, args: tuple) -> tuple[bool, ...]:
        """Per leaf of ``args``: split over the devices or not."""
        import jax

        if self._split is None:
            return tuple(False for _ in jax.tree.leaves(args))
        return tuple(
            flag for arg, split in zip(args, self._split, strict=True) for flag in [split] * len(jax.tree.leaves(arg))
        )

    def _devices_for(self, flags: tuple[bool, ...], shapes: tuple) -> int:
        """How many devices a call with leaves of these shapes splits over (1: unsplit)."""
        from . import devices

        n = devices.count() if any(flags) else 1
        divides = all((not f) or (len(s) > 0 and s[0] % n == 0) for f, (s, _) in zip(flags, shapes, strict=True))
        return n if n > 1 and divides else 1

    @staticmethod
    def _run(program: Callable[..., Any], signature: tuple) -> Any:
        """``program`` (one device's share of a call with ``signature``) jitted, over the signature's devices."""
        _, _, flags, n = signature
        if n == 1:
            return jit(program)
        import jax
        from jax.sharding import PartitionSpec

        from . import devices

        specs = tuple(PartitionSpec(devices.AXIS) if f else PartitionSpec() for f in flags)
        return jit(
            jax.shard_map(
                program, mesh=devices.mesh(), in_specs=specs, out_specs=PartitionSpec(devices.AXIS), check_vma=False
            )
        )

    @staticmethod
    def _share(signature: tuple) -> list[Any]:
        """The abstract arguments of one device's share of a call with ``signature``."""
        import jax

        _, shapes, flags, n = signature
        return [
            jax.ShapeDtypeStruct((shape[0] // n, *shape[1:]) if f else shape, dtype)
            for f, (shape, dtype) in zip(flags, shapes, strict=True)
        ]

    def prepare(self, cancel: Any = None) -> int:
        """Load and compile, ahead of any call, the stored program of every signature this function was called with
        before (in any process with the same code); returns how many were made ready. Stops early once ``cancel``
        (a `threading.Event`) is set. Never raises: what cannot be made ready here is loaded or traced by the first
        call as usual."""
        import ast

        import jax
        from jax import export

        ready = 0
        for text in self._known():
            if cancel is not None and cancel.is_set():
                break
            try:
                signature = ast.literal_eval(text)
            except (ValueError, SyntaxError):
                continue
            if signature in self._calls:
                continue
            path = self.path_for(signature)
            try:
                if signature[3] != self._devices_for(signature[2], signature[1]):
                    continue  # stored for another device count
                exported = export.deserialize(bytearray(path.read_bytes()))
                program = self._run(exported.call, signature)
                whole = [jax.ShapeDtypeStruct(shape, dtype) for shape, dtype in signature[1]]
                compiled = program.lower(*whole).compile()
            except Exception:  # absent, corrupt, incompatible: the first call deals with it
                continue
            self._calls[signature] = _Prepared(compiled, program)
            self.stored.append(path)
            _touch(path)
            ready += 1
        return ready

    def _index_path(self) -> Path:
        digest = hashlib.sha256(f"{code_fingerprint()}|{self._key}".encode()).hexdigest()
        return exported_dir() / f"{digest[:40]}.signatures"

    def _known(self) -> list[str]:
        """The signatures (their ``repr``) recorded for this function, oldest first."""
        try:
            return [line for line in self._index_path().read_text().splitlines() if line]
        except (OSError, UnicodeDecodeError):
            return []

    def _remember(self, signature: tuple) -> None:
        """Add ``signature`` to this function's list when its program was just loaded or stored (not when it runs
        as plain jit); a known one marks the list used, so pruning keeps it as long as the programs."""
        known = self._known()
        if repr(signature) in known:
            _touch(self._index_path())
        elif self.stored and self.stored[-1] == self.path_for(signature):
            _write_atomically(self._index_path(), ("\n".join([*known, repr(signature)]) + "\n").encode())

    @property
    def signatures(self) -> list[tuple]:
        """Every argument signature called so far, in order."""
        return list(self._calls)

    def path_for(self, signature: tuple) -> Path:
        """The file holding the program for ``signature``."""
        digest = hashlib.sha256(f"{code_fingerprint()}|{self._key}|{signature}".encode()).hexdigest()
        return exported_dir() / f"{digest[:40]}.jaxexport"

    def _program(self, signature: tuple, tree: Any) -> Callable[..., Any]:
        """The stored program for ``signature`` (traced, exported and stored first when absent), ready to call."""
        import jax
        from jax import export

        path = self.path_for(signature)
        try:
            program = self._run(export.deserialize(bytearray(path.read_bytes())).call, signature)
            self.stored.append(path)
            _touch(path)
            return program
        except Exception:  # absent, corrupt or from an incompatible version: trace it (again) and store it
            pass

        def flat(*flat_args: Any) -> Any:
            return self._fn(*jax.tree.unflatten(tree, flat_args))

        try:
            exported = export.export(jax.jit(flat))(*self._share(signature))
        except Exception:  # not exportable: run it as plain jit
            self.unexported.append(signature)
            return self._run(flat, signature)
        if _write_atomically(path, exported.serialize()):
            self.stored.append(path)
            _prune(path.parent, keep=path)
        return self._run(exported.call, signature)


class _Prepared:
    """A program compiled ahead (`StoredFunction.prepare`), with its jitted form for arguments the compiled one
    refuses (it raises TypeError for types other than those it was compiled for, weak types it accepts, and
    ValueError for arrays placed other than it expects)."""

    def __init__(self, compiled: Any, program: Callable[..., Any]):
        self._compiled = compiled
        self._program = program

    def __call__(self, *leaves: Any) -> Any:
        if self._compiled is not None:
            try:
                return self._compiled(*leaves)
            except (TypeError, ValueError):
                self._compiled = None
        return self._program(*leaves)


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
    """Delete the stored programs (and signature lists) of ``folder`` unused for `MAX_AGE_DAYS` (never ``keep``)."""
    import itertools
    import time

    oldest = time.time() - MAX_AGE_DAYS * 86400
    for old in itertools.chain(folder.glob("*.jaxexport"), folder.glob("*.signatures")):
        try:
            if old != keep and old.stat().st_mtime < oldest:
                old.unlink()
        except OSError:
            pass
