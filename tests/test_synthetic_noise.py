"""The noise model: statistics as configured (within 3 standard errors), reproducible from the seed, scores that
reflect the noise, self-occlusion behind the torso."""

from __future__ import annotations

import numpy as np
import pytest

import synthetic
from capture import COCO17


@pytest.fixture(scope="module")
def clean():
    motion = synthetic.builtin_motion("walk", duration=10.0, fps=30.0)  # 300 frames x 17 keypoints
    return synthetic.make_capture(
        motion,
        placement=synthetic.CameraPlacement(azimuth_deg=30.0, width=640, height=480),
        noise=synthetic.NoiseConfig(),
    )


def _noisy(capture, **kw):
    config = synthetic.NoiseConfig(**kw)
    return synthetic.add_noise(capture.clean, config, points_cam=capture.camera.to_camera(capture.points_world))


def _within(rate: float, p: float, n: int) -> bool:
    return abs(rate - p) <= 3.0 * np.sqrt(p * (1 - p) / n)


def test_no_noise_is_the_clean_track_with_score_one(clean):
    noisy, truth = _noisy(clean, occlusion=False)
    assert np.array_equal(noisy.xy, clean.clean.xy) and np.all(noisy.score == 1.0)
    assert not truth.swapped.any() and not truth.dropped.any() and not truth.outlier.any()


def test_pixel_noise_std_matches(clean):
    sigma = 2.5
    noisy, truth = _noisy(clean, pixel_sigma=sigma, occlusion=False)
    err = (noisy.xy - clean.clean.xy).reshape(-1)
    n = err.size
    std = float(np.sqrt(np.mean(err**2)))
    assert abs(std - sigma) <= 3.0 * sigma / np.sqrt(2 * n)  # standard error of a std estimate
    assert abs(float(err.mean())) <= 3.0 * sigma / np.sqrt(n)
    np.testing.assert_allclose(noisy.xy - clean.clean.xy, truth.error)
    # scores fall with the actual error
    e = np.linalg.norm(noisy.xy - clean.clean.xy, axis=-1).reshape(-1)
    s = noisy.score.reshape(-1)
    assert np.all((s >= 0) & (s <= 1))
    assert np.mean(s[e > 2 * sigma]) < np.mean(s[e < 0.5 * sigma]) - 0.1


def test_dropout_outlier_and_swap_rates(clean):
    p_drop, p_out, p_swap, p_limb = 0.1, 0.05, 0.2, 0.3
    noisy, truth = _noisy(clean, dropout=p_drop, outliers=p_out, swaps=p_swap, limb_swaps=p_limb, seed=7)
    frames, k = noisy.xy.shape[:2]
    assert _within(truth.dropped.mean(), p_drop, frames * k)
    assert np.array_equal(~np.isfinite(noisy.xy[..., 0]), truth.dropped)
    kept = ~truth.dropped
    assert _within(truth.outlier.mean(), p_out, frames * k)
    assert _within(truth.swapped.mean(), p_swap, frames)
    assert _within(np.mean(truth.limb_swapped >= 0), p_limb, frames)
    # swapped frames hold the mirror labels
    flip = COCO17.flip_permutation
    f = np.nonzero(truth.swapped & (truth.limb_swapped < 0))[0][0]
    ok = kept[f] & ~truth.outlier[f]
    assert np.array_equal(noisy.xy[f][ok], clean.clean.xy[f][flip][ok])
    # a limb-swapped frame (no whole-body swap) trades exactly one limb's labels
    g = np.nonzero(~truth.swapped & (truth.limb_swapped >= 0))[0][0]
    moved = np.nonzero(truth.source[g] != np.arange(k))[0]
    names = {COCO17.keypoints[i].split("_", 1)[1] for i in moved}
    assert names in ({"elbow", "wrist"}, {"knee", "ankle"})
    # outliers are anywhere in the image, with low scores
    out = truth.outlier & kept
    assert np.all((noisy.xy[out] >= 0) & (noisy.xy[out] <= [640, 480]))
    assert noisy.score[out].max() < 0.5 and np.nanmin(noisy.score[kept & ~out]) == 1.0


def test_reproducible_from_the_seed(clean):
    kw = dict(pixel_sigma=1.0, dropout=0.05, outliers=0.02, swaps=0.05, limb_swaps=0.05)
    a, ta = _noisy(clean, seed=11, **kw)
    b, tb = _noisy(clean, seed=11, **kw)
    c, _ = _noisy(clean, seed=12, **kw)
    assert np.array_equal(a.xy, b.xy, equal_nan=True) and np.array_equal(a.score, b.score, equal_nan=True)
    assert np.array_equal(ta.source, tb.source)
    assert not np.array_equal(a.xy, c.xy, equal_nan=True)


