"""The stored traced programs (`solver.cache.StoredFunction`): same results as the jitted function, loaded
instead of traced by a new instance (as in a new process), re-traced when the file is corrupt, working without a
writable cache; and the solver's own solves are stored."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from solver.cache import StoredFunction, exported_dir
from solver.objective import CameraArrays, FrameData, Observed


def _inputs(n: int = 5) -> tuple[FrameData, CameraArrays]:
    rng = np.random.default_rng(0)
    f32 = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    data = FrameData(Observed(f32(n, 2), f32(n), f32(2, 3), f32(2)), f32(3, 3), f32(4), f32(4))
    return data, CameraArrays(f32(2), f32(2), f32(5), f32(3, 3), f32(3))


def _reference(data: FrameData, cam: CameraArrays) -> tuple[np.ndarray, np.ndarray]:
    """The same computation as `_make`'s function, in numpy."""
    d, c = [np.asarray(a, np.float64) for a in (data.xy, data.w)], [np.asarray(cam.f), np.asarray(cam.t)]
    uv = d[0] * c[0] + np.asarray(data.anchor)[0, :2]
    return uv * d[1][:, None], np.array([np.sum(c[1]) * np.max(d[1])])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(tmp_path))
    return tmp_path


def _make(traces: list[int], key: str = "k") -> StoredFunction:
    def fn(data: FrameData, cam: CameraArrays) -> tuple[jax.Array, jax.Array]:
        traces.append(1)  # runs only while tracing
        uv = data.xy * cam.f + data.anchor[0, :2]
        return uv * data.w[:, None], jnp.sum(cam.t)[None] * jnp.max(data.w)

    return StoredFunction(jax.jit(fn), key)


def test_stored_program_matches_and_is_loaded_not_traced(cache):
    traces: list[int] = []
    data, cam = _inputs()
    first = _make(traces)(data, cam)
    assert len(traces) == 1 and len(first_files := list(exported_dir().glob("*.jaxexport"))) == 1
    for got, want in zip(first, _reference(data, cam), strict=True):
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-6)
    again = _make(traces)  # a new instance: what a new process builds
    second = again(data, cam)
    assert len(traces) == 1, "the stored program must be loaded, not traced again"
    assert again.stored == first_files
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_new_shapes_and_keys_get_their_own_programs(cache):
    traces: list[int] = []
    fn = _make(traces)
    fn(*_inputs(5))
    fn(*_inputs(5))  # same signature: neither traced nor stored again
    fn(*_inputs(7))
    _make(traces, key="other")(*_inputs(5))
    assert len(traces) == 3
    assert len(list(exported_dir().glob("*.jaxexport"))) == 3
    out = fn(*_inputs(7))
    np.testing.assert_allclose(np.asarray(out[0]), _reference(*_inputs(7))[0], rtol=1e-6)


def test_corrupt_file_is_traced_again_and_rewritten(cache):
    traces: list[int] = []
    data, cam = _inputs()
    _make(traces)(data, cam)
    (path,) = exported_dir().glob("*.jaxexport")
    path.write_bytes(b"not a program")
    out = _make(traces)(data, cam)
    assert len(traces) == 2
    np.testing.assert_allclose(np.asarray(out[0]), _reference(data, cam)[0], rtol=1e-6)
    _make(traces)(data, cam)  # the rewritten file loads
    assert len(traces) == 2


