"""The directions the learned prior speaks for: limb bones, the pelvis, the shoulders, the torso and the head.

Each direction is a fixed linear combination of COCO-17 keypoints (``child - parent``, or of midpoints): the solver
pulls the fitted keypoints' direction toward the prior's (`solver.objective`), so the unit is a unit vector and only
directions count, never lengths (the skeleton's bone lengths are its own).
"""

from __future__ import annotations

import numpy as np

from .features import KEYPOINTS, K

_MID_SHOULDER = {"left_shoulder": 0.5, "right_shoulder": 0.5}
_MID_HIP = {"left_hip": 0.5, "right_hip": 0.5}


def _minus(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, 0.0) - v
    return out


def _bone(child: str, parent: str) -> dict[str, float]:
    return {child: 1.0, parent: -1.0}


# name -> coefficients over COCO-17 keypoint names
BONES: tuple[tuple[str, dict[str, float]], ...] = (
    *(
        (f"{s}_{a}_{b}", _bone(f"{s}_{b}", f"{s}_{a}"))
        for s in ("left", "right")
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"))
    ),
    ("pelvis", _bone("left_hip", "right_hip")),
    ("shoulders", _bone("left_shoulder", "right_shoulder")),
    ("torso", _minus(_MID_SHOULDER, _MID_HIP)),
    ("head", _minus({"nose": 1.0}, _MID_SHOULDER)),
)


def bone_matrices(names: list[str] | tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """For keypoints ``names`` (a joint map's, in its order): the bones all of whose keypoints are among them, as
    coefficients over those keypoints ``[bones, len(names)]`` and over COCO-17 ``[bones, 17]``, and their names."""
    index = {n: i for i, n in enumerate(names)}
    coco = {n: i for i, n in enumerate(KEYPOINTS)}
    rows, rows_coco, labels = [], [], []
    for label, coef in BONES:
        if not all(k in index for k in coef):
            continue
        row, row_coco = np.zeros(len(names)), np.zeros(K)
        for k, v in coef.items():
            row[index[k]] += v
            row_coco[coco[k]] += v
        rows.append(row)
        rows_coco.append(row_coco)
        labels.append(label)
    return np.array(rows).reshape(-1, len(names)), np.array(rows_coco).reshape(-1, K), tuple(labels)
