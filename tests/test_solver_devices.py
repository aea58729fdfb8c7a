"""`solver.devices`: the solves split over two CPU devices give what one device gives, and the batched Cholesky that
deadlocked two devices is not used.

The test process runs on two CPU devices (conftest), as a fit does on a machine with two or more cores. References
are the same functions run unsplit on one device (`jax.jit` of the per-frame code), on a short synthetic walk.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from functools import partial

import numpy as np
import pytest

import solver
import synthetic
from solver import devices


def test_the_tests_run_split_over_two_devices() -> None:
    """What every other solver test then exercises: a mesh of two CPU devices (a misconfigured conftest, or a JAX
    that ignores the setting, would make the split path go untested)."""
    import jax

    assert len(jax.devices("cpu")) == 2
    assert devices.count() == 2 and devices.mesh().axis_names == (devices.AXIS,)


@pytest.mark.parametrize(
    ("value", "expected"), [("1", 1), ("2", 2), ("9", devices.MAX_DEVICES), ("0", 1), ("two", None)]
)
def test_wanted_device_count_from_the_environment(monkeypatch, value: str, expected: int | None) -> None:
    import os

    monkeypatch.setenv(devices.ENV, value)
    cores = len(os.sched_getaffinity(0))
    assert devices.wanted() == (expected if expected is not None else min(devices.MAX_DEVICES, cores))


@pytest.fixture(scope="module")
def walk():
    """Solves of the built-in walk (40 frames, azimuth 30, realistic noise, camera known) with its model, keypoints
    and true root pose per frame."""
    from solver.fit import solves_for

    motion = synthetic.builtin_motion("walk", duration=40 / 30.0, fps=30.0)
    capture = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=30.0), noise=synthetic.NoiseConfig(occlusion=False)
    )
    config = solver.FitConfig()
    model = solver.build_model(motion.skeleton, capture.layout)
    _, solves = solves_for(model, config, capture.layout.name)
    pos, rot = motion.world_transforms()
    return solves, model, capture, pos[:, model.root], rot[:, model.root]


def _frame_inputs(walk, n: int):
    """Per-frame solve inputs for ``n`` lanes (the walk's frames repeated): start ``x0`` (true root position, the
    prior's mean pose), anchors (true root rotation) and the observations (keypoints and weights; no prior)."""
    import jax

    from solver.batches import observed

    solves, model, capture, root_pos, root_rot = walk
    frames = np.resize(np.arange(capture.noisy.num_frames), n)
    x0 = np.zeros((n, solves.obj.dim), np.float32)
    x0[:, :3] = root_pos[frames]
    x0[:, 6:] = model.prior_mean.reshape(-1)
    xy = np.nan_to_num(capture.noisy.xy[frames][:, model.kp_index]).astype(np.float32)
    w = capture.noisy.score[frames][:, model.kp_index].astype(np.float32)
    obs = jax.tree.map(lambda a: np.asarray(a, np.float32), observed(xy, w, solves.obj.num_bones))
    return x0, root_rot[frames].astype(np.float32), obs


def test_batched_solve_split_over_two_devices_matches_one_device(walk) -> None:
    """`Solves.independent` on 128 frames, split 64 + 64 (each device's frames converge on their own), against the
    same batched solve on one device: the same solutions (float32 rounding of differently fused programs apart)."""
    import jax
    import jax.numpy as jnp

    from solver.cache import jit
    from solver.objective import camera_arrays, tile_camera
    from solver.solve import REFINE_BATCH

    solves, _, capture, _, _ = walk
    x0, anchors, obs = _frame_inputs(walk, REFINE_BATCH)
    args = (
        jnp.asarray(x0),
        jnp.asarray(anchors),
        obs,
        jnp.zeros(solves.obj.dim, jnp.float32),
        tile_camera(camera_arrays(capture.camera), REFINE_BATCH),
        jnp.asarray(1.0, jnp.float32),
    )
    x_split, cost_split, _ = solves.independent(*args)
    assert any(sig[3] == 2 for sig in solves.independent.signatures), "the call was not split"
    assert len(x_split.sharding.device_set) == 2
    one = jit(partial(solves._independent, steps=solves.obj.config.init_steps // 2))
    x_one, cost_one, _ = one(*jax.device_put(args, jax.devices("cpu")[0]))
    cost_split, cost_one = np.asarray(cost_split), np.asarray(cost_one)
    same = np.all(np.abs(np.asarray(x_split) - np.asarray(x_one)) < 2e-3, axis=1)
    same &= np.abs(cost_split - cost_one) < 1e-3 * (1 + cost_one)
    # float32 rounding differs between the 64- and 128-frame programs, and a few frames' solves then take other
    # accept/reject decisions (7 of 128 here, each still a solution: summed costs within 1%); lanes given to the
    # wrong device or frame would differ everywhere
    assert np.mean(same) > 0.85, f"only {np.mean(same):.0%} of the frames agree"
    assert abs(cost_split.sum() - cost_one.sum()) < 0.02 * cost_one.sum()
    start_cost = solves.costs(*args[:3], camera_arrays(capture.camera))  # the solves did move
    assert float(np.mean(np.asarray(cost_one))) < 0.5 * float(np.mean(np.asarray(start_cost)))


def test_tracking_passes_side_by_side_match_each_pass_alone(walk) -> None:
    """`Solves.track` with two passes at once (forward from frame 0 and backward from the last frame, one device
    each) against `Solves._track` run on each pass alone: the same tracked poses."""
    import jax
    import jax.numpy as jnp

    from solver.cache import jit
    from solver.objective import camera_arrays

    solves, model, capture, _, _ = walk
    chunk = solves.obj.config.chunk
    x0, anchors, obs = _frame_inputs(walk, capture.noisy.num_frames)
    orders = [np.arange(chunk), np.arange(capture.noisy.num_frames - 1, -1, -1)[:chunk]]
    starts = [(x0[o[0]], x0[o[0]], anchors[o[0]]) for o in orders]
    active = np.ones((2, chunk), bool)
    active[1, -3:] = False  # padding frames keep the carry
    cam = camera_arrays(capture.camera)
    vel = jnp.full(solves.obj.dim, 2.0, jnp.float32)
    carry = tuple(jnp.asarray(np.stack(c)) for c in zip(*starts, strict=True))
    obs_p = jax.tree.map(lambda *a: np.stack(a), *[obs[o] for o in orders])
    new_carry, (x_both, r_both, _, _) = solves.track(carry, obs_p, jnp.asarray(active), cam, vel)
    assert any(sig[3] == 2 for sig in solves.track.signatures), "the passes were not split"
    alone = jit(partial(solves._track, steps=solves.obj.config.tracking_steps))
    cpu0 = jax.devices("cpu")[0]

    def costs(x: np.ndarray, r: np.ndarray, p: int) -> np.ndarray:
        """Each tracked frame's data cost, its root increment folded into ``r`` (`Solves.costs`)."""
        x = x.copy()
        x[:, 3:6] = 0.0
        return np.asarray(solves.costs(jnp.asarray(x), jnp.asarray(r), obs_p[p], cam))

    for p in range(2):
        c_p, (x_p, r_p, _, _) = alone(*jax.device_put((starts[p], obs_p[p], active[p], cam, vel), cpu0))
        xb, xa = np.asarray(x_both)[p], np.asarray(x_p)
        rb, ra = np.asarray(r_both)[p], np.asarray(r_p)
        # The two programs round differently in float32, and a frame whose solve is bistable (two minima of about
        # the same cost, a limb near the image plane) may then settle in the other one (one joint of one frame by
        # 0.03 rad seen here); what is stable is each frame's cost and the agreement everywhere else. A pass given
        # the other pass's frames, device or start would differ on every frame, by whole poses.
        cb, ca = costs(xb, rb, p), costs(xa, ra, p)
        np.testing.assert_allclose(cb, ca, rtol=0.02, atol=1e-3)
        same = np.all(np.abs(xb - xa) < 1e-3, axis=1) & np.all(np.abs(rb - ra) < 1e-3, axis=(1, 2))
        assert np.mean(same) >= 0.75, f"pass {p}: only {np.mean(same):.0%} of the frames agree"
        np.testing.assert_allclose(xb[:, :3], xa[:, :3], atol=0.01 * model.bone_scale)  # the root: well determined
        last = int(np.nonzero(active[p])[0][-1])  # the carry: the last active frame's pose, in either program
        np.testing.assert_array_equal(np.asarray(new_carry[0])[p], xb[last])
        np.testing.assert_array_equal(np.asarray(new_carry[2])[p], rb[last])
        np.testing.assert_array_equal(np.asarray(c_p[0]), xa[last])
    # the padding frames of the second pass: the carry is the last active frame's pose
    np.testing.assert_allclose(np.asarray(x_both)[1, -1], np.asarray(x_both)[1, -4], atol=0)


SPD_SCRIPT = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_num_cpu_devices", 2)
    import jax.numpy as jnp, numpy as np
    from jax.sharding import Mesh, PartitionSpec as P
    from solver.descent import spd_solve
    rng = np.random.default_rng(0)
    g = rng.normal(size=(64, 48, 60)).astype(np.float32)
    a = g @ g.transpose(0, 2, 1) / 60 + 0.1 * np.eye(48, dtype=np.float32)
    b = rng.normal(size=(64, 48)).astype(np.float32)
    mesh = Mesh(np.array(jax.devices()), ("lanes",))
    run = jax.jit(jax.shard_map(jax.vmap(spd_solve), mesh=mesh, in_specs=P("lanes"), out_specs=P("lanes")))
    for _ in range(5):
        x = np.asarray(run(a, b))
    ref = np.linalg.solve(a.astype(np.float64), b[..., None].astype(np.float64))[..., 0]
    print(float(np.max(np.abs(x - ref) / (1 + np.abs(ref)))))
    """
)


def test_batched_spd_solve_on_two_devices_finishes_and_solves() -> None:
    """Batched `descent.spd_solve` on two devices at once (in a new process, where the device count can be set):
    it finishes (jaxlib's batched Cholesky hung here, each device's kernel waiting on the other's pool thread) and
    solves the systems (against numpy in float64)."""
    done = subprocess.run([sys.executable, "-c", SPD_SCRIPT], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert float(done.stdout.strip().splitlines()[-1]) < 1e-3
