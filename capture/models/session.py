"""The onnxruntime session every model runs through, with its thread settings chosen on purpose.

Settings (CPU execution provider):
- ``intra_op_num_threads`` = the number of cores this process may run on (``os.sched_getaffinity``, which honours
  CPU sets and ``taskset``; ``os.cpu_count()`` where that is missing), or ``threads=``: pose models are a chain of
  large convolutions, each of which parallelises well inside the operator; more threads than cores only adds
  context switches.
- ``inter_op_num_threads = 1`` with sequential execution: these graphs are a single chain, so running independent
  branches in parallel gains nothing and a second pool would only compete with the first for the same cores.
- graph optimisation level "all": constant folding, node fusions (Conv+BN+activation) and layout changes, done once
  at load time.
- a model with a fixed batch (YOLO exports usually have 1) runs several calls at once instead: one intra-op thread
  per call and `Session.in_flight` calls in flight, each from its own Python thread (onnxruntime releases the GIL
  and its sessions are thread-safe); by default one more call than cores, so that a core is busy while the caller
  decodes and post-processes. One 640x640 frame on two threads leaves much of the second core idle. Measured
  (YOLO11n-pose 640, 2 cores, `monocap detect`'s loop with decoding and tracking, ms per frame): 2 threads one
  call at a time 66; 1 thread each with 2 / 3 / 4 calls in flight 59 / 56 / 58; 2 threads each with 2 in flight 61.
  The batch is read from a session without graph optimisation (`_fixed_batch`) before the real one is made.
- Ctrl-C: Python runs signal handlers in the main thread only, between bytecodes, so a long inference call made
  from the main thread would hold up a KeyboardInterrupt until it returned (a person detector's or a batch of
  crops' call: up to a second on two busy cores). `Session.run` from the main thread therefore makes the call in a
  helper thread and waits for it interruptibly; on Ctrl-C it sets the call's ``RunOptions.terminate`` (onnxruntime
  stops at the next node) and re-raises at once. Calls in flight from `run_batched`'s pool are stopped the same way.
- no spinning of idle pool threads (``session.intra_op.allow_spinning = 0``): between inference calls the caller
  decodes video and tracks people on the same cores; spinning workers would steal that time for a gain of
  microseconds per call. Measured (YOLO11n-pose 640, 2 threads, busy 2-core machine): 98 ms of CPU per frame
  without spinning against 179 ms with it, and the wall time fell too (250-356 ms against 484-804 ms).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaptureError


@dataclass(frozen=True)
class TensorInfo:
    """One input or output of a model: ``name``, ``shape`` (ints, or a string / None for a dynamic axis) and
    element ``type`` as onnxruntime spells it (``"tensor(float)"``)."""

    name: str
    shape: tuple
    type: str

    def describe(self) -> str:
        dims = ",".join("?" if not isinstance(d, int) or d < 0 else str(d) for d in self.shape)
        return f"{self.name} [{dims}] {self.type.removeprefix('tensor(').removesuffix(')')}"


def default_threads() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def session_options(threads: int | None = None):
    """The `onnxruntime.SessionOptions` described at the top of this module."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads) if threads else default_threads()
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    return so


