"""The temporal stage: the whole sequence solved at once with an acceleration penalty, the feet held where they
stand (`solver.sequence`, `solver.contacts`).

From the per-frame solutions, twice: first with one acceleration weight per unknown (set by the track's noise,
`FitConfig.accel_noise_weighting`, and the user's `FitConfig.smoothing`), then with each unknown's weight adapted to
how much it moved (`solver.sequence.adapted_weights`) and the feet held still where their keypoints stand still in
the image and, on the first solve's smooth trajectory, in 3D (`solver.contacts`). The root's rotation is
``Exp(omega) @ anchor`` with anchors low-passed at `FitConfig.smooth_cutoff_hz`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bvh.rotations import axis_angle_to_matrix, matrix_to_axis_angle

from .batches import in_batches
from .problem import Problem
from .smoothing import smooth_rotations


@dataclass(frozen=True)
class Smoothed:
    """The temporal stage's result.

    Attributes:
        trans: root positions ``[frames, 3]``; delta: the free joints' rotations ``[frames, 3 * free]``;
            r_root: root rotations ``[frames, 3, 3]``.
        planted: per held keypoint name, the frames it was held ``[frames]`` bool (`FitDiagnostics.planted`).
        held_share: the share of frame pairs and feet held (`FitDiagnostics.contact_share`).
    """

    trans: np.ndarray
    delta: np.ndarray
    r_root: np.ndarray
    planted: dict[str, np.ndarray]
    held_share: float


def smooth_sequence(problem: Problem, x_all: np.ndarray, r_all: np.ndarray, accel_gain: float) -> Smoothed:
    """The whole-sequence solves (see the module docstring) from ``x_all [frames, dim]`` (root increments zero) on
    ``r_all [frames, 3, 3]``; ``accel_gain`` multiplies the acceleration term's weight."""
    from .contacts import detect_contacts
    from .sequence import ADAPT_ITERATIONS, ADAPT_WINDOW_S, ContactTerm, adapted_weights, solve_sequence
    from .solve import REFINE_BATCH

    solves, model, config, fps, obs, cam = (
        problem.solves,
        problem.model,
        problem.config,
        problem.fps,
        problem.obs,
        problem.cam,
    )
    n = x_all.shape[0]
    anchors = smooth_rotations(r_all, fps, config.smooth_cutoff_hz) if n >= 10 else r_all.copy()
    x0 = x_all.copy()
    x0[:, 3:6] = matrix_to_axis_angle(np.einsum("fij,fkj->fik", r_all, anchors))  # r_all = Exp(omega) @ anchor

    def linearize(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        data, h, g = in_batches(lambda a, b, c: solves.linearize(a, b, c, cam), [x, anchors[frames], obs[frames]],
                                REFINE_BATCH)  # fmt: skip
        return data, h, g

    weights = np.full(x0.shape[1], fps**2 * np.sqrt(accel_gain * config.smoothing) / config.accel_scale)
    weights[:3] /= model.bone_scale
    # the root's rotation is Exp(omega) @ anchor: its angular velocity is about the anchors' own (log of A_{t+1}
    # A_t^T, world frame) plus omega's, so its acceleration is omega's plus the anchors'; without that known part
    # a smooth omega would hand the output the anchors' residual noise (the low-pass leaves what is below its cutoff)
    offset = np.zeros((n - 2, x0.shape[1]))
    spin = matrix_to_axis_angle(np.einsum("fij,fkj->fik", anchors[1:], anchors[:-1]))
    offset[:, 3:6] = spin[1:] - spin[:-1]

    def points(x: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The held keypoints' world positions ``[k, m, 3]`` and Jacobians ``[k, m, 3, dim]`` (`ContactTerm`)."""
        p, jac = in_batches(solves.contact_points, [x, anchors[frames]], REFINE_BATCH)
        return p, jac

    def contacts_at(x: np.ndarray) -> ContactTerm | None:
        """The feet held still (`solver.contacts`), their 3D speed gated on the trajectory ``x``."""
        if config.contact_speed <= 0 or not solves.contact_keypoints.size:
            return None
        speed = np.linalg.norm(np.diff(points(x, np.arange(n))[0], axis=0), axis=-1) * fps / model.bone_scale
        found = detect_contacts(obs.xy, obs.w, list(model.joint_map.as_dict()), fps, problem.noise_px, speed)
        if found is None or not found.held.any():
            return None
        # found.points are solves.contact_keypoints: both are `contact_points` of the model's keypoint names
        weight = fps / (config.contact_speed * model.bone_scale)
        return ContactTerm(points, found.held, weight, float(config.contact_robust))

    # the Cauchy scale stays in weighted units: smoothing weighs the small accelerations (noise) more, while the
    # pull on a large one (a sudden move) is the same, c^2 / z, whatever the weight
    x, _ = solve_sequence(linearize, x0, weights, robust=config.accel_robust, offset=offset)
    contact = contacts_at(x)
    if config.accel_adapt > 0 or contact is not None:
        if config.accel_adapt > 0:
            window = max(3, round(ADAPT_WINDOW_S * fps))
            weights = adapted_weights(x, weights, config.accel_adapt, offset, window)
        x, _ = solve_sequence(
            linearize, x, weights, iterations=ADAPT_ITERATIONS, robust=config.accel_robust, offset=offset,
            contact=contact,
        )  # fmt: skip
    planted: dict[str, np.ndarray] = {}
    if contact is not None:
        names = list(model.joint_map.as_dict())
        for i, k in enumerate(solves.contact_keypoints):
            pairs = contact.held[:, i]
            planted[names[k]] = np.r_[pairs, False] | np.r_[False, pairs]
    r_root = np.einsum("fij,fjk->fik", axis_angle_to_matrix(x[:, 3:6]), anchors)
    held = 0.0 if contact is None else float(contact.held.mean())
    return Smoothed(x[:, :3], x[:, 6:], r_root, planted, held)
