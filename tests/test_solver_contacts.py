"""Foot contacts (`solver.contacts`): which ankles the whole-sequence solve holds still.

Stillness on constructed tracks whose still and moving frames are known; the 3D speed gate; the held pairs of a
synthetic capture against the truth's own ankle speeds.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import synthetic
from capture import COCO17
from capture.filtering import butterworth
from solver.contacts import MAX_SPEED, NOISE_RADIUS, RADIUS, WINDOW_S, contact_points, detect_contacts, still_frames
from solver.diagnostics import frame_runs

FPS = 30.0


def _still_moving_still(noise: float = 0.3) -> np.ndarray:
    """A point ``[90, 2]`` px: still at (100, 100) for frames 0-29, moving 5 px per frame for 30-59, still after."""
    rng = np.random.default_rng(0)
    x = np.full(90, 100.0)
    x[30:60] = 100.0 + 5.0 * np.arange(1, 31)
    x[60:] = x[59]
    return np.stack([x, np.full(90, 100.0)], axis=1) + noise * rng.normal(size=(90, 2))


def test_still_frames_are_the_still_runs_and_not_the_motion() -> None:
    xy = _still_moving_still()
    still = still_frames(xy, np.ones(90, bool), np.full(90, 3.0), window=6)
    assert still[:29].all() and still[61:].all()
    assert not still[31:59].any()  # 5 px a frame leaves a 3 px radius within two frames


def test_a_missing_point_or_a_tight_radius_is_not_still() -> None:
    xy = _still_moving_still()
    valid = np.ones(90, bool)
    valid[10] = False
    still = still_frames(xy, valid, np.full(90, 3.0), window=6)
    assert not still[10] and still[:5].all()  # windows through the gap are not still; those before it are
    assert not still_frames(xy, np.ones(90, bool), np.full(90, 0.2), window=6).any()  # noise 0.3 px beats 0.2


def _layout_track(ankle: np.ndarray, torso_px: float = 100.0) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """COCO-17 points ``[frames, 17, 2]``: both ankles at ``ankle [frames, 2]`` (the right 50 px to the side), a
    torso ``torso_px`` tall, the other keypoints fixed."""
    names = list(COCO17.keypoints)
    n = ankle.shape[0]
    xy = np.zeros((n, len(names), 2))
    for k, (x, y) in {"left_shoulder": (90, 0), "right_shoulder": (110, 0), "left_hip": (95, torso_px)}.items():
        xy[:, names.index(k)] = (x, y)
    xy[:, names.index("right_hip")] = (105, torso_px)
    xy[:, names.index("left_ankle")] = ankle
    xy[:, names.index("right_ankle")] = ankle + (50.0, 0.0)
    return xy, np.ones((n, len(names))), names


def test_contacts_scale_with_the_torso_and_the_3d_speed_gates_them() -> None:
    ankle = _still_moving_still()
    xy, weight, names = _layout_track(ankle)
    found = detect_contacts(xy, weight, names, FPS, noise_px=0.1)
    assert found is not None
    assert [names[i] for i in found.points] == ["left_ankle", "right_ankle"]
    window = round(WINDOW_S * FPS)
    still = still_frames(ankle, np.ones(90, bool), np.full(90, RADIUS * 100.0), window)  # the torso: 100 px
    np.testing.assert_array_equal(found.held[:, 0], still[1:] & still[:-1])
    # a torso of 0.18 / RADIUS px (a radius of 0.18 px): nothing is still any more (the ankle's noise is 0.3 px)
    small, _, _ = _layout_track(ankle, torso_px=0.18 / RADIUS)
    assert not detect_contacts(small, weight, names, FPS, noise_px=0.1).held.any()
    # ... but a noisy track widens the radius to NOISE_RADIUS times its noise
    assert detect_contacts(small, weight, names, FPS, noise_px=3.0 / NOISE_RADIUS).held[:25].all()
    # the per-frame solves' 3D speed: fast from frame 70 on (a foot swung along the viewing ray), one spike at 10
    speed = np.zeros((89, 2))
    speed[70:] = 2.0 * MAX_SPEED
    speed[10] = 100.0 * MAX_SPEED
    gated = detect_contacts(xy, weight, names, FPS, noise_px=0.1, speed=speed)
    assert not gated.held[72:].any() and gated.held[61:67].all()
    np.testing.assert_array_equal(gated.held[:25], found.held[:25])  # a one-frame jump does not move the median


def test_no_ankles_or_no_torso_means_no_contacts() -> None:
    xy, weight, names = _layout_track(_still_moving_still())
    assert detect_contacts(xy[:, :15], weight[:, :15], names[:15], FPS, 0.1) is None  # no ankles mapped
    no_torso = weight.copy()
    no_torso[:, names.index("left_hip")] = 0.0
    assert detect_contacts(xy, no_torso, names, FPS, 0.1) is None


@pytest.mark.parametrize("motion", ["walk", "arm_raises"])
def test_held_ankles_of_a_synthetic_capture_stand_still_in_the_truth(motion: str) -> None:
    """Seen from the side with realistic noise: every frame pair where the truth's ankle stands still (under 5 cm/s)
    is held, and the held pairs' truth ankle speed is low (the swing of a walk is never held)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", synthetic.SyntheticWarning)
        cap = synthetic.make_capture(
            synthetic.builtin_motion(motion, duration=3.5, fps=FPS),
            placement=synthetic.CameraPlacement(azimuth_deg=90.0, width=1280, height=720),
            noise=synthetic.NoiseConfig(pixel_sigma=2.0, dropout=0.0),
        )
    track = butterworth(cap.noisy, cutoff_hz=8.0)
    names = list(track.layout.keypoints)
    weight = np.isfinite(track.xy[..., 0]).astype(float)
    found = detect_contacts(np.nan_to_num(track.xy), weight, names, FPS, noise_px=1.0)
    feet = [names.index(k) for k in ("left_ankle", "right_ankle")]
    speed = np.linalg.norm(np.diff(cap.points_world[:, feet], axis=0), axis=-1) * FPS  # m/s
    assert found.held[speed < 0.05].mean() > 0.95
    assert np.median(speed[found.held]) < 0.2
    assert not found.held[speed > 1.0].any()


def test_frame_runs_are_inclusive_first_last_pairs() -> None:
    assert frame_runs(np.array([False, True, True, False, True])) == [[1, 2], [4, 4]]
    assert frame_runs(np.ones(3, bool)) == [[0, 2]] and frame_runs(np.zeros(4, bool)) == []


def test_the_heel_and_toes_are_held_where_the_layout_has_them() -> None:
    from capture import BLAZEPOSE33, HALPE26

    def held(layout, drop=()) -> list[str]:
        names = [k for k in layout.keypoints if k not in drop]
        return [names[i] for i in contact_points(names)]

    assert held(COCO17) == ["left_ankle", "right_ankle"]
    assert held(HALPE26) == ["left_heel", "left_big_toe", "right_heel", "right_big_toe"]
    assert held(BLAZEPOSE33) == ["left_heel", "left_foot_index", "right_heel", "right_foot_index"]
    assert held(HALPE26, drop=("right_heel",)) == ["left_heel", "left_big_toe", "right_ankle"]  # per side
