"""Training data of the lifter: real motion capture as COCO-17 keypoints in 3D, the files' splits, proportion variants.

Training code only (it reads ``../shared/data`` and imports `synthetic`); nothing at run time imports it.

Conventions: world points in metres, Y up (each file's up axis and unit from `bvh.guess_units`), the keypoints the
default joint map puts on the skeleton (`synthetic.default_joint_map`: the joints for shoulders to ankles, offsets
from the head for the face), in COCO-17 order. Frame rate: the file's.

Splits (whole subjects and whole files, never frames): the CMU trials of ``data/mocap/cmu_iclone`` of subjects
`TRAIN_SUBJECTS` train the model; subject `VALIDATION_SUBJECT` chooses its settings (architecture, training length,
the solver's prior weights); subject `TEST_SUBJECT` and every file of ``data/bvh`` (other tools, other people)
are held out for the figures, apart from `SEEN_FILES` (a trial of a training subject).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import bvh
from capture import COCO17

if TYPE_CHECKING:
    from synthetic.proportions import Proportions

TRAIN_SUBJECTS = ("001", "002", "003", "005")
VALIDATION_SUBJECT = "006"
TEST_SUBJECT = "007"
# files of data/bvh that are not held out: cmu_cgspeed/01_01.bvh is CMU subject 1's trial 1, a training subject's
SEEN_FILES = ("cmu_cgspeed/01_01.bvh",)
MOCAP_DIR = Path("mocap") / "cmu_iclone"


@dataclass(frozen=True)
class Sequence:
    """One motion as keypoints.

    Attributes:
        name: the file's path under the data folder (``mocap/cmu_iclone/005_01.bvh``).
        subject: the CMU subject (``"005"``) or the file's folder for other sources.
        points: ``[frames, 17, 3]`` COCO-17 keypoints, metres, Y up (NaN where the skeleton has none).
        fps: frames per second.
    """

    name: str
    subject: str
    points: np.ndarray
    fps: float


def split_files(data: Path) -> dict[str, list[Path]]:
    """The files of each split: ``{"train": [...], "validation": [...], "test": [...]}`` under ``data`` (the
    shared ``data`` folder: ``mocap/`` and ``bvh/``), sorted."""
    trials = sorted((data / MOCAP_DIR).glob("*.bvh"))

    def subject(p: Path) -> str:
        return p.name.split("_")[0]

    corpus = [p for p in sorted((data / "bvh").glob("*/*.bvh")) if f"{p.parent.name}/{p.name}" not in SEEN_FILES]
    return {
        "train": [p for p in trials if subject(p) in TRAIN_SUBJECTS],
        "validation": [p for p in trials if subject(p) == VALIDATION_SUBJECT],
        "test": [p for p in trials if subject(p) == TEST_SUBJECT] + corpus,
    }


def _to_y_up(up: np.ndarray) -> np.ndarray:
    """The rotation ``[3, 3]`` taking the unit vector ``up`` to +Y (the shortest one; a half turn about X for -Y)."""
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, y)
    s, c = float(np.linalg.norm(axis)), float(up @ y)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def keypoints_of(motion: bvh.Motion, joint_map: object | None = None) -> np.ndarray:
    """COCO-17 keypoints ``[frames, 17, 3]`` of ``motion`` in metres, Y up (default joint map unless given)."""
    import synthetic

    jm = synthetic.default_joint_map(motion, COCO17) if joint_map is None else joint_map
    guess = bvh.guess_units(motion)
    up = np.asarray(
        {"+X": (1, 0, 0), "-X": (-1, 0, 0), "+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}[
            guess.up_axis
        ],
        dtype=np.float64,
    )
    metres = guess.metres_per_unit if np.isfinite(guess.metres_per_unit) else 1.0
    pts = synthetic.keypoint_positions(motion, jm)
    return (pts @ _to_y_up(up).T) * metres


def load_sequence(path: Path, data: Path, proportions: Proportions | None = None) -> Sequence:
    """A file as a `Sequence` (on its own proportions, or re-proportioned: `synthetic.proportions`); the T-pose
    the CMU iClone files prepend as frame 0 is dropped."""
    import synthetic
    from synthetic.proportions import proportioned

    motion = bvh.load(path)
    rel = path.relative_to(data).as_posix()
    m = re.match(r"^(\d{3})_\d+\.bvh$", path.name)
    subject = m.group(1) if m and rel.startswith(MOCAP_DIR.as_posix()) else path.parent.name
    if m and rel.startswith(MOCAP_DIR.as_posix()) and motion.num_frames > 1:
        motion = motion.slice(1)
    jm = synthetic.default_joint_map(motion, COCO17)
    if proportions is not None:
        motion = proportioned(motion, proportions, jm)
    return Sequence(rel, subject, keypoints_of(motion, jm), motion.fps)
