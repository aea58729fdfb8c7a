"""The CPU devices a fit splits its work over: the batched solves' frames and the tracking passes.

XLA:CPU runs a program on one thread, apart from some library calls (the batched Cholesky of the solves spreads its
matrices over a thread pool: about 1.45 cores busy in a 128-frame batched solve; the frame-to-frame tracking keeps
one core busy). JAX can present the CPU as several devices (``jax_num_cpu_devices``, which must be set before JAX
starts its CPU backend), and a program `jax.shard_map`-ped over them runs its shards at the same time, one thread
each. The solver uses up to `MAX_DEVICES` of them, never more than the cores this process may run on: a batched
solve gives each device half of its frames, and the tracking runs its two passes (from the first keyframe and from
the last) side by side. Measured on this 2-core machine, same process: a 128-frame batched solve 125 -> 62 ms, a
16-frame chunk of both tracking passes 29.5 -> 16.7 ms.

One hazard decides how the solves factorise their normal equations on CPU (`solver.descent.spd_solve`): jaxlib
0.10's batched LAPACK Cholesky hands its matrices to the intra-op thread pool and waits for them on a pool thread,
so two devices running it at once hold both threads of a 2-core pool and wait forever (seen here as a hang, with
both pool threads inside the kernel's wait; most likely also why two Python threads running solves at once hung
before, see `solver.fit`). The solves therefore factorise one matrix
at a time on CPU (no batch to spread), which costs the single-device batched solve nothing measurable (120-144 ms
against 125).

BLAS (OpenBLAS, under numpy, scipy and jaxlib's LAPACK calls) is best on one thread for a fit (`limit_blas`, which
`solver.configure` applies): its default on this 2-core machine is two, and two threads made the sequence solve's
banded Cholesky twice as slow (the bands are a few hundred wide, too narrow to pay for the threads' hand-offs), the
fit's cores being the devices' already.

``MONOCAP_CPU_DEVICES`` (1 to `MAX_DEVICES`) overrides the count, for comparisons; a process whose JAX backend
started before the solver configured it (a library user who ran JAX first) keeps the devices it has.
"""

from __future__ import annotations

import contextlib
import os
from functools import lru_cache
from typing import Any

from threadpoolctl import ThreadpoolController

MAX_DEVICES = 2  # the tracking has two passes; batches are multiples of 16 frames
ENV = "MONOCAP_CPU_DEVICES"
AXIS = "lanes"  # the mesh axis: frames of a batch, or tracking passes


def wanted() -> int:
    """How many CPU devices the solver asks JAX for: ``MONOCAP_CPU_DEVICES`` when set (clipped to 1 ..
    `MAX_DEVICES`), else the number of cores this process may run on, at most `MAX_DEVICES`."""
    text = os.environ.get(ENV, "").strip()
    if text:
        try:
            return max(1, min(MAX_DEVICES, int(text)))
        except ValueError:
            pass
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(MAX_DEVICES, cores))


def configure() -> None:
    """Ask JAX for `wanted` CPU devices, if its backend has not started yet and nobody chose a count already (JAX's
    own ``JAX_NUM_CPU_DEVICES`` or XLA's ``--xla_force_host_platform_device_count``). Call before the first JAX
    computation; later calls do nothing."""
    import jax

    if "JAX_NUM_CPU_DEVICES" in os.environ or "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    if jax.config.jax_num_cpu_devices not in (-1, wanted()):
        return  # set by the caller
    with contextlib.suppress(RuntimeError):  # the backend is up already: keep its devices
        jax.config.update("jax_num_cpu_devices", wanted())


@lru_cache(maxsize=1)
def mesh() -> Any:
    """A `jax.sharding.Mesh` over the CPU devices the solver splits work over (axis `AXIS`), or None when there is
    one (or JAX computes on another backend): then every program runs unsplit, as on one device."""
    import jax
    import numpy as np

    if jax.default_backend() != "cpu":
        return None
    n = min(len(jax.devices("cpu")), wanted())
    if n < 2:
        return None
    return jax.sharding.Mesh(np.array(jax.devices("cpu")[:n]), (AXIS,))


def count() -> int:
    """The number of devices of `mesh` (1 without one)."""
    m = mesh()
    return 1 if m is None else int(m.size)


@lru_cache(maxsize=1)
def _threadpools() -> ThreadpoolController:
    """The process's native thread pools (found once: scanning the loaded libraries takes milliseconds). SciPy's
    LAPACK (the sequence solve's, and jaxlib's CPU kernels') is loaded first, so that the scan finds its BLAS."""
    import scipy.linalg  # noqa: F401 - loads SciPy's OpenBLAS, a library of its own beside numpy's

    return ThreadpoolController()


def limit_blas(threads: int) -> Any:
    """Every BLAS library loaded in the process (numpy's, scipy's) limited to ``threads`` threads for as long as the
    returned object lives (`solver.configure` keeps it)."""
    return _threadpools().limit(limits=threads, user_api="blas")


def one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """A context in which every BLAS library loaded in the process (numpy's, scipy's) runs one thread; the previous
    counts come back on leaving it. Process-wide while it lasts, as BLAS's thread count is."""
    return _threadpools().limit(limits=1, user_api="blas")
