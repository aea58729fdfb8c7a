"""`Skeleton`: a BVH hierarchy as flat arrays in topological order.

Conventions: joints are listed in file order (depth-first), so ``parents[j] < j``; roots have parent -1. Offsets are
in the file's own units. Channel names are BVH's (``Xposition`` ... ``Zrotation``); the order of the rotation
channels is the order of rotation (intrinsic, R = R1 R2 R3, see `bvh.rotations`). A position channel on a joint
*replaces* that coordinate of its OFFSET for the frame (as Blender and Assimp read it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import BVHError

CHANNEL_NAMES: tuple[str, ...] = (
    "Xposition",
    "Yposition",
    "Zposition",
    "Xrotation",
    "Yrotation",
    "Zrotation",
)
_CANONICAL = {name.lower(): name for name in CHANNEL_NAMES}


def canonical_channel(name: str) -> str | None:
    """The canonical spelling of a channel name (case-insensitive), or None if it is not a BVH channel."""
    return _CANONICAL.get(name.lower())


def _frozen(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class EndSite:
    """An End Site: a leaf point fixed to joint ``parent`` at ``offset [3]`` (file units); ``name`` if written."""

    parent: int
    offset: np.ndarray
    name: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _frozen(np.reshape(self.offset, 3)))


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A BVH hierarchy.

    Attributes:
        names: joint names ``[joints]``, unique, kept exactly as written (``mixamorig:Hips``, ``pelvis.R``).
        parents: parent index per joint ``[joints]``, -1 for a root, ``parents[j] < j``.
        offsets: OFFSET per joint ``[joints, 3]``, file units.
        channels: channel names per joint, in file order (0 to 6 names each).
        end_sites: End Sites, in file order.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[EndSite, ...] = field(default=())

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        object.__setattr__(self, "channels", tuple(tuple(c) for c in self.channels))
        object.__setattr__(self, "end_sites", tuple(self.end_sites))
        object.__setattr__(self, "offsets", _frozen(np.reshape(self.offsets, (-1, 3))))
        n = len(self.names)
        if not (len(self.parents) == len(self.channels) == self.offsets.shape[0] == n):
            raise BVHError(
                f"skeleton arrays disagree: {n} names, {len(self.parents)} parents, "
                f"{self.offsets.shape[0]} offsets, {len(self.channels)} channel lists"
            )
        if n == 0:
            raise BVHError("a skeleton needs at least one joint")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise BVHError(f"duplicate joint names: {', '.join(dup)}")
        for j, p in enumerate(self.parents):
            if not -1 <= p < j:
                raise BVHError(f"joint {self.names[j]!r}: parent index {p} is not an earlier joint")
        for j, chans in enumerate(self.channels):
            for c in chans:
                if c not in CHANNEL_NAMES:
                    raise BVHError(f"joint {self.names[j]!r}: unknown channel {c!r}; valid: {', '.join(CHANNEL_NAMES)}")
            if len(set(chans)) != len(chans):
                raise BVHError(f"joint {self.names[j]!r}: repeated channel in {' '.join(chans)}")
        for site in self.end_sites:
            if not 0 <= site.parent < n:
                raise BVHError(f"End Site parent index {site.parent} is not a joint")

    # --- sizes and lookups -------------------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.names)

    @cached_property
    def channel_start(self) -> tuple[int, ...]:
        """Index of each joint's first channel in a frame's values ``[joints]``."""
        starts, total = [], 0
        for chans in self.channels:
            starts.append(total)
            total += len(chans)
        return tuple(starts)

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    @cached_property
    def roots(self) -> tuple[int, ...]:
        return tuple(j for j, p in enumerate(self.parents) if p < 0)

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        kids: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents):
            if p >= 0:
                kids[p].append(j)
        return tuple(tuple(k) for k in kids)

    def index(self, name: str) -> int:
        """Index of joint ``name``; BVHError listing the joint names when there is none."""
        try:
            return self.names.index(name)
        except ValueError:
            raise BVHError(f"no joint named {name!r}; joints: {', '.join(self.names)}") from None

    def rotation_order(self, joint: int) -> str:
        """The joint's rotation channels as axis letters in file order, e.g. ``"ZXY"`` (``""`` for none)."""
        return "".join(c[0] for c in self.channels[joint] if c.endswith("rotation"))

    @cached_property
    def rotation_columns(self) -> tuple[tuple[int, ...], ...]:
        """Per joint, the value columns of its rotation channels, in file order."""
        return tuple(
            tuple(self.channel_start[j] + i for i, c in enumerate(chans) if c.endswith("rotation"))
            for j, chans in enumerate(self.channels)
        )

    @cached_property
    def position_columns(self) -> np.ndarray:
        """Per joint and axis, the value column of its position channel, or -1: ``[joints, 3]`` int."""
        cols = np.full((self.num_joints, 3), -1, dtype=np.int64)
        for j, chans in enumerate(self.channels):
            for i, c in enumerate(chans):
                if c.endswith("position"):
                    cols[j, "XYZ".index(c[0])] = self.channel_start[j] + i
        return cols

    def channel_labels(self) -> list[str]:
        """One label per value column: ``"<joint>.<channel>"``."""
        return [f"{name}.{c}" for name, chans in zip(self.names, self.channels, strict=True) for c in chans]

    def rest_positions(self) -> np.ndarray:
        """World positions ``[joints, 3]`` with all rotations zero and offsets as written (file units)."""
        out = np.zeros((self.num_joints, 3))
        for j, p in enumerate(self.parents):
            out[j] = self.offsets[j] + (out[p] if p >= 0 else 0.0)
        return out

    def scaled(self, factor: float) -> Skeleton:
        """The same hierarchy with every offset (joints and End Sites) multiplied by ``factor``."""
        sites = tuple(EndSite(s.parent, s.offset * factor, s.name) for s in self.end_sites)
        return Skeleton(self.names, self.parents, self.offsets * factor, self.channels, sites)

    def same_hierarchy(self, other: Skeleton) -> bool:
        """True when names, parents, channel lists, offsets and End Sites are identical."""
        return (
            self.names == other.names
            and self.parents == other.parents
            and self.channels == other.channels
            and np.array_equal(self.offsets, other.offsets)
            and len(self.end_sites) == len(other.end_sites)
            and all(
                a.parent == b.parent and a.name == b.name and np.array_equal(a.offset, b.offset)
                for a, b in zip(self.end_sites, other.end_sites, strict=True)
            )
        )
