"""Keypoint layouts: names, left/right pairs and drawing edges of the 2D keypoint sets detectors produce.

Names are lower snake case (``left_shoulder``). Orders follow the published layouts (COCO-17, Halpe-26,
BlazePose-33, OpenPose BODY_25 and COCO-18); see ``../shared/FORMATS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import CaptureError


@dataclass(frozen=True)
class Layout:
    """A keypoint layout.

    Attributes:
        name: short id (``"coco17"``).
        keypoints: names in model output order ``[keypoints]``.
        edges: pairs of keypoint names joined when drawing a skeleton.
    """

    name: str
    keypoints: tuple[str, ...]
    edges: tuple[tuple[str, str], ...]

    @property
    def num_keypoints(self) -> int:
        return len(self.keypoints)

    def index(self, keypoint: str) -> int:
        try:
            return self.keypoints.index(keypoint)
        except ValueError:
            raise CaptureError(
                f"layout {self.name} has no keypoint {keypoint!r}; keypoints: {', '.join(self.keypoints)}"
            ) from None

    @cached_property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """Left/right pairs as indices ``(left, right)``: every ``left_X`` with its ``right_X``."""
        out = []
        for i, k in enumerate(self.keypoints):
            if k.startswith("left_") and ("right_" + k[5:]) in self.keypoints:
                out.append((i, self.keypoints.index("right_" + k[5:])))
        return tuple(out)

    @cached_property
    def flip_permutation(self) -> np.ndarray:
        """Index array that swaps every left keypoint with its right twin ``[keypoints]``."""
        perm = np.arange(self.num_keypoints)
        for left, right in self.pairs:
            perm[left], perm[right] = right, left
        return perm

    @cached_property
    def edge_indices(self) -> np.ndarray:
        """Drawing edges as index pairs ``[edges, 2]``."""
        return np.array([(self.index(a), self.index(b)) for a, b in self.edges], dtype=np.int64).reshape(-1, 2)


def _sides(*names: str) -> tuple[str, ...]:
    return tuple(f"{side}_{n}" for n in names for side in ("left", "right"))


_COCO_NAMES = ("nose",) + _sides("eye", "ear", "shoulder", "elbow", "wrist", "hip", "knee", "ankle")
_LIMB_EDGES = tuple(
    (f"{s}_{a}", f"{s}_{b}")
    for s in ("left", "right")
    for a, b in (
        ("shoulder", "elbow"),
        ("elbow", "wrist"),
        ("hip", "knee"),
        ("knee", "ankle"),
        ("shoulder", "hip"),
    )
) + (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"))
_FACE_EDGES = (
    ("nose", "left_eye"),
    ("nose", "right_eye"),
    ("left_eye", "left_ear"),
    ("right_eye", "right_ear"),
)

COCO17 = Layout("coco17", _COCO_NAMES, _LIMB_EDGES + _FACE_EDGES)

HALPE26 = Layout(
    "halpe26",
    _COCO_NAMES + ("head", "neck", "hip") + _sides("big_toe", "small_toe", "heel"),
    _LIMB_EDGES
    + _FACE_EDGES
    + (("head", "neck"), ("neck", "hip"))
    + tuple((f"{s}_ankle", f"{s}_{t}") for s in ("left", "right") for t in ("big_toe", "small_toe", "heel")),
)

BLAZEPOSE33 = Layout(
    "blazepose33",
    (
        "nose",
        "left_eye_inner",
        "left_eye",
        "left_eye_outer",
        "right_eye_inner",
        "right_eye",
        "right_eye_outer",
        "left_ear",
        "right_ear",
        "mouth_left",
        "mouth_right",
    )
    + _sides("shoulder", "elbow", "wrist", "pinky", "index", "thumb", "hip", "knee", "ankle", "heel", "foot_index"),
    _LIMB_EDGES
    + (
        ("nose", "left_eye_inner"),
        ("left_eye_inner", "left_eye"),
        ("left_eye", "left_eye_outer"),
        ("left_eye_outer", "left_ear"),
        ("nose", "right_eye_inner"),
        ("right_eye_inner", "right_eye"),
        ("right_eye", "right_eye_outer"),
        ("right_eye_outer", "right_ear"),
        ("mouth_left", "mouth_right"),
    )
    + tuple(
        (f"{s}_{a}", f"{s}_{b}")
        for s in ("left", "right")
        for a, b in (
            ("wrist", "pinky"),
            ("wrist", "index"),
            ("pinky", "index"),
            ("wrist", "thumb"),
            ("ankle", "heel"),
            ("heel", "foot_index"),
            ("ankle", "foot_index"),
        )
    ),
)

# OpenPose's own orders (openpose/doc/02_output.md). Names follow Halpe-26 where the point is the same: OpenPose's
# "Neck" is Halpe's ``neck`` and "MidHip" is Halpe's mid-hip ``hip``, so converting by name (`capture.openpose_files`)
# is exact.
_OPENPOSE_UPPER = ("nose", "neck") + tuple(f"right_{n}" for n in ("shoulder", "elbow", "wrist"))
_OPENPOSE_UPPER += tuple(f"left_{n}" for n in ("shoulder", "elbow", "wrist"))
_OPENPOSE_LEGS = tuple(f"{s}_{n}" for s in ("right", "left") for n in ("hip", "knee", "ankle"))
_OPENPOSE_FACE = ("right_eye", "left_eye", "right_ear", "left_ear")
_OPENPOSE_EDGES = (
    _LIMB_EDGES[:4]
    + _LIMB_EDGES[5:9]
    + _FACE_EDGES
    + (("neck", "nose"), ("neck", "left_shoulder"), ("neck", "right_shoulder"))
)

BODY25 = Layout(
    "body25",
    _OPENPOSE_UPPER
    + ("hip",)
    + _OPENPOSE_LEGS
    + _OPENPOSE_FACE
    + tuple(f"{s}_{t}" for s in ("left", "right") for t in ("big_toe", "small_toe", "heel")),
    _OPENPOSE_EDGES
    + (("neck", "hip"), ("hip", "left_hip"), ("hip", "right_hip"))
    + tuple((f"{s}_ankle", f"{s}_{t}") for s in ("left", "right") for t in ("big_toe", "small_toe", "heel")),
)

COCO18 = Layout(
    "coco18",
    _OPENPOSE_UPPER + _OPENPOSE_LEGS + _OPENPOSE_FACE,
    _OPENPOSE_EDGES + (("neck", "left_hip"), ("neck", "right_hip")),
)

LAYOUTS: dict[str, Layout] = {layout.name: layout for layout in (COCO17, HALPE26, BLAZEPOSE33, BODY25, COCO18)}
ALIASES = {
    "coco": "coco17",
    "coco-17": "coco17",
    "halpe": "halpe26",
    "halpe-26": "halpe26",
    "blazepose": "blazepose33",
    "blazepose-33": "blazepose33",
    "mediapipe": "blazepose33",
    "body_25": "body25",
    "body-25": "body25",
    "openpose": "body25",
    "coco-18": "coco18",
    "coco_18": "coco18",
}


def get_layout(name: str) -> Layout:
    """The layout called ``name`` (case-insensitive, ``coco``/``halpe``/``blazepose`` aliases accepted)."""
    key = name.strip().lower()
    key = ALIASES.get(key, key)
    if key not in LAYOUTS:
        raise CaptureError(f"unknown keypoint layout {name!r}; valid: {', '.join(LAYOUTS)}")
    return LAYOUTS[key]
