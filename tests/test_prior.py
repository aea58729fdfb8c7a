"""The learned prior (`solver.prior`): its input features, the training cameras' handedness, its training (a tiny
model's loss falls), the weights file (round trip, one-line errors) and the shipped model on a held-out motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

from capture import COCO17
from solver.prior import features
from solver.prior.cameras import CameraRanges, look_at, random_cameras

DATA = SHARED / "data"


def test_features_do_not_depend_on_the_image_size_the_focal_length_or_where_the_body_is() -> None:
    """The same 3D points seen by two pinhole cameras that differ in focal length, principal point and image size
    (and so in pixels) give the same features: the lifter sees camera-normalised coordinates."""
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(27, 17, 3)) * 0.3 + np.array([0.2, 0.1, 4.0])
    valid = rng.random((27, 17)) > 0.1
    xn = pts[..., :2] / pts[..., 2:3]
    feats = []
    for f, cx, cy in ((800.0, 640.0, 360.0), (2400.0, 100.0, 1500.0)):
        px = xn * f + np.array([cx, cy])
        feats.append(features.window_features(features.normalised(px, f, f, cx, cy), valid))
    np.testing.assert_allclose(feats[0], feats[1], atol=1e-5)
    assert feats[0].shape == (27, features.FEATURES)
    # missing keypoints are zero with a zero flag; the mid-hip of every frame is the origin of its pose
    pose = feats[0][..., : 2 * features.K].reshape(27, 17, 2)
    assert np.all(pose[~valid] == 0) and np.all(feats[0][..., 2 * features.K : 3 * features.K][~valid] == 0)
    both = valid[:, features.LEFT_HIP] & valid[:, features.RIGHT_HIP]
    mid = 0.5 * (pose[:, features.LEFT_HIP] + pose[:, features.RIGHT_HIP])
    np.testing.assert_allclose(mid[both], 0.0, atol=1e-6)


def test_the_window_scale_is_the_median_radius_and_a_missing_hip_takes_the_nearest_frames_centre() -> None:
    xy = np.zeros((5, 17, 2))
    xy[:, :, 0] = np.linspace(-1, 1, 17)[None]  # a line of points, radius known
    valid = np.ones((5, 17), bool)
    valid[2, features.LEFT_HIP] = False
    xy[3] += 0.5  # frame 3 moved: frame 2 (no hips) takes the nearest frame with both hips (1 and 3 tie: 1 first)
    c = features.centres(xy, valid)
    np.testing.assert_allclose(c[2], c[1])
    feats = features.window_features(xy, valid)
    rel = xy[0] - c[0]
    radius = np.sqrt(np.mean(np.sum(rel**2, -1)))
    np.testing.assert_allclose(feats[0, : 2 * features.K].reshape(17, 2), rel / radius, atol=1e-5)
    np.testing.assert_allclose(feats[0, -1], np.log(radius), atol=1e-5)


def test_look_at_is_a_proper_rotation_with_x_right_and_y_down() -> None:
    """A frame made by flipping one axis is a mirror image (det -1): the lifter would learn depths backwards."""
    eye = np.array([[0.0, 1.5, 5.0], [3.0, 0.5, -2.0]])
    target = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    r = look_at(eye, target, np.radians(np.array([0.0, 10.0])))
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    # the first camera looks down -Z from +Z: the world's +X is to the right of the image, +Y up (image y down)
    to_cam = (target[0] - eye[0]) / np.linalg.norm(target[0] - eye[0])
    np.testing.assert_allclose(r[0, 2], to_cam)
    assert r[0, 0] @ np.array([1.0, 0, 0]) > 0.99 and r[0, 1] @ np.array([0, 1.0, 0]) < -0.9


def test_random_cameras_see_the_subject_in_front_of_them_inside_the_image() -> None:
    rng = np.random.default_rng(3)
    n = 500
    centre = rng.normal(size=(n, 3))
    cams = random_cameras(rng, centre, centre[:, 1] - 0.9, np.full(n, 1.7), CameraRanges())
    np.testing.assert_allclose(np.linalg.det(cams.R), 1.0, atol=1e-9)
    p = cams.to_camera(centre[:, None, :])[:, 0]
    assert np.all(p[:, 2] > 1.0)
    inside = np.abs(p[:, :2] / p[:, 2:3]) <= cams.tan_half
    assert inside.all(axis=1).mean() > 0.95


def test_bones_are_combinations_of_the_mapped_keypoints() -> None:
    from solver.prior.bones import bone_matrices

    names = list(COCO17.keypoints[5:])  # no face: no head direction
    rows, coco, labels = bone_matrices(names)
    assert "head" not in labels and "torso" in labels and len(labels) == 11
    np.testing.assert_allclose(rows.sum(axis=1), 0.0)  # differences: a translation does not move them
    pts = np.random.default_rng(1).normal(size=(17, 3))
    np.testing.assert_allclose(rows @ pts[5:], coco @ pts)


@pytest.fixture(scope="module")
def mocap_sequences():
    """Two short held-out CMU trials as keypoint sequences (training code's loader)."""
    from solver.prior.data import load_sequence, split_files

    splits = split_files(DATA)
    if not splits["validation"]:
        pytest.skip(f"{DATA / 'mocap'} is absent (the shared motion capture lives in ../shared beside the project)")
    return [load_sequence(p, DATA) for p in splits["validation"][:2]]


def test_splits_hold_out_whole_subjects_and_the_seen_trial() -> None:
    from solver.prior.data import SEEN_FILES, TEST_SUBJECT, TRAIN_SUBJECTS, VALIDATION_SUBJECT, split_files

    splits = split_files(DATA)
    if not splits["train"]:
        pytest.skip(f"{DATA / 'mocap'} is absent")
    subject = {k: {p.name.split("_")[0] for p in v if p.parent.name == "cmu_iclone"} for k, v in splits.items()}
    assert subject["train"] == set(TRAIN_SUBJECTS)
    assert subject["validation"] == {VALIDATION_SUBJECT} and subject["test"] == {TEST_SUBJECT}
    held = {f"{p.parent.name}/{p.name}" for p in splits["test"]}
    assert not held & set(SEEN_FILES) and len(held) > 20


def test_training_samples_project_the_targets_they_describe(mocap_sequences) -> None:
    """Clean samples: the input's middle frame is the target's projection (features recomputed from the target's
    own camera-frame points and the camera's depth) up to the scale, and every target is in body scales."""
    from solver.prior.samples import NoiseRanges, SampleConfig, Sampler

    clean = NoiseRanges(clean=1.0, face_hidden=0.0, missing=0.0, dropout=0.0)
    sampler = Sampler(mocap_sequences, SampleConfig(frames=9, noise=clean))
    x, target, ok, scale = sampler.sample(np.random.default_rng(0), 64)
    assert x.shape == (64, 9, features.FEATURES) and target.shape == (64, 17, 3) and ok.all()
    assert np.all((scale > 1.0) & (scale < 2.0))  # torso plus leg of an adult, metres
    # the target's hips are symmetric about the origin (mid-hip); the body is about a body scale tall
    np.testing.assert_allclose(target[:, features.LEFT_HIP] + target[:, features.RIGHT_HIP], 0.0, atol=1e-5)
    height = target[..., 1].max(axis=1) - target[..., 1].min(axis=1)
    assert np.median(height) > 0.6
    # the input pose of the middle frame is the target projected (weak perspective about the mid-hip: x, y over
    # depth; scaled): compare directions of the two hips-to-shoulders vectors
    pose = x[:, 4, : 2 * features.K].reshape(64, 17, 2)
    sh = features.KEYPOINTS.index("left_shoulder")
    a = pose[:, sh] / np.linalg.norm(pose[:, sh], axis=-1, keepdims=True)
    b = target[:, sh, :2] / np.linalg.norm(target[:, sh, :2], axis=-1, keepdims=True)
    assert np.median(np.sum(a * b, axis=-1)) > 0.99


def test_a_tiny_model_learns_and_its_weights_come_back_from_the_file(mocap_sequences, tmp_path: Path) -> None:
    """A few dozen Adam steps on real samples lower the loss; the weights file round-trips exactly."""
    import equinox as eqx
    import jax
    import optax

    from solver.prior import weights
    from solver.prior.network import Lifter, NetworkConfig
    from solver.prior.samples import SampleConfig, Sampler
    from solver.prior.train import loss_fn

    net = NetworkConfig(levels=2, channels=32, dropout=0.0)
    sampler = Sampler(mocap_sequences, SampleConfig(frames=net.frames))
    rng = np.random.default_rng(0)
    batch = sampler.sample(rng, 256)[:3]
    model = Lifter(net, jax.random.PRNGKey(0))
    opt = optax.adam(3e-3)
    state = opt.init(eqx.filter(model, eqx.is_array))

    @eqx.filter_jit
    def step(model, state, key):
        (loss, _), grads = eqx.filter_value_and_grad(loss_fn, has_aux=True)(model, *batch, key)
        updates, state = opt.update(grads, state, eqx.filter(model, eqx.is_array))
        return eqx.apply_updates(model, updates), state, loss

    losses = []
    for i in range(60):
        model, state, loss = step(model, state, jax.random.PRNGKey(i))
        losses.append(float(loss))
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])

    path = tmp_path / "w.npz"
    weights.save(model, net, {"note": "test"}, path)
    back, meta = weights.load(path)
    assert meta["record"] == {"note": "test"} and meta["network"]["channels"] == 32
    from solver.prior.lift import apply

    np.testing.assert_array_equal(np.asarray(apply(model, batch[0][:8])), np.asarray(apply(back, batch[0][:8])))


