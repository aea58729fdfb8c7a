"""Cleaning the 2D track before the fit: weights, outliers, and the detector's left/right swaps.

Pixels throughout. A keypoint's weight is its score when the score is at least `FitConfig.min_score`, else 0
(missing keypoints weigh 0). A keypoint far from the temporal median of its neighbours (more than
``max(outlier_px, 6 MAD)``) is an outlier and weighs 0. A frame whose keypoints fit their neighbours much better with
the left and right labels exchanged (the whole body, or one arm or one leg) is swapped back and flagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from capture import Layout, Track2D

from .config import FitConfig

LIMBS = {
    "left_arm": ("left_shoulder", "left_elbow", "left_wrist"),
    "left_leg": ("left_hip", "left_knee", "left_ankle"),
}


@dataclass(frozen=True)
class Cleaned:
    """The track as the fit uses it.

    Attributes:
        xy: keypoints ``[frames, keypoints, 2]`` px, swaps undone, NaN where missing.
        weight: ``[frames, keypoints]`` in [0, 1].
        swapped: ``[frames]`` True where the whole body's labels were exchanged back.
        limb_swapped: ``[frames]`` True where one limb's labels were exchanged back.
        outliers: ``[frames, keypoints]`` True where a keypoint was dropped as an outlier.
    """

    xy: np.ndarray
    weight: np.ndarray
    swapped: np.ndarray
    limb_swapped: np.ndarray
    outliers: np.ndarray


def _neighbour_reference(xy: np.ndarray) -> np.ndarray:
    """Per frame, the mean of the previous and next frames' keypoints (NaN-aware) ``[frames, keypoints, 2]``."""
    prev = np.concatenate([xy[:1] * np.nan, xy[:-1]])
    nxt = np.concatenate([xy[1:], xy[:1] * np.nan])
    stack = np.stack([prev, nxt])
    with np.errstate(invalid="ignore"):
        count = np.sum(np.isfinite(stack[..., 0]), axis=0)
        total = np.nansum(stack, axis=0)
    ref = total / np.maximum(count, 1)[..., None]
    ref[count == 0] = np.nan
    return ref


def _mismatch(xy: np.ndarray, ref: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Mean distance per frame between keypoints and their reference, NaN where none is comparable."""
    d = np.linalg.norm(xy[:, idx] - ref[:, idx], axis=-1)
    ok = np.isfinite(d)
    count = ok.sum(axis=1)
    total = np.where(ok, d, 0.0).sum(axis=1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _swap_permutations(layout: Layout) -> dict[str, np.ndarray]:
    perms = {"body": layout.flip_permutation}
    for name, parts in LIMBS.items():
        if all(p in layout.keypoints for p in parts):
            perm = np.arange(layout.num_keypoints)
            for p in parts:
                a, b = layout.index(p), layout.index("right_" + p[5:])
                perm[a], perm[b] = b, a
            perms[name] = perm
            perms[name.replace("left", "right")] = perm  # the same exchange, named for the right side too
    return perms


def clean_track(
    xy: np.ndarray, score: np.ndarray, layout: Layout, *, min_score: float, fix_swaps: bool, outlier_px: float
) -> Cleaned:
    """Weights, outliers and swaps of a track ``xy [frames, keypoints, 2]``, ``score [frames, keypoints]``."""
    xy = np.array(xy, dtype=np.float64)
    frames = xy.shape[0]
    weight = np.where(np.isfinite(score) & (score >= min_score), np.nan_to_num(score), 0.0)
    xy[weight <= 0] = np.nan
    swapped = np.zeros(frames, dtype=bool)
    limb_swapped = np.zeros(frames, dtype=bool)
    if fix_swaps and frames >= 3:
        perms = _swap_permutations(layout)
        ref = _neighbour_reference(xy)
        all_idx = np.arange(layout.num_keypoints)
        base = _mismatch(xy, ref, all_idx)
        best_cost = base
        choice = np.full(frames, "", dtype=object)
        for name, perm in perms.items():
            if name.startswith("right_"):
                continue
            cost = _mismatch(xy[:, perm], ref, all_idx)
            known = np.where(np.isfinite(best_cost), best_cost, np.inf)
            better = np.isfinite(cost) & (cost < 0.5 * known) & (known - cost > 4.0)
            choice[better] = name
            best_cost = np.where(better, cost, best_cost)
        for t in np.nonzero(choice != "")[0]:
            name = choice[t]
            perm = perms[name]
            xy[t] = xy[t, perm]
            weight[t] = weight[t, perm]
            if name == "body":
                swapped[t] = True
            else:
                limb_swapped[t] = True
    outliers = np.zeros(weight.shape, dtype=bool)
    if frames >= 5:
        pad = np.concatenate([xy[:2][::-1], xy, xy[-2:][::-1]])
        windows = np.stack([pad[i : i + frames] for i in range(5)])
        with np.errstate(invalid="ignore"), _quiet():
            med = np.nanmedian(windows, axis=0)
            dev = np.linalg.norm(xy - med, axis=-1)
            mad = np.nanmedian(np.linalg.norm(windows - med[None], axis=-1), axis=0)
        limit = np.maximum(outlier_px, 6.0 * np.nan_to_num(mad, nan=outlier_px))
        outliers = np.isfinite(dev) & (dev > limit)
        xy[outliers] = np.nan
        weight[outliers] = 0.0
    return Cleaned(xy, weight, swapped, limb_swapped, outliers)


def clean_for_fit(track: Track2D, config: FitConfig) -> Cleaned:
    """`clean_track` with the fit's settings: `FitConfig` score threshold and swap fixing, and an outlier distance
    of 4% of the image's larger side (at least 25 px)."""
    return clean_track(
        track.xy,
        track.score,
        track.layout,
        min_score=config.min_score,
        fix_swaps=config.fix_swaps,
        outlier_px=max(25.0, 0.04 * max(track.width, track.height)),
    )


class _quiet:
    """Silence numpy's "All-NaN slice" RuntimeWarning inside nanmedian (an all-missing window is expected)."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)
