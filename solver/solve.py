"""The compiled solves: batched per-frame solves (the multi-start initialisation, independent frames, focal
candidates, flip proposals), frame-to-frame tracking and the sequence solve's linearisation.

Every solve is optimistix's Levenberg-Marquardt (trust region, acceptance and stopping as
`optimistix.LevenbergMarquardt`) with the damped normal equations formed from the residuals' structure and solved by
Cholesky (`solver.descent`: the same steps as ``lx.Normal(lx.Cholesky())``, about 1.5x cheaper each), the Jacobian
in closed form (`Objective.jacobian`, evaluated at accepted points only; about 50 unknowns, about 170 residuals).
``throw=False`` everywhere: a frame that does not converge keeps its last iterate and is flagged instead of failing
the batch. One compiled batched solve serves every per-frame stage (the multi-start's damped first step is an
argument, not a second program: a first fit compiled in about 22 s instead of 30; 17 s since optimistix's
linearisation is no longer compiled).

Shapes are fixed per skeleton (chunks of `FitConfig.chunk` frames for tracking, `REFINE_BATCH` frames for
the batched solves, `STARTS` starts), so each hierarchy compiles once: its lengths are an argument
(`objective_inputs.Lengths`), so that a subject's measured proportions or a ``--height`` reuse the program compiled
for the skeleton they were built from (a new --height cost a whole process about 36 s of compilation here before:
43 s against 7); the persistent compilation cache
(`solver.cache`) makes a second process skip compilation. `REFINE_BATCH` is a compromise: per frame, a batch of 256
costs about 8% less than one of 128 (vmapped loops run until the slowest frame of the batch is done either way), but
a clip shorter than a batch pays for the padding: 128 costs a 100-frame clip half of what 256 does.

On a machine with two or more cores the batched solves give each of two CPU devices half of their frames, and the
tracking runs two passes at once, one per device (`solver.devices`; the programs stored are one device's share).
"""

from __future__ import annotations

import hashlib
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .cache import StoredFunction
from .contacts import contact_points
from .descent import LevenbergMarquardt, structured_normal
from .objective import Objective
from .objective_inputs import CameraArrays, FrameData, Observed

REFINE_BATCH = 128
STARTS = 8


def _solve(
    obj: Objective,
    x0: Any,
    data: FrameData,
    cam: CameraArrays,
    steps: int,
    damping: Any = 1.0,
) -> tuple[Any, Any, Any]:
    """One frame's solve from ``x0``; ``damping``: Levenberg-Marquardt's damping at the first step (a scalar,
    traced or not). The descent takes the Jacobian from `Objective.jacobian`."""
    lm = LevenbergMarquardt(
        rtol=1e-5, atol=1e-5, dense_rows=obj.dense_rows, jacobian=obj.jacobian, initial_damping=damping
    )
    args = (data, cam, obj.lengths)  # the lengths as data: optimistix keeps traced programs between traces
    sol = optx.least_squares(obj.residuals, lm, x0, args=args, max_steps=steps, throw=False)
    ok = sol.result == optx.RESULTS.successful
    return sol.value, ok, sol.stats["num_steps"]


_CACHE: dict[tuple, Compiled] = {}


def solves_for_model(obj: Objective, layout_name: str) -> Solves:
    """`solves_for` keyed by what shapes the compiled code: the skeleton's names, channels and hierarchy, the model's
    rest pose, axes, limits and priors (everything of `BodyModel` the programs hold, its lengths excepted: they are
    an argument, `objective_inputs.Lengths`), the keypoint layout, the joint map and the config's traced fields
    (`FitConfig.traced`). Skeletons that differ only in their lengths (a subject's measured proportions, a
    ``--height``) share one compiled program."""
    m, sk = obj.model, obj.model.skeleton
    held = (m.reference, m.free, m.kp_index, m.kp_joint, m.prior_scale, m.prior_mean, m.hinge_slot, m.hinge_axis,
            m.limit_free, m.limit_axis, m.limit_lo, m.limit_hi, m.reach_kp, m.reach_parent,
            m.reach_forward)  # fmt: skip
    key = (
        sk.names,
        sk.channels,
        tuple(m.parents),
        m.root,
        tuple(np.round(np.asarray(a, dtype=np.float64), 9).tobytes() for a in held),
        layout_name,
        tuple((k, e.joint) for k, e in m.joint_map.as_dict().items()),  # its offsets are lengths: `kp_offset`
        obj.config.traced(),
    )
    return solves_for(obj, key)


