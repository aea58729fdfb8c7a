"""Joint maps: which skeleton joint (plus an offset in that joint's frame) each keypoint of a layout observes.

Synthetic captures (to make keypoints) and the solver (to fit them) use the same map, so it lives here, in the
package both may import. It works on plain arrays (joint names, parents, one reference pose), not on `bvh` types,
because `capture` imports no other package of ours.

Name rules cover the default skeleton and CMU-style (``LeftArm``), Mixamo (``mixamorig:LeftArm``), Bandai Namco
(``UpperArm_L`` under ``joint_Root``), Blender/MakeHuman (``upperarm01.L``, ``UpArm_L``), ASF (``lhumerus``) and
optical-style (``LeftShoulder`` / ``LeftElbow``) and Reallusion iClone / Character Creator (``CC_Base_L_Thigh``,
``CC_Base_L_Upperarm``) names. Face keypoints (nose, eyes, ears), toes and heels are
offsets from the head and feet, sized from the skeleton's own bone lengths and oriented by a reference pose.
Offsets are in the skeleton's units, in the joint's local frame.
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import CaptureError
from .layouts import Layout, get_layout

# Priority lists of "core" names (lower case, no side marker, separators and digits removed) per body point.
_CORES: dict[str, tuple[str, ...]] = {
    "shoulder": ("arm", "uparm", "upperarm", "humerus", "shoulder"),
    "elbow": ("forearm", "loarm", "lowarm", "lowerarm", "radius", "elbow"),
    "wrist": ("wrist", "hand"),
    "hip": ("upleg", "upperleg", "thigh", "femur", "hip"),
    "knee": ("leg", "loleg", "lowleg", "lowerleg", "shin", "calf", "tibia", "knee"),
    "ankle": ("foot", "ankle"),
    "toe": ("toebase", "toe", "toes"),
}
_CENTRE: dict[str, tuple[str, ...]] = {
    "head": ("head",),
    "neck": ("neck", "neck1", "lowerneck"),
    "pelvis": ("hips", "hip", "pelvis", "root"),
}

# Offsets as fractions of stature, in (up, forward, left) of the body at the head (face) or the foot (toes, heel).
_FACE: dict[str, tuple[float, float, float]] = {
    "nose": (0.020, 0.055, 0.0),
    "left_eye": (0.046, 0.045, 0.018),
    "right_eye": (0.046, 0.045, -0.018),
    "left_eye_inner": (0.046, 0.047, 0.010),
    "right_eye_inner": (0.046, 0.047, -0.010),
    "left_eye_outer": (0.046, 0.042, 0.026),
    "right_eye_outer": (0.046, 0.042, -0.026),
    "left_ear": (0.030, 0.0, 0.045),
    "right_ear": (0.030, 0.0, -0.045),
    "mouth_left": (-0.003, 0.050, 0.012),
    "mouth_right": (-0.003, 0.050, -0.012),
    "head": (0.110, 0.0, 0.0),
}


@dataclass(frozen=True)
class JointMapEntry:
    """One keypoint's source: joint ``joint`` plus ``offset [3]`` in that joint's local frame (skeleton units)."""

    joint: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class JointMap:
    """Keypoint name -> `JointMapEntry`, for the keypoints of ``layout`` that the skeleton can observe."""

    layout: Layout
    entries: tuple[tuple[str, JointMapEntry], ...]

    def as_dict(self) -> dict[str, JointMapEntry]:
        return dict(self.entries)

    def to_json(self) -> dict[str, dict[str, Any]]:
        """``{keypoint: {"joint": NAME, "offset": [x, y, z]}}`` (the form stored in ``capture.json``)."""
        return {k: {"joint": e.joint, "offset": [float(v) for v in e.offset]} for k, e in self.entries}

    @classmethod
    def from_json(cls, data: Any, layout: Layout, *, source: str = "joint map") -> JointMap:
        if not isinstance(data, dict):
            raise CaptureError(f"{source}: expected {{keypoint: {{joint: NAME, offset: [x, y, z]}}}}")
        entries = []
        for key, value in data.items():
            layout.index(key) if key in layout.keypoints else _unknown_keypoint(source, key, layout)
            if isinstance(value, str):
                value = {"joint": value}
            if not isinstance(value, dict) or not isinstance(value.get("joint"), str):
                raise CaptureError(f'{source}: keypoint {key!r} needs a joint name (joint = "NAME")')
            offset = value.get("offset", (0.0, 0.0, 0.0))
            try:
                off = tuple(float(v) for v in offset)
            except (TypeError, ValueError):
                off = ()
            if len(off) != 3:
                raise CaptureError(f"{source}: keypoint {key!r}: offset must be 3 numbers, got {offset!r}")
            entries.append((key, JointMapEntry(value["joint"], off)))  # type: ignore[arg-type]
        order = {k: i for i, k in enumerate(layout.keypoints)}
        entries.sort(key=lambda e: order[e[0]])
        return cls(layout, tuple(entries))

    @classmethod
    def load_toml(cls, path: str | os.PathLike[str], layout: Layout) -> JointMap:
        """Read a ``MAP.toml``: ``keypoint = "Joint"`` or ``[keypoint]`` tables with ``joint`` and ``offset``.

        An optional top-level ``layout = "coco17"`` must match ``layout``.
        """
        p = os.fspath(path)
        data = read_map_toml(p)
        declared = data.pop("layout", None)
        try:
            declared_name = None if declared is None else get_layout(str(declared)).name
        except CaptureError as err:
            raise CaptureError(f"{p}: {err}") from None
        if declared_name is not None and declared_name != layout.name:
            raise CaptureError(f"{p}: the map is for layout {declared}, but the keypoints are {layout.name}")
        return cls.from_json(data, layout, source=p)

    def resolve(self, joint_names: tuple[str, ...] | list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Index arrays for computation: ``(keypoint indices [n], joint indices [n], offsets [n, 3])``.

        CaptureError naming the unknown joints (and listing the skeleton's joints) if any entry's joint is missing.
        """
        names = list(joint_names)
        bad = [e.joint for _, e in self.entries if e.joint not in names]
        if bad:
            raise CaptureError(
                f"joint map names joints the skeleton does not have: {', '.join(sorted(set(bad)))}; "
                f"skeleton joints: {', '.join(names)}"
            )
        kp = np.array([self.layout.index(k) for k, _ in self.entries], dtype=np.int64)
        jt = np.array([names.index(e.joint) for _, e in self.entries], dtype=np.int64)
        off = np.array([e.offset for _, e in self.entries], dtype=np.float64).reshape(-1, 3)
        return kp, jt, off