def test_self_occlusion_behind_the_torso():
    motion = synthetic.builtin_motion("walk", duration=2.0, fps=15.0)
    names = COCO17.keypoints
    for azimuth, far in ((90.0, "right_"), (-90.0, "left_")):
        side = synthetic.make_capture(
            motion,
            placement=synthetic.CameraPlacement(azimuth_deg=azimuth, width=640, height=480),
        )
        truth = side.noise_truth
        assert truth.occluded.any()
        occ_scores = side.noisy.score[truth.occluded]
        assert np.all((occ_scores >= 0.1) & (occ_scores <= 0.4))
        assert np.all(side.noisy.score[~truth.occluded & side.clean.valid] == 1.0)
        # seen from one side, only the far side's limbs hide behind the torso; the torso corners never do
        hidden = {names[k] for k in np.nonzero(truth.occluded.any(axis=0))[0]}
        assert hidden and all(n.startswith(far) for n in hidden), hidden
        corners = [names.index(n) for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]
        assert not truth.occluded[:, corners].any()
    front = synthetic.make_capture(
        synthetic.builtin_motion("arm_raises", duration=2.0, fps=10.0),
        placement=synthetic.CameraPlacement(width=640, height=480),
    )
    assert not front.noise_truth.occluded.any()  # seen from the front nothing is behind the torso
    # with pixel noise, occluded keypoints get twice the noise
    config = synthetic.NoiseConfig(pixel_sigma=1.0, seed=2)
    cap = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(azimuth_deg=90.0, width=640, height=480), noise=config
    )
    err = cap.noise_truth.error
    occ = cap.noise_truth.occluded & cap.clean.valid
    vis = ~cap.noise_truth.occluded & cap.clean.valid
    assert np.std(err[occ]) > 1.5 and np.std(err[vis]) < 1.2


def test_bad_noise_values():
    with pytest.raises(synthetic.SyntheticError, match="between 0 and 1"):
        synthetic.NoiseConfig(dropout=1.5)
    with pytest.raises(synthetic.SyntheticError, match=">= 0"):
        synthetic.NoiseConfig(pixel_sigma=-1.0)


@pytest.mark.parametrize("fps", [30.0, 60.0])
def test_drift_is_a_slow_error_of_the_configured_std_and_correlation_time(clean, fps: float) -> None:
    """Drift: per keypoint and axis, std ``drift_sigma`` and correlation ``exp(-lag / (drift_seconds * fps))``
    between frames (pooled over 17 x 2 series of 300 frames; bounds of about 3 standard errors for series so
    persistent); the scores and every other choice of the seed are those of the same config without drift."""
    from dataclasses import replace

    sigma, seconds = 3.0, 0.2
    track = replace(clean.clean, fps=fps)
    cam_points = clean.camera.to_camera(clean.points_world)
    kw = {"pixel_sigma": 1.0, "dropout": 0.05, "seed": 4}
    plain, plain_truth = synthetic.add_noise(track, synthetic.NoiseConfig(**kw), points_cam=cam_points)
    drifted, truth = synthetic.add_noise(
        track, synthetic.NoiseConfig(drift_sigma=sigma, drift_seconds=seconds, **kw), points_cam=cam_points
    )
    assert np.array_equal(truth.dropped, plain_truth.dropped)
    np.testing.assert_array_equal(drifted.score, plain.score)
    d = (drifted.xy - plain.xy)[~truth.dropped]  # the drift alone where present
    np.testing.assert_allclose((drifted.xy - track.xy)[~truth.dropped], truth.error[~truth.dropped])
    assert float(np.sqrt(np.mean(d**2))) == pytest.approx(sigma, rel=0.15)

    series = (truth.error - plain_truth.error).transpose(1, 2, 0).reshape(-1, track.num_frames)  # [34, frames]
    lag_frames = seconds * fps

    def corr(h: int) -> float:
        return float(np.sum(series[:, :-h] * series[:, h:]) / np.sum(series[:, :-h] ** 2))

    assert corr(1) == pytest.approx(np.exp(-1.0 / lag_frames), abs=0.03)
    h = round(lag_frames)
    assert corr(h) == pytest.approx(np.exp(-h / lag_frames), abs=0.12)
    assert abs(corr(8 * h)) < 0.15  # forgotten after several correlation times


def test_drift_settings_are_checked() -> None:
    with pytest.raises(synthetic.SyntheticError, match="drift must be >= 0"):
        synthetic.NoiseConfig(drift_sigma=-1.0)
    with pytest.raises(synthetic.SyntheticError, match="drift time must be a positive"):
        synthetic.NoiseConfig(drift_sigma=1.0, drift_seconds=0.0)