class Session:
    """An onnxruntime session over a model file (or serialised model bytes) with its I/O described.

    ``calls_in_flight=False`` for a caller that runs one call at a time whatever the batch (the person detector of a
    top-down model): it keeps all threads inside the call.

    Attributes:
        source: the file (or ``"<built-in NAME>"``) it was loaded from, for messages.
        in_flight: how many calls `run_batched` makes at once (1 unless the model has a fixed batch).
        inputs, outputs: `TensorInfo` of each.
        metadata: the model's custom metadata props (strings).
    """

    def __init__(
        self,
        model: str | Path | bytes,
        *,
        threads: int | None = None,
        source: str | None = None,
        calls_in_flight: bool = True,
    ) -> None:
        import onnxruntime as ort

        if isinstance(model, bytes):
            self.source = source or "<in-memory model>"
            data = load = model
        else:
            path = Path(model)
            self.source = source or str(path)
            if not path.is_file():
                raise CaptureError(f"model file not found: {path}")
            data, load = path.read_bytes(), str(path)  # a path lets onnxruntime find external weight files
        if not _looks_like_model_proto(data):
            raise CaptureError(f"not an ONNX model: {self.source} (pass an .onnx file, 'markers' or a model name)")
        cores = int(threads) if threads else default_threads()
        try:
            # a caller that makes one call at a time keeps every thread on it: no need to know the batch
            fixed = _fixed_batch(ort, load) if calls_in_flight else None
            self.in_flight = (cores if threads else cores + 1) if fixed else 1
            options = session_options(1 if fixed else cores)
            self._session = ort.InferenceSession(load, options, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own pybind exception types
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            if "protobuf" in first.lower() or "parsing" in first.lower():
                raise CaptureError(f"not an ONNX model: {self.source} ({first})") from None
            raise CaptureError(f"cannot load ONNX model {self.source}: {first}") from None
        self.inputs = tuple(TensorInfo(i.name, tuple(i.shape), i.type) for i in self._session.get_inputs())
        self.outputs = tuple(TensorInfo(o.name, tuple(o.shape), o.type) for o in self._session.get_outputs())
        self.metadata: dict[str, str] = dict(self._session.get_modelmeta().custom_metadata_map)
        self._pool: ThreadPoolExecutor | None = None
        self._caller: ThreadPoolExecutor | None = None  # makes the main thread's calls (see the module docstring)
        self._active: set[Any] = set()  # the RunOptions of the calls under way
        self._lock = threading.Lock()

    @property
    def name(self) -> str:
        return Path(self.source).name if not self.source.startswith("<") else self.source

    def describe(self) -> str:
        """One line: inputs and outputs with names and shapes."""
        ins = "; ".join(t.describe() for t in self.inputs)
        outs = "; ".join(t.describe() for t in self.outputs)
        return f"inputs: {ins}; outputs: {outs}"

    def batch_axis(self, index: int = 0) -> int | None:
        """The fixed batch size of input ``index`` (its first axis), or None when that axis is dynamic."""
        d = self.inputs[index].shape[0] if self.inputs[index].shape else None
        return d if isinstance(d, int) and d > 0 else None

    def preferred_batch(self, dynamic: int) -> int:
        """Items per `run_batched` call that keep the cores busy: a fixed batch times the calls in flight, else
        ``dynamic`` (what an adapter runs in one call of a model with a dynamic batch axis)."""
        fixed = self.batch_axis()
        return fixed * self.in_flight if fixed else dynamic

    def run(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        """Outputs, in `outputs` order, of one inference call. From the main thread, a KeyboardInterrupt (Ctrl-C)
        stops the call and is raised at once (see the module docstring)."""
        if threading.current_thread() is not threading.main_thread():
            return self._call(feeds)
        if self._caller is None:
            self._caller = ThreadPoolExecutor(1, thread_name_prefix="onnxruntime call")
        future = self._caller.submit(self._call, feeds)
        try:
            return future.result()
        except KeyboardInterrupt:
            self.cancel()
            raise

    def _call(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        import onnxruntime as ort

        options = ort.RunOptions()
        with self._lock:
            self._active.add(options)
        try:
            return self._session.run(None, feeds, options)
        finally:
            with self._lock:
                self._active.discard(options)

    def cancel(self) -> None:
        """Stop every call under way (each raises onnxruntime's error in its own thread, soon)."""
        with self._lock:
            for options in self._active:
                options.terminate = True

    def run_batched(self, name: str, x: np.ndarray, max_batch: int) -> list[np.ndarray]:
        """Run input ``name`` over ``x`` ``[N, ...]`` in chunks of at most ``max_batch`` and concatenate each output
        along its first axis (a model with a fixed batch gets one call per chunk of that size, `in_flight` at once)."""
        fixed = self.batch_axis()
        step = fixed or max(1, max_batch)

        def one(chunk: np.ndarray) -> list[np.ndarray]:
            if fixed and len(chunk) < fixed:  # a fixed batch larger than what is left: pad, then drop the padding
                pad = np.zeros((fixed - len(chunk), *chunk.shape[1:]), dtype=chunk.dtype)
                return [o[: len(chunk)] for o in self.run({name: np.concatenate([chunk, pad])})]
            return self.run({name: chunk})

        chunks = [x[i : i + step] for i in range(0, len(x), step)]
        if fixed and len(chunks) > 1 and self.in_flight > 1:  # several calls of a fixed-batch model: at once
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.in_flight, thread_name_prefix="onnxruntime")
            try:
                parts = list(self._pool.map(one, chunks))
            except KeyboardInterrupt:
                self.cancel()
                raise
        else:
            parts = [one(c) for c in chunks]
        return [np.concatenate([p[j] for p in parts]) for j in range(len(self.outputs))]


def _looks_like_model_proto(data: bytes) -> bool:
    """Whether ``data`` starts like a serialised ModelProto: a protobuf field key of fields 1-20 with wire type 0 or
    2 (a video, an image or a text file does not); onnxruntime's parser then decides."""
    return len(data) >= 2 and data[0] in {(f << 3) | w for f in range(1, 21) for w in (0, 2)}


def _fixed_batch(ort: Any, load: str | bytes) -> int | None:
    """The fixed batch size (first axis) of the model's first input, None when dynamic: read from a session
    without graph optimisation (about 10 ms for YOLO11n; parsing the model with the `onnx` package instead cost
    0.6 s in a new process, its import alone)."""
    probe = ort.SessionOptions()
    probe.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    probe.intra_op_num_threads = 1
    inputs = ort.InferenceSession(load, probe, providers=["CPUExecutionProvider"]).get_inputs()
    first = inputs[0].shape[0] if inputs and inputs[0].shape else None
    return first if isinstance(first, int) and first > 0 else None