def test_unwritable_cache_still_computes(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv("MONOCAP_CACHE_DIR", str(blocker))  # mkdir below a file fails
    traces: list[int] = []
    fn = _make(traces)
    data, cam = _inputs()
    out = fn(data, cam)
    assert fn.stored == []
    np.testing.assert_allclose(np.asarray(out[1]), _reference(data, cam)[1], rtol=1e-6)


def test_programs_unused_for_a_month_are_pruned_when_one_is_stored(cache):
    import os
    import time

    from solver.cache import MAX_AGE_DAYS

    folder = exported_dir()
    folder.mkdir(parents=True)
    stale, recent = folder / "stale.jaxexport", folder / "recent.jaxexport"
    for p in (stale, recent):
        p.write_bytes(b"x")
    long_ago = time.time() - (MAX_AGE_DAYS + 5) * 86400
    os.utime(stale, (long_ago, long_ago))
    os.utime(recent, (time.time() - (MAX_AGE_DAYS - 5) * 86400,) * 2)
    traces: list[int] = []
    _make(traces)(*_inputs())  # stores a new program
    assert not stale.exists() and recent.exists()
    (stored,) = set(folder.glob("*.jaxexport")) - {recent}
    os.utime(stored, (long_ago, long_ago))
    _make(traces)(*_inputs())  # loading marks it used
    assert time.time() - stored.stat().st_mtime < 60
    assert len(traces) == 1


def test_prepare_makes_every_earlier_signature_ready_before_the_first_call(cache):
    """A new instance (a new process) loads and compiles ahead the programs of the signatures called before, then
    its calls run them without tracing; a signature with a corrupt program is left to the first call."""
    traces: list[int] = []
    small, large = _inputs(5), _inputs(9)
    first = _make(traces)
    want_small, want_large = first(*small), first(*large)
    assert len(traces) == 2 and len(list(exported_dir().glob("*.signatures"))) == 1
    again = _make(traces)
    assert again.prepare() == 2 and len(again.signatures) == 2  # ready before any call
    assert again.prepare() == 0  # nothing left to do
    for args, want in ((small, want_small), (large, want_large)):
        for got, expected in zip(again(*args), want, strict=True):
            np.testing.assert_array_equal(np.asarray(got), np.asarray(expected))
    assert len(traces) == 2, "prepared programs must not be traced again"
    # corrupt one program: prepare skips it, the call traces it again
    for path in exported_dir().glob("*.jaxexport"):
        path.write_bytes(b"not a program")
    third = _make(traces)
    assert third.prepare() == 0
    third(*small)
    assert len(traces) == 3


def test_prepared_program_falls_back_to_jit_when_the_compiled_one_refuses_the_arguments() -> None:
    from solver.cache import _Prepared

    program = jax.jit(lambda x: x * 2)
    prepared = _Prepared(program.lower(jax.ShapeDtypeStruct((3,), jnp.float32)).compile(), program)
    np.testing.assert_array_equal(np.asarray(prepared(jnp.ones(3, jnp.float32))), [2.0, 2.0, 2.0])
    out = prepared(jnp.arange(3))  # int32: the compiled program raises TypeError, the jitted one runs it
    assert out.dtype == jnp.int32 and np.asarray(out).tolist() == [0, 2, 4]


def test_solves_of_a_fit_are_ready_after_warm_up_in_a_new_process(cache, tmp_path) -> None:
    """`solver.warm_up` with the skeleton and layout of an earlier fit makes all its solves ready (counted in a
    fresh interpreter, sharing the cache folder)."""
    import subprocess
    import sys

    code = (
        "import bvh, solver, synthetic\n"
        "solver.configure()\n"
        "m = synthetic.builtin_motion('walk', duration=0.5, fps=30.0)\n"
        "cap = synthetic.make_capture(m, placement=synthetic.CameraPlacement(azimuth_deg=30.0),\n"
        "                             noise=synthetic.NoiseConfig(occlusion=False))\n"
        "import sys\n"
        "if sys.argv[1] == 'fit':\n"
        "    solver.fit(cap.clean, m.skeleton, camera=cap.camera)\n"
        "else:\n"
        "    print(solver.warm_up(m.skeleton, cap.layout, None, solver.FitConfig()))\n"
    )
    env = {**__import__("os").environ, "MONOCAP_CACHE_DIR": str(cache)}
    run = lambda arg: subprocess.run(  # noqa: E731
        [sys.executable, "-c", code, arg], capture_output=True, text=True, timeout=600, check=True, env=env
    )
    assert run("warm").stdout.strip() == "0"  # nothing stored yet
    run("fit")
    count = int(run("warm").stdout.strip())
    assert count == len(list(exported_dir().glob("*.jaxexport"))) and count >= 4


def _library_fusions(fn, *args) -> int:
    """How many YNNPACK fusions the compiled ``fn`` holds (0 where XLA does not use the library)."""
    return fn.lower(*args).compile().as_text().count("%ynn_fusion")  # an instruction's name, not metadata


def test_solver_programs_compile_without_ynnpack_fusions_on_cpu() -> None:
    """`solver.cache.jit` compiles with `CPU_OPTIONS`: a frame's residuals, which XLA's defaults compile with
    reductions handed to YNNPACK, come out without any (the solves then run about 1.3x faster)."""
    import bvh
    import capture
    import solver
    from solver.cache import CPU_OPTIONS, compiler_options, jit
    from solver.objective import FrameData, Objective

    if jax.default_backend() != "cpu":
        pytest.skip("the options are for XLA:CPU; this JAX runs on " + jax.default_backend())
    assert compiler_options() == CPU_OPTIONS
    model = solver.build_model(bvh.default_skeleton(), capture.COCO17)
    obj = Objective(model, solver.FitConfig())
    n, f32 = model.kp_index.size, jnp.float32
    x = jnp.zeros(obj.dim, f32)
    b = obj.num_bones
    obs = Observed(jnp.zeros((n, 2), f32), jnp.ones(n, f32), jnp.zeros((b, 3), f32), jnp.zeros(b, f32))
    data = FrameData(obs, jnp.eye(3, dtype=f32), x, jnp.ones(obj.dim, f32))
    args = (x, (data, *_inputs()[1:]))
    if _library_fusions(jax.jit(obj.residuals), *args) == 0:
        pytest.skip("this XLA compiles the residuals without YNNPACK fusions by default: nothing to compare")
    assert _library_fusions(jit(obj.residuals), *args) == 0


def test_options_an_xla_refuses_are_dropped(monkeypatch) -> None:
    """An XLA that no longer knows an option gets its defaults (the programs still compile and run)."""
    from solver import cache

    monkeypatch.setattr(cache, "CPU_OPTIONS", {"xla_cpu_no_such_option_anywhere": True})
    cache.compiler_options.cache_clear()
    try:
        assert cache.compiler_options() is None
        np.testing.assert_allclose(np.asarray(cache.jit(lambda v: v * 2.0)(jnp.arange(3.0))), [0.0, 2.0, 4.0])
    finally:
        cache.compiler_options.cache_clear()


def _make_split(traces: list[int]) -> StoredFunction:
    """Per-lane ``x [lanes, 3]`` split over the devices, ``scale [3]`` given whole to each."""

    def fn(x: jax.Array, scale: jax.Array) -> tuple[jax.Array, jax.Array]:
        traces.append(x.shape[0])  # the lanes one program sees (while tracing)
        return x * scale, jnp.sum(x, axis=1)

    return StoredFunction(jax.jit(fn), "split", split=(True, False))


def test_split_function_runs_a_share_per_device_and_stores_the_share(cache) -> None:
    """Split over the two test devices, each program sees half of the lanes (its share is what is stored, and what
    a new instance prepares ahead); lanes the count does not divide run unsplit; the results are the function's."""
    from jax import export

    traces: list[int] = []
    fn = _make_split(traces)
    scale = jnp.asarray([1.0, -2.0, 0.5], jnp.float32)
    rng = np.random.default_rng(1)
    even, odd = (jnp.asarray(rng.normal(size=(n, 3)), jnp.float32) for n in (6, 5))
    for x in (even, odd):
        out, total = fn(x, scale)
        np.testing.assert_allclose(np.asarray(out), np.asarray(x) * np.asarray(scale), rtol=1e-6)
        np.testing.assert_allclose(np.asarray(total), np.asarray(x).sum(axis=1), rtol=1e-5)
    assert traces == [3, 5]  # 6 lanes: 3 per device; 5 lanes: all on one
    assert [sig[3] for sig in fn.signatures] == [2, 1]
    assert len(fn(even, scale)[0].sharding.device_set) == 2
    shares = sorted(export.deserialize(bytearray(p.read_bytes())).in_avals[0].shape for p in fn.stored)
    assert shares == [(3, 3), (5, 3)]
    again = _make_split(traces)
    assert again.prepare() == 2  # compiled ahead, split as before
    np.testing.assert_array_equal(np.asarray(again(even, scale)[0]), np.asarray(fn(even, scale)[0]))
    assert traces == [3, 5]
