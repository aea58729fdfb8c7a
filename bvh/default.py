"""The built-in default skeleton: a 1.75 m adult, in **metres**, Y up, facing +Z (the figure's left is +X).

21 joints with CMU-like names, ZXY rotation channels on every joint (the root also has XYZ position channels),
T-pose at zero rotation. Segment proportions are fractions of stature H from D. A. Winter, *Biomechanics and Motor
Control of Human Movement* (4th ed., 2009), Fig. 4.1 ("segment length as a fraction of height"):

| landmark / segment                 | fraction of H | used for                                  |
|------------------------------------|---------------|-------------------------------------------|
| greater trochanter (hip) height    | 0.530         | Hips (root) height                        |
| knee height                        | 0.285         | LeftUpLeg -> LeftLeg = 0.245 H (thigh)    |
| ankle height                       | 0.039         | LeftLeg -> LeftFoot = 0.246 H (shank)     |
| foot length                        | 0.152         | ankle -> toe base 0.10 H, toe tip 0.03 H  |
| shoulder height                    | 0.818         | LeftArm height                            |
| shoulder width                     | 0.259         | shoulder joint centres at +-0.11 H        |
| upper arm                          | 0.186         | LeftArm -> LeftForeArm                    |
| forearm                            | 0.146         | LeftForeArm -> LeftHand                   |
| hand                               | 0.108         | LeftHand -> End Site                      |
| chin height / top of head          | 0.870 / 1.000 | Head joint at 0.89 H, End Site at 1.0 H   |
| hip width                          | 0.191         | hip joint centres at +-0.05 H             |

The shipped file is ``bvh/data/default.bvh`` (one frame, all zero); `DEFAULT_TABLE` holds the same numbers and a
test checks that the file and the table agree.
"""

from __future__ import annotations

from functools import cache
from importlib import resources

from .motion import Motion
from .parser import loads

HEIGHT_M = 1.75

# joint: (parent, offset as fractions of H); the file stores offsets in metres = fraction * 1.75
DEFAULT_TABLE: dict[str, tuple[str | None, tuple[float, float, float]]] = {
    "Hips": (None, (0.0, 0.530, 0.0)),
    "Spine": ("Hips", (0.0, 0.050, 0.0)),
    "Spine1": ("Spine", (0.0, 0.120, 0.0)),
    "Neck": ("Spine1", (0.0, 0.125, 0.0)),
    "Head": ("Neck", (0.0, 0.065, 0.0)),
    "LeftShoulder": ("Spine1", (0.020, 0.100, 0.0)),
    "LeftArm": ("LeftShoulder", (0.090, 0.018, 0.0)),
    "LeftForeArm": ("LeftArm", (0.186, 0.0, 0.0)),
    "LeftHand": ("LeftForeArm", (0.146, 0.0, 0.0)),
    "RightShoulder": ("Spine1", (-0.020, 0.100, 0.0)),
    "RightArm": ("RightShoulder", (-0.090, 0.018, 0.0)),
    "RightForeArm": ("RightArm", (-0.186, 0.0, 0.0)),
    "RightHand": ("RightForeArm", (-0.146, 0.0, 0.0)),
    "LeftUpLeg": ("Hips", (0.050, 0.0, 0.0)),
    "LeftLeg": ("LeftUpLeg", (0.0, -0.245, 0.0)),
    "LeftFoot": ("LeftLeg", (0.0, -0.246, 0.0)),
    "LeftToeBase": ("LeftFoot", (0.0, -0.027, 0.100)),
    "RightUpLeg": ("Hips", (-0.050, 0.0, 0.0)),
    "RightLeg": ("RightUpLeg", (0.0, -0.245, 0.0)),
    "RightFoot": ("RightLeg", (0.0, -0.246, 0.0)),
    "RightToeBase": ("RightFoot", (0.0, -0.027, 0.100)),
}
END_SITES: dict[str, tuple[float, float, float]] = {
    "Head": (0.0, 0.110, 0.0),
    "LeftHand": (0.108, 0.0, 0.0),
    "RightHand": (-0.108, 0.0, 0.0),
    "LeftToeBase": (0.0, 0.0, 0.030),
    "RightToeBase": (0.0, 0.0, 0.030),
}


@cache
def default_motion() -> Motion:
    """The shipped default skeleton file as a one-frame `Motion` (T-pose, root at hip height)."""
    text = resources.files("bvh").joinpath("data/default.bvh").read_text(encoding="utf-8")
    return loads(text)


def default_skeleton_path() -> str:
    """Path of the shipped ``default.bvh`` (for tools that want a file)."""
    return str(resources.files("bvh").joinpath("data/default.bvh"))
