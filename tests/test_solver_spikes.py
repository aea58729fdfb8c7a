"""Spike repair (`solver.spikes`): runs found on constructed tracks, the local objective against the whole one, the
repair on a bistable toy problem whose answers are known, and on a fit whose leg was put into its depth flip for
two frames (the frontal clean walk's failure in the round trip)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

import bvh
import solver
import synthetic
from solver.sequence import local_acceleration_cost, solve_sequence
from solver.spikes import SpikeGroup, candidate_runs, repair_spikes, spike_regions


def _track(n: int = 40) -> np.ndarray:
    """Two points on a smooth circle-ish path ``[n, 2, 3]`` (moving about 0.05 per frame)."""
    t = np.arange(n) / 10.0
    p = np.stack([np.cos(t), np.sin(t), 0.1 * t], axis=-1)
    return np.stack([p, 0.5 * p], axis=1)


def test_spike_regions_are_the_short_jumps_away_and_back() -> None:
    p = _track()
    p[10, 0] += [0.0, 0.0, 0.6]  # one frame
    p[20:23, 1] -= [0.5, 0.0, 0.0]  # three frames (a 7-frame median still follows the path), farthest at 21
    p[21, 1] -= [0.2, 0.0, 0.0]
    p[30:38, 0] += [0.7, 0.0, 0.0]  # eight frames: a move of its own, not a spike
    assert spike_regions(p, 0.3, 7) == [(10, 11, 10), (20, 23, 21)]
    assert spike_regions(_track(), 0.3, 7) == []  # true motion follows its median
    q = _track()
    q[0, 0] += 1.0  # at the ends there is no frame on both sides to restart from
    q[39, 1] += 1.0
    assert spike_regions(q, 0.3, 7) == []
    q = _track()
    q[[12, 14], 0] += 1.0  # two spikes a frame apart share acceleration rows: one region
    q[14, 0] += 0.5
    assert spike_regions(q, 0.3, 7) == [(12, 15, 14)]


def test_the_median_spans_a_third_of_a_second_in_odd_frames() -> None:
    from solver.spikes import spike_width

    assert [spike_width(f) for f in (30.0, 60.0, 24.0, 5.0)] == [11, 21, 9, 3]


def test_candidate_runs_hold_the_peak_and_stay_inside() -> None:
    assert candidate_runs(22, 26, 22, 3) == [(22, 23), (22, 24), (22, 25)]
    assert candidate_runs(20, 23, 21, 3) == [(21, 22), (20, 22), (21, 23), (20, 23)]
    assert candidate_runs(5, 6, 5, 3) == [(5, 6)]


def _toy(n: int = 30):
    """A bistable sequence problem with one unknown per frame: data ``4 (x^2 - 1)^2`` (minima at +-1) plus ``tilt
    (x + 3)^2`` (0 but where a test tilts a frame toward -1). ``linearize`` as `solve_sequence` wants it; ``solve``
    a local solver of the data alone (it keeps its start's minimum)."""
    tilt = np.zeros(n)

    def data(x: np.ndarray, frames: np.ndarray) -> np.ndarray:
        return 4.0 * (x[:, 0] ** 2 - 1.0) ** 2 + tilt[frames] * (x[:, 0] + 3.0) ** 2

    def linearize(x: np.ndarray, frames: np.ndarray):
        # residuals r = [2 (x^2 - 1), sqrt(tilt) (x + 3)]: cost sum r^2, J = [4 x, sqrt(tilt)]
        r = np.stack([2.0 * (x[:, 0] ** 2 - 1.0), np.sqrt(tilt[frames]) * (x[:, 0] + 3.0)], axis=1)
        jac = np.stack([4.0 * x[:, 0], np.sqrt(tilt[frames])], axis=1)[:, :, None]
        return np.sum(r**2, axis=1), np.matmul(jac.transpose(0, 2, 1), jac), np.einsum("fmi,fm->fi", jac, r)

    def solve(x0: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = x0.copy()
        for _ in range(50):  # Newton
            f = x[:, 0]
            g = 16.0 * f * (f**2 - 1.0) + 2.0 * tilt[frames] * (f + 3.0)
            h = 16.0 * (3.0 * f**2 - 1.0) + 2.0 * tilt[frames]
            x[:, 0] = f - g / np.maximum(h, 1e-3)
        return x, data(x, frames)

    return tilt, data, linearize, solve


def test_the_local_terms_change_as_the_whole_objective_does() -> None:
    """Two trajectories that differ in frames [11, 14) differ in `solve_sequence`'s objective (its cost before any
    step) by exactly as much as in those frames' data costs plus `local_acceleration_cost` over them."""
    _, data, linearize, _ = _toy()
    rng = np.random.default_rng(0)
    a = 1.0 + 0.1 * rng.normal(size=(30, 1))
    b = a.copy()
    b[11:14] = -1.0
    frames = np.arange(11, 14)
    offset = 0.05 * rng.normal(size=(28, 1))
    rows = np.abs(rng.normal(size=(28, 1))) + 1.0  # per-row weights (`adapted_weights` with a window)
    for weights, robust in ((np.array([3.0]), 0.0), (np.array([3.0]), 2.0), (rows, 2.0)):
        whole = [solve_sequence(linearize, x, weights, 0, robust=robust, offset=offset)[1]["cost0"] for x in (a, b)]
        local = [
            np.sum(data(x[11:14], frames)) + local_acceleration_cost(x, 11, 14, weights, robust, offset) for x in (a, b)
        ]
        assert whole[1] - whole[0] == pytest.approx(local[1] - local[0], rel=1e-12)


def test_the_contact_terms_of_a_stretch_change_as_the_whole_term_does() -> None:
    """`ContactTerm.cost` over frames [a - 1, b] (the held pairs that frames [a, b) enter) changes by exactly as
    much as the whole term when only frames [a, b) move, and it adds up over a split."""
    from solver.sequence import ContactTerm

    rng = np.random.default_rng(1)
    held = rng.random((29, 2)) < 0.6
    term = ContactTerm(lambda x, f: (x, x), held, weight=5.0, robust=3.0)
    p = rng.normal(size=(30, 2, 3))
    q = p.copy()
    q[11:14] += rng.normal(size=(3, 2, 3))
    assert term.cost(q) - term.cost(p) == pytest.approx(term.cost(q[10:15], 10) - term.cost(p[10:15], 10), rel=1e-12)
    assert term.cost(p) == pytest.approx(term.cost(p[:12], 0) + term.cost(p[11:], 11), rel=1e-12)
    assert term.cost(p) == pytest.approx(term.terms(p, np.zeros((30, 2, 3, 4)))[0], rel=1e-12)


def test_a_spike_into_the_other_minimum_is_put_back_and_a_true_one_is_kept() -> None:
    tilt, data, _, solve = _toy()
    x = np.ones((30, 1))
    x[15:17] = -1.0  # frames 15 and 16 in the other minimum: equally good data, a jump the penalty pays for
    weights = np.array([0.5])

    def positions(xs: np.ndarray) -> np.ndarray:
        return np.concatenate([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)[:, None, :]

    def temporal(xs: np.ndarray, a: int, b: int) -> float:
        return local_acceleration_cost(xs, a, b, weights, 2.0)

    group = SpikeGroup("x", np.array([0]), np.array([0]), 1.0)
    out, kept = repair_spikes(x, [group], positions, solve, data, temporal, share=0.5)
    assert [(r.group, r.start, r.stop) for r in kept] == [("x", 15, 17)]
    np.testing.assert_allclose(out, 1.0, atol=1e-9)
    # where the data prefer -1 by more than the jump costs (here 4.6), the spike is the answer: kept, although the
    # restart found the minimum on the +1 side
    x = np.ones((30, 1))
    x[15] = -1.0
    tilt[15] = 0.8
    near, _ = solve(np.ones((1, 1)), np.array([15]))
    assert 0.5 < near[0, 0] < 1.0  # a minimum of its own near +1
    frame = np.array([15])
    assert data(near, frame)[0] - data(np.array([[-1.0]]), frame)[0] > 6.0
    out, kept = repair_spikes(x, [group], positions, solve, data, temporal, share=0.5)
    assert kept == [] and np.array_equal(out, x)


def test_the_groups_are_the_body_and_the_limbs_with_their_lengths(frontal: synthetic.SyntheticCapture) -> None:
    """On the default skeleton: the whole body and four limbs; a leg's length is its thigh and shank in the rest
    pose (the skeleton's own forward kinematics), its unknowns those of the hip and knee joints."""
    from solver.spikes import spike_groups

    model = solver.build_model(frontal.motion.skeleton, frontal.layout)
    groups = {g.name: g for g in spike_groups(model)}
    assert set(groups) == {"body", "left_arm", "right_arm", "left_leg", "right_leg"}
    skeleton = frontal.motion.skeleton
    rest = bvh.Motion(skeleton, 1.0, np.zeros((1, skeleton.num_channels))).world_positions()[0]
    entries = model.joint_map.as_dict()
    # a keypoint is its joint's position plus its offset (world rotations are the identity at rest)
    hip, knee, ankle = (
        rest[skeleton.names.index(entries[f"left_{k}"].joint)] + entries[f"left_{k}"].offset
        for k in ("hip", "knee", "ankle")
    )
    assert groups["left_leg"].length == pytest.approx(
        np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee), rel=1e-9
    )
    hip, knee = (skeleton.names.index(entries[f"left_{k}"].joint) for k in ("hip", "knee"))
    slot = {int(j): i for i, j in enumerate(model.free)}
    expected = sorted(6 + 3 * slot[j] + a for j in (hip, knee) for a in range(3))
    assert sorted(groups["left_leg"].columns.tolist()) == expected
    assert groups["body"].columns.size == 6 + 3 * model.num_free


# --- on a fit ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def frontal() -> synthetic.SyntheticCapture:
    """The built-in walk seen from the front (toward the camera), 40 frames at 30 fps, no noise."""
    motion = synthetic.builtin_motion("walk", duration=40 / 30.0, fps=30.0)
    return synthetic.make_capture(motion, azimuth_deg=0.0, noise=synthetic.NoiseConfig(occlusion=False))


def test_a_leg_left_in_its_depth_flip_for_two_frames_comes_back(frontal: synthetic.SyntheticCapture) -> None:
    """The whole-sequence solve (`solver.fit._sequence_solve`) from the truth with the left leg of two frames in
    its other minimum (the shank mirrored in depth, solved there: it reprojects as well): alone it keeps the foot
    there; with the spike repair the ankle comes back to within 30 mm of the truth, as close as the rest."""
    from bvh.rotations import matrix_to_axis_angle
    from solver.flips import limb_flip_starts
    from solver.objective import camera_arrays

    fit_module = importlib.import_module("solver.fit")
    cap = frontal
    config = solver.FitConfig()
    model = solver.build_model(cap.motion.skeleton, cap.layout)
    _, solves = fit_module._solves(model, config, cap.layout.name)
    pos, rot = cap.motion.world_transforms()
    local = cap.motion.local_rotations()
    n = cap.motion.num_frames
    x_true = np.zeros((n, 6 + 3 * model.num_free))
    x_true[:, :3] = pos[:, model.root]
    x_true[:, 6:] = matrix_to_axis_angle(local[:, model.free]).reshape(n, -1)
    r_true = rot[:, model.root]
    names = list(model.joint_map.as_dict())
    ankle = names.index("left_ankle")
    xy = cap.clean.xy[:, model.kp_index]
    w = np.full(xy.shape[:2], 16.0)  # a clean track's data gain (`FitConfig.noise_weighting`)
    cam = camera_arrays(cap.camera)

    def ankles(x: np.ndarray, r: np.ndarray) -> np.ndarray:
        _, p, q = fit_module.world_pose(model, x, r)
        return bvh.transform_points(p, q, model.kp_joint, model.kp_offset)[:, ankle]

    # the shank's mirror, solved per frame: a minimum of its own; the two neighbouring frames where it moves the
    # ankle farthest are the spike
    flip = next(s for s in limb_flip_starts(model, x_true, r_true, cap.camera.position) if s.limb == "left_knee")
    x_f, r_f, _ = fit_module._independent_frames(solves, flip.x, r_true, fit_module._observed(solves.obj, xy, w), cam)
    away = np.linalg.norm(ankles(x_f, r_f) - ankles(x_true, r_true), axis=-1)
    pair = np.minimum(away[5:-6], away[6:-5])
    f = 5 + int(np.argmax(pair))
    assert pair.max() > 0.3  # metres: a foot far toward the camera or away, as in the round trip
    x_all, r_all = x_true.copy(), r_true.copy()
    x_all[f : f + 2], r_all[f : f + 2] = x_f[f : f + 2], r_f[f : f + 2]
    truth = ankles(x_true, r_true)

    out = {}
    for repair in (False, True):
        cfg = solver.FitConfig(spike_repair=repair, contact_speed=0.0)
        trans, delta, r_root, _, _, share = fit_module._sequence_solve(
            solves, model, cfg, x_all, r_all, fit_module._observed(solves.obj, xy, w), cam, 30.0, 1.0 / 256.0, 0.0
        )
        x = np.concatenate([trans, np.zeros((n, 3)), delta], axis=1)
        out[repair] = (np.linalg.norm(ankles(x, r_root) - truth, axis=-1), share)
    error, share = out[False]
    assert error[f : f + 2].min() > 0.2 and share == 0.0  # the sequence solve alone keeps the spike
    error, share = out[True]
    assert error[f : f + 2].max() < 0.03
    assert np.delete(error, [f, f + 1]).max() < 0.03  # (the acceleration penalty smooths the truth by as much)
    assert 2.0 / n - 1e-9 <= share <= 5.0 / n + 1e-9  # the two frames (a run through them of up to five)