def test_a_missing_or_broken_weights_file_is_a_one_line_error(tmp_path: Path) -> None:
    from solver import SolverError
    from solver.prior import weights

    with pytest.raises(SolverError, match=r"missing.*retrain it with `python -m solver.prior.train"):
        weights.load(tmp_path / "absent.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(SolverError, match="cannot be read") as err:
        weights.load(bad)
    assert "\n" not in str(err.value)
    other = tmp_path / "other.npz"
    np.savez(other, meta=np.array(json.dumps({"format": "something-else"})))
    with pytest.raises(SolverError, match="not a monocap-lifter-1 file"):
        weights.load(other)
    # a file of this format whose arrays do not fit the network it describes
    meta = {"format": weights.FORMAT, "network": {"levels": 2, "channels": 8}, "leaves": []}
    np.savez(other, meta=np.array(json.dumps(meta)))
    with pytest.raises(SolverError, match="another network layout"):
        weights.load(other)


def test_the_shipped_model_lifts_a_held_out_subject_within_its_bound() -> None:
    """The shipped weights, on clean keypoints of CMU subject 7 (held out from training and from every choice
    made with it), filmed from the front at 45 degrees: root-relative 3D within `HELD_OUT_BOUND_MM` of the truth
    (after scaling by the true body scale) and most limb bones on the right depth side."""
    from solver.prior import lift
    from solver.prior.data import TEST_SUBJECT, load_sequence
    from solver.prior.train import depth_sides

    path = DATA / "mocap" / "cmu_iclone" / f"{TEST_SUBJECT}_01.bvh"
    if not path.exists():
        pytest.skip(f"{path} is absent (the shared motion capture lives in ../shared beside the project)")
    seq = load_sequence(path, DATA)
    pts = seq.points[100:400:2]  # 30 fps, 5 s
    centre = 0.5 * (pts[:, features.LEFT_HIP] + pts[:, features.RIGHT_HIP]).mean(axis=0)
    az = np.radians(45.0)
    eye = centre + 4.0 * np.array([np.sin(az), 0.0, np.cos(az)]) + np.array([0.0, 0.3, 0.0])
    r = look_at(eye[None], centre[None])[0]
    cam = (pts - eye) @ r.T
    f, cx, cy = 1000.0, 640.0, 360.0
    xy = cam[..., :2] / cam[..., 2:3] * f + np.array([cx, cy])
    out = lift(xy, np.ones(xy.shape[:2], bool), f, f, cx, cy)
    truth = cam - 0.5 * (cam[:, features.LEFT_HIP] + cam[:, features.RIGHT_HIP])[:, None]
    scale = features.body_scale(pts)
    err_mm = np.linalg.norm(out.points * scale - truth, axis=-1).mean() * 1000.0
    assert err_mm < HELD_OUT_BOUND_MM, f"{err_mm:.1f} mm"
    assert depth_sides(out.points, truth / scale) > 0.9
    assert np.all(out.sigma > 0) and np.all(np.isfinite(out.sigma))


# the shipped weights (validation 70.1 mm with the training's noise) give 43.5 mm here (depth sides 99.2%): the bound
# leaves a quarter for other CPUs and library versions, and fails weights that lost more than that
HELD_OUT_BOUND_MM = 55.0


def test_the_residual_gain_is_the_ratio_of_the_error_variance_to_the_noise_variance() -> None:
    """`solver.prior_term.residual_gain`: the reprojection error's spread per axis over weighted keypoints (read
    robustly: 1.4826 x the median absolute error, the RMS of Gaussian errors) against the measured noise (at least
    the reference 2 px), squared, clipped to its range; unweighted or missing keypoints do not count, nor do a few
    wild ones (a detector's outliers)."""
    from solver.prior_term import RESIDUAL_GAIN_RANGE, residual_gain

    rng = np.random.default_rng(7)
    xy = rng.uniform(0, 500, (30, 12, 2))
    signs = rng.choice([-1.0, 1.0], (30, 12, 2))
    w = np.ones((30, 12))
    w[:, 0] = 0.0  # an unweighted keypoint with a huge error
    off = 6.0 * signs
    off[:, 0] = 1000.0
    xy_nan = xy.copy()
    xy_nan[3, 4] = np.nan  # a missing keypoint with a huge error
    off[3, 4] = 1000.0
    spread = 1.4826 * 6.0  # every counted error is 6 px per axis
    assert residual_gain(xy + off, xy_nan, w, 5.0) == pytest.approx((spread / 5.0) ** 2)
    assert residual_gain(xy + off, xy_nan, w, 1.0) == RESIDUAL_GAIN_RANGE[1]  # noise floored at 2 px: 19.8, clipped
    assert residual_gain(xy + 0.2 * off, xy_nan, w, 1.0) == 1.0  # explained within the noise: no change
    assert residual_gain(xy + off, xy_nan, np.zeros_like(w), 2.0) == 1.0
    wild = off.copy()
    wild[::10, 5] = 300.0  # a tenth of the frames with one keypoint 300 px off
    assert residual_gain(xy + wild, xy_nan, w, 5.0) == pytest.approx((spread / 5.0) ** 2)
    gauss = rng.normal(0.0, 4.0, (30, 12, 2))  # Gaussian errors: the spread is their RMS
    assert residual_gain(xy + gauss, xy, np.ones((30, 12)), 2.0) == pytest.approx(4.0, rel=0.15)


def test_the_slow_error_adds_its_variance_to_the_data_s_in_every_stage() -> None:
    """`solver.prior_term.slow_error_px`: `FitConfig.slow_error` times the median over frames of the weighted
    keypoints' bounding box's larger side; `slow_gain` and `residual_gain`: its variance added to the noise's (every
    stage) and to the residual's (the whole-sequence solve), over the noise's."""
    import solver
    from solver.prior_term import residual_gain, slow_error_px, slow_gain

    rng = np.random.default_rng(3)
    sides = np.array([300.0, 400.0, 500.0, 420.0, 410.0])  # the box's larger side per frame: median 410
    xy = np.zeros((5, 6, 2))
    xy[:, 1, 1] = sides  # keypoint 1 straight above keypoint 0
    xy[:, 2:, :] = rng.uniform(0.1, 0.9, (5, 4, 2)) * sides[:, None, None] * np.array([0.5, 1.0])
    w = np.ones((5, 6))
    xy[2, 3] = [5000.0, 5000.0]
    w[2, 3] = 0.0  # an unweighted keypoint far away does not count
    xy[4, 5] = np.nan  # nor does a missing one
    config = solver.FitConfig(slow_error=0.01)
    assert slow_error_px(xy, w, config) == pytest.approx(4.10)
    assert slow_error_px(xy, w, solver.FitConfig(slow_error=0.0)) == 0.0
    assert slow_error_px(xy, np.zeros_like(w), config) == 0.0
    assert slow_gain(2.0, 4.0) == pytest.approx(1 + (4.0 / 2.0) ** 2)
    assert slow_gain(1.0, 4.0) == pytest.approx(5.0)  # the noise floored at 2 px, as the weights are set for it
    assert slow_gain(3.0, 0.0) == 1.0
    assert slow_gain(2.0, 100.0) == 16.0  # clipped
    e = np.zeros((4, 3, 2))
    e[..., 0] = 3.0
    e[..., 1] = -3.0  # 3 px per axis: a spread of 1.4826 x 3
    ok = np.ones((4, 3))
    assert residual_gain(e, np.zeros_like(e), ok, 2.0, 4.0) == pytest.approx(((1.4826 * 3.0) ** 2 + 16.0) / 4.0)
    assert residual_gain(e, np.zeros_like(e), np.zeros_like(ok), 2.0, 4.0) == pytest.approx(slow_gain(2.0, 4.0))
