"""2D filtering: Butterworth and OneEuro against analytic gains, zero phase, NaN gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture import COCO17, CaptureError, Track2D, butterworth, fill_gaps, one_euro


def sine_track(freq_hz: float, fps: float, frames: int, amplitude: float = 50.0, phase: float = 0.3) -> Track2D:
    """x of every keypoint = 300 + amplitude sin(2 pi f t + phase); y a slower sine; scores 0.8."""
    t = np.arange(frames) / fps
    xy = np.empty((frames, COCO17.num_keypoints, 2))
    xy[..., 0] = (300.0 + amplitude * np.sin(2 * np.pi * freq_hz * t + phase))[:, None]
    xy[..., 1] = (200.0 + 10.0 * np.sin(2 * np.pi * 0.2 * t))[:, None]
    return Track2D(COCO17, xy, np.full(xy.shape[:2], 0.8), fps, 640, 480)


def fit_sine(values: np.ndarray, fps: float, freq_hz: float) -> tuple[float, float]:
    """Amplitude and phase of the ``freq_hz`` component of ``values`` (least squares with an offset)."""
    t = np.arange(len(values)) / fps
    w = 2 * np.pi * freq_hz
    basis = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], axis=1)
    (s, c, _), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return float(math.hypot(s, c)), float(math.atan2(c, s))


def middle(track: Track2D, frames: int) -> slice:
    return slice(frames // 4, 3 * frames // 4)  # away from the start-up transients at both ends


def butterworth_digital_power_gain(f: float, fc: float, order: int, fps: float) -> float:
    """|H|^2 of the bilinear-transform Butterworth (scipy.signal.butter): frequencies pre-warped by tan."""
    ratio = math.tan(math.pi * f / fps) / math.tan(math.pi * fc / fps)
    return 1.0 / (1.0 + ratio ** (2 * order))


# --- Butterworth ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("freq", [1.0, 3.0, 6.0, 9.0, 12.0])
def test_butterworth_gain_is_the_squared_butterworth_gain(freq: float) -> None:
    fps, frames = 100.0, 2000
    track = sine_track(freq, fps, frames)
    out = butterworth(track, cutoff_hz=6.0, order=4)
    mid = middle(track, frames)
    amp_in, phase_in = fit_sine(track.xy[mid, 0, 0], fps, freq)
    amp_out, phase_out = fit_sine(out.xy[mid, 0, 0], fps, freq)
    expected = butterworth_digital_power_gain(freq, 6.0, 4, fps)
    assert amp_out / amp_in == pytest.approx(expected, rel=2e-3, abs=1e-5)
    if expected > 1e-3:
        assert abs(phase_out - phase_in) < 1e-3  # zero phase: no lag


def test_butterworth_matches_the_analog_formula_when_sampled_fast() -> None:
    """At 1000 fps the pre-warping is negligible: gain = 1 / (1 + (f / fc)^(2n)) (the analog gain squared)."""
    fps, frames = 1000.0, 8000
    for freq, order in ((3.0, 4), (12.0, 4), (10.0, 2)):
        track = sine_track(freq, fps, frames)
        out = butterworth(track, cutoff_hz=6.0, order=order)
        mid = middle(track, frames)
        gain = fit_sine(out.xy[mid, 0, 0], fps, freq)[0] / fit_sine(track.xy[mid, 0, 0], fps, freq)[0]
        analog = (1.0 / math.sqrt(1.0 + (freq / 6.0) ** (2 * order))) ** 2
        assert gain == pytest.approx(analog, rel=0.01)


def test_butterworth_has_no_lag_on_a_bump() -> None:
    fps, frames = 60.0, 301
    t = np.arange(frames) / fps
    bump = 100.0 * np.exp(-(((t - 2.5) / 0.3) ** 2))  # peak at frame 150
    xy = np.zeros((frames, 17, 2))
    xy[..., 0] = bump[:, None]
    track = Track2D(COCO17, xy, np.ones((frames, 17)), fps, 640, 480)
    out = butterworth(track)
    assert int(np.argmax(out.xy[:, 0, 0])) == 150
    # symmetric in, symmetric out (a causal filter would skew the bump to later frames)
    np.testing.assert_allclose(out.xy[140:161, 0, 0], out.xy[160:139:-1, 0, 0], atol=1e-6)


def test_butterworth_cutoff_and_order_checked() -> None:
    track = sine_track(1.0, 30.0, 100)
    with pytest.raises(CaptureError, match=r"Nyquist frequency 15 Hz"):
        butterworth(track, cutoff_hz=15.0)
    with pytest.raises(CaptureError, match="cut-off"):
        butterworth(track, cutoff_hz=-1.0)
    with pytest.raises(CaptureError, match="order must be a whole number from 1 to 10"):
        butterworth(track, order=0)
    with pytest.raises(CaptureError, match="max_gap"):
        butterworth(track, max_gap=-1)


# --- OneEuro ----------------------------------------------------------------------------------------------------
def ema_power_gain(f: float, min_cutoff: float, fps: float) -> float:
    """|H|^2 of y[n] = a x[n] + (1 - a) y[n-1], a = 1 / (1 + fps / (2 pi fc)): one pass forward, one backward."""
    a = 1.0 / (1.0 + fps / (2 * math.pi * min_cutoff))
    w = 2 * math.pi * f / fps
    return a * a / (1.0 - 2.0 * (1.0 - a) * math.cos(w) + (1.0 - a) ** 2)


@pytest.mark.parametrize("freq", [0.5, 2.0, 8.0])
def test_one_euro_without_beta_is_a_zero_phase_exponential_smoother(freq: float) -> None:
    fps, frames = 100.0, 2000
    track = sine_track(freq, fps, frames)
    out = one_euro(track, min_cutoff=2.0, beta=0.0)
    mid = middle(track, frames)
    amp_in, phase_in = fit_sine(track.xy[mid, 0, 0], fps, freq)
    amp_out, phase_out = fit_sine(out.xy[mid, 0, 0], fps, freq)
    assert amp_out / amp_in == pytest.approx(ema_power_gain(freq, 2.0, fps), rel=1e-3)
    assert abs(phase_out - phase_in) < 1e-3


def test_one_euro_beta_lets_fast_motion_through() -> None:
    fps, frames = 100.0, 1000
    track = sine_track(5.0, fps, frames, amplitude=100.0)
    mid = middle(track, frames)
    gains = []
    for beta in (0.0, 0.01, 1.0):
        out = one_euro(track, min_cutoff=1.0, beta=beta)
        gains.append(fit_sine(out.xy[mid, 0, 0], fps, 5.0)[0] / 100.0)
    assert gains[0] == pytest.approx(ema_power_gain(5.0, 1.0, fps), rel=1e-3)
    assert gains[0] < gains[1] < gains[2]
    assert 0.9 < gains[2] < 1.01  # the adaptive (non-linear) filter may overshoot the fundamental a little


def test_one_euro_parameters_checked() -> None:
    track = sine_track(1.0, 30.0, 50)
    for kwargs, message in (
        ({"min_cutoff": 0.0}, "min_cutoff must be a positive frequency"),
        ({"d_cutoff": -1.0}, "d_cutoff must be a positive frequency"),
        ({"beta": -0.1}, "beta must be a number >= 0"),
        ({"max_gap": 1.5}, "max_gap must be a whole number"),
    ):
        with pytest.raises(CaptureError, match=message):
            one_euro(track, **kwargs)


# --- gaps -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flt", [butterworth, one_euro])
def test_short_gaps_filled_long_gaps_kept(flt) -> None:
    fps, frames = 50.0, 400
    track = sine_track(0.5, fps, frames)
    truth = track.xy.copy()
    xy, score = track.xy.copy(), track.score.copy()
    xy[100:105, 0] = np.nan  # 5 frames: filled (max_gap 10)
    xy[200:230, 0] = np.nan  # 30 frames: stays missing
    xy[:7, 1] = np.nan  # at the start: nothing to interpolate from, stays missing
    xy[395:, 2] = np.nan  # at the end: stays missing
    xy[300, 3] = np.nan  # one frame
    score[99, 0], score[105, 0] = 0.4, 0.6
    gappy = track.with_values(xy, score)
    out = flt(gappy)
    assert out is not gappy and out.layout is COCO17 and out.fps == fps
    assert np.isnan(out.xy[200:230, 0]).all() and np.isnan(out.score[200:230, 0]).all()
    assert np.isnan(out.xy[:7, 1]).all() and np.isnan(out.xy[395:, 2]).all()
    missing = np.zeros((frames, 17), bool)
    missing[200:230, 0] = missing[:7, 1] = missing[395:, 2] = True
    assert np.isfinite(out.xy[~missing]).all()
    # filled frames follow the slow sine closely (linear fill of 5 frames of a 0.5 Hz sine, then smoothing)
    np.testing.assert_allclose(out.xy[100:105, 0], truth[100:105, 0], atol=0.5)
    np.testing.assert_allclose(out.xy[300, 3], truth[300, 3], atol=0.5)
    np.testing.assert_allclose(out.score[100:105, 0], np.linspace(0.4, 0.6, 7)[1:-1])
    assert np.isnan(gappy.xy[100, 0]).all()  # the input is untouched


def test_fill_gaps_interpolates_linearly_and_only_interior_runs() -> None:
    values = np.array([np.nan, 1.0, np.nan, np.nan, 4.0, np.nan, np.nan, np.nan, 8.0, np.nan])
    out = fill_gaps(values, max_gap=2)
    np.testing.assert_array_equal(out, [np.nan, 1.0, 2.0, 3.0, 4.0, np.nan, np.nan, np.nan, 8.0, np.nan])
    np.testing.assert_array_equal(fill_gaps(values, max_gap=3)[5:8], [5.0, 6.0, 7.0])
    assert np.isnan(values[2])  # a new array


@pytest.mark.parametrize("flt", [butterworth, one_euro])
def test_tiny_stretches_between_gaps_survive(flt) -> None:
    xy = np.full((60, 17, 2), np.nan)
    xy[5] = 10.0  # one frame alone
    xy[30:33] = 20.0  # three frames
    track = Track2D(COCO17, xy, np.ones((60, 17)), 30.0, 640, 480)
    out = flt(track, max_gap=2)
    np.testing.assert_allclose(out.xy[5], 10.0)
    np.testing.assert_allclose(out.xy[30:33], 20.0, atol=1e-9)
    assert np.isnan(out.xy[6:30]).all()


@pytest.mark.parametrize("flt", [butterworth, one_euro])
def test_empty_track(flt) -> None:
    track = Track2D(COCO17, np.zeros((0, 17, 2)), np.zeros((0, 17)), 30.0, 640, 480)
    assert flt(track).num_frames == 0
