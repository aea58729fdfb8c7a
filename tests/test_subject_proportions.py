"""The subject's proportions: segment lengths measured on skeletons, skeletons rebuilt to lengths, and the lengths
the learned prior measures from synthetic captures of people built unlike the built-in skeleton (known truth)."""

from __future__ import annotations

import numpy as np
import pytest

import bvh
import solver
import synthetic
from capture import COCO17
from solver.proportions import HUMAN_RANGE, body_scale_of, bounded


def _default_lengths():
    return solver.segment_lengths(bvh.default_skeleton(), synthetic.default_joint_map(bvh.default_motion()))


def test_solver_and_synthetic_measure_alike():
    m = bvh.default_motion()
    jm = synthetic.default_joint_map(m)
    props = synthetic.random_proportions(np.random.default_rng(1))
    sk = synthetic.proportioned(m, props, jm).skeleton
    mine, theirs = solver.segment_lengths(sk, jm), synthetic.segment_lengths(sk, jm)
    assert mine.keys() == theirs.keys() == set(solver.SEGMENTS)
    for k in mine:
        assert mine[k] == pytest.approx(theirs[k], rel=1e-12)


def test_with_lengths_reaches_the_lengths_asked_for():
    sk = bvh.default_skeleton()
    jm = synthetic.default_joint_map(bvh.default_motion())
    base = _default_lengths()
    rng = np.random.default_rng(3)
    want = {k: v * rng.uniform(0.85, 1.15) for k, v in base.items()}
    rebuilt = solver.with_lengths(sk, jm, want)
    got = solver.segment_lengths(rebuilt, jm)
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-4), k
    assert rebuilt.names == sk.names and rebuilt.channels == sk.channels
    # left and right alike
    for left in ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftArm", "LeftForeArm", "LeftHand"):
        i, j = sk.index(left), sk.index(left.replace("Left", "Right"))
        assert np.linalg.norm(rebuilt.offsets[i]) == pytest.approx(np.linalg.norm(rebuilt.offsets[j]))


def test_bounded_keeps_human_ranges():
    base = _default_lengths()
    odd = dict(base, forearm=base["forearm"] * 3.0, neck=base["neck"] * 0.2)
    out = bounded(odd, base)
    assert body_scale_of(out) == pytest.approx(body_scale_of(odd))
    share = {k: out[k] / body_scale_of(out) / (base[k] / body_scale_of(base)) for k in out}
    assert all(HUMAN_RANGE[0] - 1e-9 <= v <= HUMAN_RANGE[1] + 1e-9 for v in share.values())
    assert share["forearm"] == pytest.approx(HUMAN_RANGE[1], rel=0.05)


def test_measured_lengths_are_nearer_the_truth_than_the_built_in_skeleton():
    """Three people built otherwise, filmed walking and squatting: the prior's lengths (scale-free: relative to the
    body scale) within 8% (median over segments and people), and nearer than the built-in skeleton's."""
    base = _default_lengths()
    errors, built_in = [], []
    for seed, (motion, azimuth) in enumerate((("walk", 20.0), ("squat", 50.0), ("arm_raises", -30.0))):
        m = synthetic.builtin_motion(motion, duration=2.0, fps=30.0, seed=seed)
        props = synthetic.random_proportions(np.random.default_rng([seed, 99]))
        noise = synthetic.NoiseConfig(pixel_sigma=1.0, seed=seed)
        cap = synthetic.make_capture(m, placement=synthetic.CameraPlacement(azimuth_deg=azimuth), noise=noise,
                                     proportions=props)  # fmt: skip
        truth = solver.segment_lengths(cap.motion.skeleton, cap.joint_map)
        got = solver.measure_subject(cap.noisy, bvh.default_skeleton()).as_dict()
        assert body_scale_of(got) == pytest.approx(body_scale_of(base))  # the built-in size without a stature
        t, g = body_scale_of(truth), body_scale_of(got)
        errors += [abs(got[k] / g / (truth[k] / t) - 1) for k in truth]
        built_in += [abs(base[k] / body_scale_of(base) / (truth[k] / t) - 1) for k in truth]
    assert np.median(errors) < 0.08, np.median(errors)
    assert np.median(errors) < np.median(built_in), (np.median(errors), np.median(built_in))


def test_a_layout_without_the_body_points_is_refused():
    track = synthetic.make_capture(bvh.default_motion(), layout=COCO17).clean
    bad = track.__class__(track.layout, track.xy * np.nan, track.score * 0, track.fps, track.width, track.height)
    with pytest.raises(solver.SolverError, match="must be seen"):
        solver.measure_subject(bad, bvh.default_skeleton())