def solves_for(obj: Objective, key: tuple) -> Solves:
    """The jitted functions for ``obj``, compiled once within the process for the same ``key`` and run with
    ``obj``'s own lengths."""
    if key not in _CACHE:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = Compiled(obj, hashlib.sha256(repr(key).encode()).hexdigest())
    return Solves(_CACHE[key], obj)


class Solves:
    """The compiled solves (`Compiled`) of one `Objective`: each called like the program it wraps, with ``obj``'s
    lengths (`objective_inputs.Lengths`) passed as the last argument."""

    def __init__(self, compiled: Compiled, obj: Objective):
        self.compiled = compiled
        self.obj = obj
        self.contact_keypoints = compiled.contact_keypoints
        self.track = _Bound(compiled.track, obj.lengths)
        self.independent = _Bound(compiled.independent, obj.lengths)
        self.costs = _Bound(compiled.costs, obj.lengths)
        self.linearize = _Bound(compiled.linearize, obj.lengths)
        self.contact_points = _Bound(compiled.contact_points, obj.lengths)

    def prepare(self, cancel: Any = None) -> int:
        """`Compiled.prepare`."""
        return self.compiled.prepare(cancel)

    def __getattr__(self, name: str) -> Any:
        """The uncompiled stages (`Compiled._track`, ...), run with this objective's lengths."""
        attr = getattr(self.compiled, name)
        if not callable(attr):
            return attr
        template = self.compiled.obj

        def run(*args: Any, **kwargs: Any) -> Any:
            with template.using(self.obj.lengths):
                return attr(*args, **kwargs)

        return run


class _Bound:
    """A `StoredFunction` of `Compiled` with one objective's lengths as its last argument (its other attributes,
    e.g. ``signatures``, are the stored function's)."""

    def __init__(self, fn: StoredFunction, lengths: Any):
        self.fn = fn
        self.lengths = lengths

    def __call__(self, *args: Any) -> Any:
        return self.fn(*args, self.lengths)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.fn, name)


