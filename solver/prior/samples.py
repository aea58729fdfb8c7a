"""Training samples of the lifter: windows of real motion capture filmed by random cameras, with detector-like noise.

Training code only. Each sample: one window of `solver.prior.features` input from a random time of a random
sequence (weighted by length), its speed changed (frames taken every ``stride`` source frames, interpolated),
mirrored left/right with probability one half, filmed by a random camera (`solver.prior.cameras`), then made
imperfect as a detector is: Gaussian noise, a slow drift (first-order autoregression over time), a constant bias per
keypoint (a detector's landmark is not the skeleton's joint centre), dropout, whole keypoints missing for a window,
face points hidden when they turn away from the camera, keypoints outside the image missing. Noise levels are drawn
per sample as shares of the body's image size, so every level from clean to poor is seen.

The target: the middle frame's clean 3D keypoints in the camera frame, relative to the mid-hip, divided by the
sequence's body scale (`solver.prior.features.body_scale`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from capture import COCO17

from .cameras import CameraRanges, random_cameras
from .data import Sequence
from .features import KEYPOINTS, LEFT_HIP, RIGHT_HIP, body_scale, window_features

_I = {name: i for i, name in enumerate(KEYPOINTS)}
FACE = np.array([_I[k] for k in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")])


@dataclass(frozen=True)
class NoiseRanges:
    """Per-sample noise levels, each drawn uniformly from 0 to the value given, as shares of the body scale's image
    size (about 80% of the stature); ``clean``: the share of samples without any noise or dropout.

    Attributes:
        clean: share of noiseless samples.
        sigma: white Gaussian noise per axis.
        drift: the slow drift's std per axis; drift_seconds: its correlation time, uniform in this range.
        bias: a constant offset per keypoint and window.
        dropout: share of keypoints missing per frame.
        missing: probability that a keypoint is missing for the whole window.
        face_hidden: probability that a face point turned away from the camera is missing.
        outliers: share of keypoints moved far (0.3 body scales, random direction).
    """

    clean: float = 0.15
    sigma: float = 0.025
    drift: float = 0.025
    drift_seconds: tuple[float, float] = (0.15, 1.0)
    bias: float = 0.02
    dropout: float = 0.08
    missing: float = 0.04
    face_hidden: float = 0.85
    outliers: float = 0.01


@dataclass(frozen=True)
class SampleConfig:
    """How samples are made: window length ``frames`` (odd), speed range ``stride`` (source frames per window frame,
    log-uniform), cameras and noise."""

    frames: int = 27
    stride: tuple[float, float] = (0.5, 4.0)
    cameras: CameraRanges = field(default_factory=CameraRanges)
    noise: NoiseRanges = field(default_factory=NoiseRanges)


class Sampler:
    """Samples from a list of sequences (all held in one array)."""

    def __init__(self, sequences: list[Sequence], config: SampleConfig):
        self.config = config
        self.points = np.concatenate([s.points for s in sequences]).astype(np.float64)
        self.start = np.cumsum([0] + [s.points.shape[0] for s in sequences])[:-1]
        self.length = np.array([s.points.shape[0] for s in sequences])
        self.fps = np.array([s.fps for s in sequences])
        self.scale = np.array([body_scale(s.points) for s in sequences])
        self.weight = self.length / self.length.sum()
        # per sequence: the floor (lowest ankle, a little below) and stature (head top to floor, roughly)
        ankles = [np.nanmin(s.points[:, [_I["left_ankle"], _I["right_ankle"]], 1]) for s in sequences]
        tops = [np.nanmax(s.points[:, FACE, 1]) for s in sequences]
        self.floor = np.array(ankles) - 0.08
        self.stature = np.array(tops) - self.floor + 0.1

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(features [n, frames, FEATURES] float32, target [n, 17, 3] float32, target_ok [n, 17] bool, scale [n])``
        with ``scale`` the sequences' body scales (metres: the target's unit)."""
        cfg = self.config
        r, h = cfg.frames, cfg.frames // 2
        seq = rng.choice(self.length.size, size=n, p=self.weight)
        stride = np.exp(rng.uniform(np.log(cfg.stride[0]), np.log(cfg.stride[1]), n))
        stride = np.minimum(stride, (self.length[seq] - 1) / (2.0 * h + 1e-9))
        lo = h * stride
        mid = lo + rng.random(n) * np.maximum(self.length[seq] - 1 - 2 * lo, 0.0)
        t = mid[:, None] + (np.arange(r) - h)[None, :] * stride[:, None]  # [n, r] source frame times
        t = np.clip(t, 0.0, (self.length[seq] - 1)[:, None])
        i0 = np.floor(t).astype(np.int64)
        i1 = np.minimum(i0 + 1, (self.length[seq] - 1)[:, None])
        a = (t - i0)[..., None, None]
        base = self.start[seq][:, None]
        world = (1 - a) * self.points[base + i0] + a * self.points[base + i1]  # [n, r, 17, 3]
        mirror = rng.random(n) < 0.5
        world[mirror] = world[mirror][:, :, COCO17.flip_permutation] * np.array([-1.0, 1.0, 1.0])
        centre = 0.5 * (world[:, h, LEFT_HIP] + world[:, h, RIGHT_HIP])
        cams = random_cameras(rng, centre, self.floor[seq], self.stature[seq], cfg.cameras)
        cam = cams.to_camera(world)  # [n, r, 17, 3]
        target = (cam[:, h] - 0.5 * (cam[:, h, LEFT_HIP] + cam[:, h, RIGHT_HIP])[:, None]) / self.scale[seq][
            :, None, None
        ]
        target_ok = np.all(np.isfinite(target), axis=-1)
        z = cam[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            xy = cam[..., :2] / z[..., None]
        valid = np.isfinite(xy).all(-1) & (z > 0.1)
        xy = self._noisy(rng, xy, valid, cam, seq, stride, cams.tan_half)
        valid &= np.isfinite(xy).all(-1)
        xy = np.where(valid[..., None], xy, 0.0)
        return window_features(xy, valid), np.nan_to_num(target).astype(np.float32), target_ok, self.scale[seq]

    def _noisy(
        self,
        rng: np.random.Generator,
        xy: np.ndarray,
        valid: np.ndarray,
        cam: np.ndarray,
        seq: np.ndarray,
        stride: np.ndarray,
        tan_half: np.ndarray,
    ) -> np.ndarray:
        """``xy [n, r, 17, 2]`` with the sample's noise; missing points NaN."""
        nz = self.config.noise
        n, r, k, _ = xy.shape
        h = r // 2
        depth = cam[:, h, [LEFT_HIP, RIGHT_HIP], 2].mean(-1)
        unit = (self.scale[seq] / np.maximum(depth, 0.1))[:, None, None, None]  # one body scale, normalised
        noisy = ~(rng.random(n) < nz.clean)
        lvl = noisy[:, None, None, None] * unit

        def level(top: float) -> np.ndarray:
            return rng.uniform(0.0, top, n)[:, None, None, None] * lvl

        out = xy + level(nz.sigma) * rng.standard_normal(xy.shape, dtype=np.float32)
        # drift: an AR(1) process over the window's frames, stationary, correlation exp(-dt / tau)
        dt = stride / self.fps[seq]
        rho = np.exp(-dt / rng.uniform(*nz.drift_seconds, n))[:, None, None].astype(np.float32)
        d = np.zeros((n, r, k, 2), np.float32)
        d[:, 0] = rng.standard_normal((n, k, 2), dtype=np.float32)
        innov = np.sqrt(1 - rho**2)
        for f in range(1, r):
            d[:, f] = rho * d[:, f - 1] + innov * rng.standard_normal((n, k, 2), dtype=np.float32)
        out += level(nz.drift) * d
        out += level(nz.bias) * rng.standard_normal((n, 1, k, 2), dtype=np.float32)
        far = (rng.random((n, r, k)) < nz.outliers) & noisy[:, None, None]
        angle = rng.uniform(0, 2 * np.pi, (n, r, k))
        jump = 0.3 * unit * np.stack([np.cos(angle), np.sin(angle)], -1)
        out = np.where(far[..., None], out + jump, out)
        # what goes missing
        gone = ~valid
        gone |= (rng.random((n, r, k)) < rng.uniform(0, nz.dropout, n)[:, None, None]) & noisy[:, None, None]
        gone |= ((rng.random((n, 1, k)) < nz.missing) & noisy[:, None, None]).repeat(r, axis=1)
        ears = cam[:, :, [_I["left_ear"], _I["right_ear"]], 2]
        head = ears.mean(-1)  # depth of the head's centre
        turned = np.zeros((n, r, k), dtype=bool)
        turned[:, :, _I["nose"]] = cam[:, :, _I["nose"], 2] > head
        turned[:, :, _I["left_eye"]] = cam[:, :, _I["left_eye"], 2] > head
        turned[:, :, _I["right_eye"]] = cam[:, :, _I["right_eye"], 2] > head
        turned[:, :, _I["left_ear"]] = ears[..., 0] > ears[..., 1] + 0.05
        turned[:, :, _I["right_ear"]] = ears[..., 1] > ears[..., 0] + 0.05
        gone |= turned & (rng.random((n, r, k)) < nz.face_hidden)
        margin = 1.02
        gone |= (np.abs(out[..., 0]) > margin * tan_half[:, None, None, 0]) | (
            np.abs(out[..., 1]) > margin * tan_half[:, None, None, 1]
        )
        return np.where(gone[..., None], np.nan, out)
