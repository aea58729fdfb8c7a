"""`configure`: the process-wide settings a fit runs best with, set once by whoever owns the process.

A library call changes no global state; a program that fits (the `monocap` command line does it at its start) calls
`configure` once, before its first JAX computation, to get:

- JAX's persistent compilation cache and the solver's stored traced programs in `solver.cache.cache_root`
  (``$MONOCAP_CACHE_DIR`` or ``~/.cache/monocap``), so that a second process neither traces nor compiles again;
- the CPU presented to JAX as up to two devices (`solver.devices`), over which the batched solves split their
  frames and the tracking runs its two passes side by side;
- BLAS (OpenBLAS under numpy, SciPy and jaxlib's LAPACK calls) on one thread: the whole-sequence solve's banded
  Cholesky ran twice as slowly on two, the cores being the devices' already.

Without it a fit runs on JAX's defaults: one device, no persistent cache, BLAS as the process has it.
"""

from __future__ import annotations

from typing import Any

_BLAS_LIMIT: list[Any] = []  # keeps threadpoolctl's limit object alive (its limit lasts while it does)


def configure(*, cache: bool = True, cpu_devices: int | None = None, blas_threads: int | None = 1) -> None:
    """Set up the process for fitting (see the module docstring). ``cache``: enable the persistent caches;
    ``cpu_devices``: how many CPU devices to ask JAX for (None: `solver.devices.wanted`, from
    ``$MONOCAP_CPU_DEVICES`` or the cores); ``blas_threads``: BLAS's thread count (None: leave it). Call before
    the process's first JAX computation (the device count cannot change after it); later calls change only what
    still can."""
    import os

    from . import devices

    if cpu_devices is not None:
        os.environ[devices.ENV] = str(int(cpu_devices))
    devices.configure()
    if cache:
        from .cache import enable_compilation_cache

        enable_compilation_cache()
    if blas_threads is not None:
        _BLAS_LIMIT.clear()
        _BLAS_LIMIT.append(devices.limit_blas(blas_threads))