def read_map_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The TOML of the joint map file ``path``, not yet checked against a layout (`JointMap.load_toml` does that).
    CaptureError when the file is missing, unreadable or not TOML."""
    p = os.fspath(path)
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise CaptureError(f"{p}: no such joint map file") from None
    except tomllib.TOMLDecodeError as err:
        raise CaptureError(f"{p}: not valid TOML ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise CaptureError(f"{p}: cannot read the joint map ({err})") from None


def _unknown_keypoint(source: str, key: str, layout: Layout) -> None:
    raise CaptureError(
        f"{source}: unknown keypoint {key!r} for layout {layout.name}; keypoints: {', '.join(layout.keypoints)}"
    )


# --- name rules -------------------------------------------------------------------------------------------------
def _side_and_core(name: str) -> tuple[str | None, str]:
    """Split a joint name into its side (``"left"``, ``"right"`` or None) and normalised core name."""
    n = name.split(":")[-1]
    n = re.sub(r"^(joint_|bip\d*[ _]|def[-_]|orgs?[-_]|cc_base_)", "", n, flags=re.IGNORECASE)
    low = n.lower()
    side = None
    m = re.match(r"^(left|right)(.*)$", low)
    if m:
        side, low = m.group(1), m.group(2)
    else:
        m = re.match(r"^(.*?)[._ -]([lr])$", low) or re.match(r"^(.*?)_([lr])_", low)
        if m:
            side, low = ("left" if m.group(2) == "l" else "right"), m.group(1)
        else:
            m = re.match(r"^([lr])[ _]?(.+)$", low)
            if m and re.sub(r"[\d_. -]", "", m.group(2)) in {c for cs in _CORES.values() for c in cs} | {
                "clavicle",
                "collar",
                "hand",
                "toes",
                "femur",
                "tibia",
                "humerus",
                "radius",
                "wrist",
                "foot",
            }:
                side, low = ("left" if m.group(1) == "l" else "right"), m.group(2)
    core = re.sub(r"[\d_. -]", "", low)
    return side, core


def _find(
    cores: tuple[str, ...], side: str | None, parsed: list[tuple[str | None, str]], names: list[str]
) -> int | None:
    for core in cores:
        hits = [j for j, (s, c) in enumerate(parsed) if s == side and c == core]
        # Several joints of one name-core: MakeHuman helpers ("__UpLeg_L" above "UpLeg_L") are skipped; of split
        # bones ("upperarm01.L" at the shoulder, "upperarm02.L" a twist joint down the arm; CMU "Neck" at the
        # base of the neck, "Neck1" half-way up) the first, nearest the root, is the anatomical joint.
        real = [j for j in hits if not names[j].split(":")[-1].startswith("_")]
        if hits:
            return (real or hits)[0]
    return None


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else None


def joint_map_by_rules(
    joint_names: tuple[str, ...] | list[str],
    parents: tuple[int, ...] | list[int],
    offsets: np.ndarray,
    world_positions: np.ndarray,
    world_rotations: np.ndarray,
    layout: Layout,
) -> JointMap:
    """A joint map for ``layout`` found from joint names.

    Args:
        joint_names, parents, offsets: the skeleton (``offsets [joints, 3]`` give bone lengths for sizing).
        world_positions, world_rotations: one reference pose ``[joints, 3]`` and ``[joints, 3, 3]`` (a natural
            standing frame is best; it orients the face and foot offsets).
        layout: the keypoint layout to map.

    Raises CaptureError listing the keypoints that could not be mapped and the skeleton's joints when the limbs
    (shoulders, elbows, wrists, hips, knees, ankles) are not all found.
    """
    names = list(joint_names)
    parsed = [_side_and_core(n) for n in names]
    pos = np.asarray(world_positions, dtype=np.float64)
    rot = np.asarray(world_rotations, dtype=np.float64)
    found: dict[str, int] = {}
    for side in ("left", "right"):
        for point, cores in _CORES.items():
            j = _find(cores, side, parsed, names)
            if j is not None:
                found[f"{side}_{point}"] = j
    for point, cores in _CENTRE.items():
        j = _find(cores, None, parsed, names)
        if j is not None:
            found[point] = j
    # "LeftShoulder" is the clavicle when an arm joint exists below it, the shoulder joint otherwise: handled by
    # priority order above. Same for "Hips" vs "LeftHip".
    limbs = [f"{s}_{p}" for s in ("left", "right") for p in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")]
    missing = [k for k in limbs if k not in found]
    if missing:
        raise CaptureError(
            f"cannot map the skeleton to {layout.name} keypoints by name: no joint found for "
            f"{', '.join(missing)}; skeleton joints: {', '.join(names)}; pass a joint map (--map MAP.toml)"
        )
    if "pelvis" not in found:
        found["pelvis"] = next(j for j, p in enumerate(parents) if p < 0)

    # Body frame of the reference pose: up (pelvis -> head or neck), left (right -> left shoulder), forward.
    top = found.get("head", found.get("neck"))
    shoulders = pos[found["left_shoulder"]] - pos[found["right_shoulder"]]
    hips = pos[found["left_hip"]] - pos[found["right_hip"]]
    up = _unit(pos[top] - pos[found["pelvis"]]) if top is not None else None
    if up is None:
        up = _unit(pos[found["left_shoulder"]] + pos[found["right_shoulder"]] - 2 * pos[found["left_ankle"]])
    left = _unit(shoulders + hips)
    if up is None or left is None:
        raise CaptureError("the skeleton's reference pose is degenerate (no up or left direction); pass --map")
    left = _unit(left - up * float(left @ up))
    forward = np.cross(left, up)
    bone = np.linalg.norm(np.asarray(offsets, dtype=np.float64), axis=1)

    def chain(j: int, stop: int) -> float:
        total = 0.0
        while j >= 0 and j != stop:
            total += bone[j]
            j = parents[j]
        return total

    leg = chain(found["left_ankle"], found["pelvis"])
    trunk = chain(top, found["pelvis"]) if top is not None else 0.4 * leg
    stature = (leg + trunk) / 0.851  # Winter: hip->ankle 0.491 H, hip->head joint 0.36 H

    def local(joint: int, up_fwd_left: tuple[float, float, float]) -> tuple[float, float, float]:
        a, b, c = up_fwd_left
        world = stature * (a * up + b * forward + c * left)
        return tuple(float(v) for v in rot[joint].T @ world)  # type: ignore[return-value]

    entries: list[tuple[str, JointMapEntry]] = []
    for key in layout.keypoints:
        entry: JointMapEntry | None = None
        if key in found and key not in ("head", "pelvis"):
            entry = JointMapEntry(names[found[key]])
        elif key == "hip" and "pelvis" in found:  # Halpe's mid-hip
            mid = 0.5 * (pos[found["left_hip"]] + pos[found["right_hip"]]) - pos[found["pelvis"]]
            entry = JointMapEntry(names[found["pelvis"]], tuple(float(v) for v in rot[found["pelvis"]].T @ mid))
        elif key in _FACE and "head" in found:
            entry = JointMapEntry(names[found["head"]], local(found["head"], _FACE[key]))
        elif key in _FACE and "neck" in found:
            a, b, c = _FACE[key]
            entry = JointMapEntry(names[found["neck"]], local(found["neck"], (a + 0.065, b, c)))
        else:
            m = re.match(r"^(left|right)_(big_toe|small_toe|heel|foot_index|pinky|index|thumb)$", key)
            if m:
                entry = _extremity(m.group(1), m.group(2), found, names, pos, rot, stature, up, forward, left)
        if entry is not None:
            entries.append((key, entry))
    return JointMap(layout, tuple(entries))


def _extremity(
    side: str,
    part: str,
    found: dict[str, int],
    names: list[str],
    pos: np.ndarray,
    rot: np.ndarray,
    stature: float,
    up: np.ndarray,
    forward: np.ndarray,
    left: np.ndarray,
) -> JointMapEntry | None:
    sign = 1.0 if side == "left" else -1.0
    if part in ("pinky", "index", "thumb"):
        hand, elbow = found[f"{side}_wrist"], found[f"{side}_elbow"]
        along = _unit(pos[hand] - pos[elbow])
        if along is None:
            return None
        length = {"pinky": 0.05, "index": 0.055, "thumb": 0.03}[part] * stature
        return JointMapEntry(names[hand], tuple(float(v) for v in rot[hand].T @ (along * length)))
    ankle = found[f"{side}_ankle"]
    toe = found.get(f"{side}_toe")
    if part in ("big_toe", "foot_index", "small_toe"):
        if toe is not None:
            world = stature * (0.017 * forward + (0.02 * sign * left if part == "small_toe" else 0.0))
            return JointMapEntry(names[toe], tuple(float(v) for v in rot[toe].T @ world))
        world = stature * (0.11 * forward - 0.03 * up + (0.02 * sign * left if part == "small_toe" else 0.0))
        return JointMapEntry(names[ankle], tuple(float(v) for v in rot[ankle].T @ world))
    world = stature * (-0.03 * forward - 0.033 * up)  # heel
    return JointMapEntry(names[ankle], tuple(float(v) for v in rot[ankle].T @ world))
