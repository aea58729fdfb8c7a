"""The learned prior of human pose and motion: a network that lifts a window of 2D keypoints to 3D.

Run time (`lift`): the shipped weights (`solver/prior/lifter.npz`, its model card `MODEL_CARD.md` beside it) turn a
track's COCO-17 keypoints into root-relative 3D keypoints in the camera frame with a standard deviation each
(`Lifted`). Training (`python -m solver.prior.train`, the ``train`` extra) reads ``../shared/data`` and is the only
code that does.
"""

from .lift import Lifted as Lifted
from .lift import lift as lift
