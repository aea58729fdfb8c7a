"""Writing BVH text: `dumps` and `dump`.

The hierarchy is written as it was read: names, offsets (shortest repr that round-trips exactly), channel lists in
their order (``CHANNELS 0`` for a joint without channels), End Sites with their names. Frame Time is written as
Python's shortest exact repr of the float. Channel values are written with 6 decimals (``%.6f``, as Blender
writes them; a channel constant over a block of frames without its trailing zeros), so load -> dump -> load
reproduces every value within 5e-7 absolute (1e-6 degrees, a micrometre in metres) and the reader takes its
fast path (`bvh.fixed_point`) on every file this writer makes (values beyond 9e9, past 2^53 as integers, through
`bvh.long_numbers`).
Tabs indent, LF ends lines. (End Sites of a joint follow its child joints.)
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from .errors import BVHError
from .motion import Motion
from .skeleton import Skeleton

VALUE_FORMAT = "%.6f"


def _fixed(x: float) -> str:
    """``x`` as `VALUE_FORMAT` writes it, without trailing zeros (``90``, ``0.5``; never ``-0``)."""
    s = (VALUE_FORMAT % x).rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _num(x: float) -> str:
    r = repr(float(x))
    return "0" if r in ("0.0", "-0.0") else (r[:-2] if r.endswith(".0") else r)


def hierarchy_text(skeleton: Skeleton) -> str:
    """The ``HIERARCHY`` section of ``skeleton`` as BVH text (ending with a newline)."""
    out = ["HIERARCHY"]
    sites: dict[int, list[int]] = {}
    for n, site in enumerate(skeleton.end_sites):
        sites.setdefault(site.parent, []).append(n)

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        keyword = "ROOT" if skeleton.parents[j] < 0 else "JOINT"
        out.append(f"{pad}{keyword} {skeleton.names[j]}")
        out.append(f"{pad}{{")
        off = skeleton.offsets[j]
        out.append(f"{pad}\tOFFSET {_num(off[0])} {_num(off[1])} {_num(off[2])}")
        chans = skeleton.channels[j]
        # always a CHANNELS line ("CHANNELS 0" for a fixed joint): some readers (bvhio) require one per joint
        out.append(f"{pad}\tCHANNELS {len(chans)}" + "".join(f" {c}" for c in chans))
        for child in skeleton.children[j]:
            emit(child, depth + 1)
        for n in sites.get(j, []):
            site = skeleton.end_sites[n]
            name = f" {site.name}" if site.name else ""
            out.append(f"{pad}\tEnd Site{name}")
            out.append(f"{pad}\t{{")
            o = site.offset
            out.append(f"{pad}\t\tOFFSET {_num(o[0])} {_num(o[1])} {_num(o[2])}")
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    for root in skeleton.roots:
        emit(root, 0)
    return "\n".join(out) + "\n"


def motion_text(motion: Motion) -> str:
    """The ``MOTION`` section: frame count, Frame Time and one line of values per frame."""
    values = np.where(motion.values == 0.0, 0.0, motion.values)  # no "-0"
    head = f"MOTION\nFrames: {motion.num_frames}\nFrame Time: {motion.frame_time!r}\n"
    channels = values.shape[1]
    if motion.num_frames == 0:
        return head
    if channels == 0:
        return head + "\n" * motion.num_frames
    # One formatting call per block of frames keeps Python overhead per number small; a channel that is constant
    # over the block (common: fixed joints, unused position channels) is formatted once, as a literal.
    block = max(1, 20000 // channels)
    parts = [head]
    for start in range(0, motion.num_frames, block):
        chunk = values[start : start + block]
        const = np.all(chunk == chunk[0], axis=0)
        fields = [_fixed(chunk[0, c]) if const[c] else VALUE_FORMAT for c in range(channels)]
        row = " ".join(fields) + "\n"
        varying = chunk[:, ~const] if const.any() else chunk
        parts.append((row * chunk.shape[0]) % tuple(varying.ravel().tolist()) if varying.size else row * len(chunk))
    return "".join(parts)


def dumps(motion: Motion) -> str:
    """BVH text for ``motion``."""
    return hierarchy_text(motion.skeleton) + motion_text(motion)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def dump(motion: Motion, path: str | os.PathLike[str]) -> None:
    """Write ``motion`` to ``path`` atomically: a temporary file in the same folder, then a rename, so an
    interrupted write never leaves a half-written file."""
    target = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(target))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".bvh", dir=folder)
    except OSError as err:
        raise BVHError(f"cannot write here: {err.strerror}; choose an existing, writable folder", path=target) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(hierarchy_text(motion.skeleton))
            f.write(motion_text(motion))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