class Compiled:
    """The jitted functions for the `Objective`s of one key (`solves_for_model`); ``key`` names what shapes them, so
    that their traced programs are stored across processes (`solver.cache.StoredFunction`). Each takes the
    skeleton's lengths as its last argument: ``obj`` reads them while its programs are traced (`Objective.using`)."""

    def __init__(self, obj: Objective, key: str):
        self.obj = obj
        cfg = obj.config

        def stored(name: str, fn: Any, split: tuple[bool, ...]) -> StoredFunction:
            def with_lengths(*args: Any) -> Any:
                *rest, lengths = args
                with obj.using(lengths):
                    return fn(*rest)

            return StoredFunction(jax.jit(with_lengths), f"{key}:{name}", (*split, False))

        frames, whole = True, False  # arguments split over the devices (`solver.devices`) or given whole to each
        per_frame = (frames, frames, frames, whole)  # (x, anchor, observed, camera)
        self.track = stored(
            "track", partial(self._track_passes, steps=cfg.tracking_steps), (frames, frames, frames, whole, whole)
        )
        self.independent = stored(
            "independent",
            partial(self._independent, steps=cfg.init_steps // 2),
            (frames, frames, frames, whole, frames, whole),
        )
        self.costs = stored("costs", jax.vmap(self._cost, in_axes=(0, 0, 0, None)), per_frame)
        self.linearize = stored("linearize", jax.vmap(self._linearize, in_axes=(0, 0, 0, None)), per_frame)
        names = list(obj.model.joint_map.as_dict())
        self.contact_keypoints = np.asarray(contact_points(names), dtype=int)
        self.contact_points = stored("contact_points", jax.vmap(self._contact_points), (frames, frames))

    def prepare(self, cancel: Any = None) -> int:
        """Load and compile ahead every program these functions ran with before (`StoredFunction.prepare`); stops
        early once ``cancel`` (a `threading.Event`) is set."""
        return sum(f.prepare(cancel) for f in vars(self).values() if isinstance(f, StoredFunction))

    def _linearize(self, x: Any, anchor: Any, obs: Observed, cam: CameraArrays) -> tuple[Any, Any, Any]:
        """A frame's linearisation without the pull block, as normal-equation pieces (`solver.sequence`): the summed
        squared residuals ``[]``, ``J^T J [dim, dim]`` (`descent.structured_normal`) and ``J^T r [dim]``
        (`Objective.jacobian`). Formed here rather than in numpy: a tenth of the data to move, and XLA's batched
        product."""
        args = (FrameData(obs, anchor, x, jnp.zeros_like(x)), cam)
        dim, dense = self.obj.dim, self.obj.dense_rows
        r, jac = self.obj.residuals(x, args)[:-dim], self.obj.jacobian(x, args)[:-dim]
        return jnp.sum(r * r), structured_normal(jac, dense), jac.T @ r

    def _contact_points(self, x: Any, anchor: Any) -> tuple[Any, Any]:
        """World positions ``[m, 3]`` of the keypoints the contact term holds (`solver.contacts.contact_points`:
        `Solves.contact_keypoints`) and their Jacobian ``[m, 3, dim]`` with respect to ``x``."""
        return self.obj.keypoints_world_jacobian(x, anchor, self.contact_keypoints)

    def _cost(self, x: Any, anchor: Any, obs: Observed, cam: CameraArrays) -> Any:
        return self.obj.data_cost(x, FrameData(obs, anchor, x, jnp.zeros_like(x)), cam)

    def _track_passes(
        self, carry: Any, obs: Observed, active: Any, cam: CameraArrays, vel_w: Any, *, steps: int
    ) -> Any:
        """`_track` of one tracking pass per device: every array argument and output with a leading axis of
        passes (one here, one device's share; `Solves.track` is called with as many passes as `devices.count`)."""
        first = jax.tree.map(lambda a: a[0], (carry, obs))
        out = self._track(first[0], first[1], active[0], cam, vel_w, steps=steps)
        return jax.tree.map(lambda a: a[None], out)

    def _track(self, carry: Any, obs: Observed, active: Any, cam: CameraArrays, vel_w: Any, *, steps: int) -> Any:
        """Track a chunk of frames: ``obs`` with a leading axis ``[chunk]``, ``active [chunk]`` (padding False: its
        solve is discarded and the carry kept; skipping it with a `jax.lax.cond` made every call slower: 13 -> 18-27
        ms, with more CPU time than wall time).

        carry: ``(x_prev [dim], x_prev2 [dim], anchor [3, 3])`` where ``x`` holds the root increment of that frame.
        Returns the new carry and per frame ``(x [dim], R_world_root [3, 3], ok, steps)``.
        """
        obj = self.obj

        def step(carry: Any, inputs: Any) -> tuple[Any, Any]:
            x1, x2, anchor = carry
            obs_t, act = inputs
            pred = 2.0 * x1 - x2
            pred = pred.at[3:6].set(x1[3:6])  # the root's angular velocity: the last frame's increment again
            d = FrameData(obs_t, anchor, pred, vel_w)
            x, ok, n = _solve(obj, pred, d, cam, steps, obj.config.start_damping)
            x = jnp.where(act, x, x1)
            r_root = jax.numpy.where(act, _exp(x[3:6]) @ anchor, anchor)
            new = (x, jnp.where(act, x1, x2), r_root)
            return new, (x, r_root, ok, n)

        return jax.lax.scan(step, carry, (obs, active))

    def _independent(
        self, x0: Any, anchors: Any, obs: Observed, pull: Any, cams: CameraArrays, damping: Any, *, steps: int
    ) -> tuple[Any, Any]:
        """Batched per-frame solves, each frame with its own camera (``cams`` leaves ``[batch, ...]``, see
        `objective_inputs.tile_camera`; the focal search gives each frame a different focal length): ``[batch, ...]``
        inputs, ``pull [dim]`` toward ``x0``, ``damping`` (a scalar) Levenberg-Marquardt's damping at the first step
        (1 for a free solve; `FitConfig.start_damping` for the multi-start's facings, one per lane). Returns the
        solutions ``[batch, dim]``, their costs ``[batch]`` (`Objective.data_cost`) and whether each converged
        ``[batch]`` (1.0 or 0.0)."""
        obj = self.obj

        def one(x0_t: Any, anchor: Any, obs_t: Observed, cam: CameraArrays) -> tuple[Any, Any, Any]:
            d = FrameData(obs_t, anchor, x0_t, pull)
            x, ok, _ = _solve(obj, x0_t, d, cam, steps, damping)
            return x, obj.data_cost(x, d, cam), ok.astype(x.dtype)

        return jax.vmap(one)(x0, anchors, obs, cams)


def _exp(omega: Any) -> Any:
    from bvh.rotations import axis_angle_to_matrix

    return axis_angle_to_matrix(omega)
