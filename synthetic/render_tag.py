"""The tag a synthetic render carries inside its MP4 file, so that it is recognised for sure (``--model auto`` runs
the colour-marker detector on renders, and only on them).

Format: one ISO base media file format (MP4) top-level box appended after the file's last box: 4 bytes of box size
(big-endian, header included), the type ``uuid``, the 16 bytes of `TAG_UUID` (a user extension type: readers skip
boxes they do not know, so the video decodes exactly as before), then UTF-8 JSON::

    {"generator": "monocap synth", "version": 1, "layout": "coco17", "frames": 105, "width": 640, "height": 480,
     "fps": 30.0}

`read_render_tag` walks the file's top-level boxes (a few reads, whatever the video's length) and returns the tag,
or None for any file without it (another MP4, an AVI, a re-encoded or remuxed render: remuxing drops unknown boxes).
A caller confirms the tag against the video as opened (frame count and size), so a tagged file that was cut or
edited in place is not taken for a render either.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from .errors import SyntheticError

TAG_UUID = bytes.fromhex("166fc062a0a1411f8e6e0b3913551f01")
GENERATOR = "monocap synth"
VERSION = 1
_MAX_BOXES = 10_000  # top-level boxes walked at most (an MP4 has a handful)
_MAX_PAYLOAD = 1 << 16


@dataclass(frozen=True)
class RenderTag:
    """What a render's tag says.

    Attributes:
        layout: the keypoint layout whose marker colours are drawn (`capture.markers.marker_colors`).
        frames: frames in the video; width, height: frame size in pixels; fps: frame rate.
    """

    layout: str
    frames: int
    width: int
    height: int
    fps: float

    def matches(self, frames: int | None, width: int, height: int) -> bool:
        """Whether a video of ``frames`` (None: unknown) frames of ``width`` x ``height`` is this render."""
        return (width, height) == (self.width, self.height) and (frames is None or frames == self.frames)


def write_render_tag(path: str | os.PathLike[str], tag: RenderTag) -> None:
    """Append ``tag`` to the MP4 file ``path`` as a top-level ``uuid`` box. SyntheticError when the file is not an
    MP4 (its first box is not ``ftyp``)."""
    if _first_type(Path(path)) != b"ftyp":
        raise SyntheticError(f"{path}: not an MP4 file; the render tag goes into MP4 files only")
    body = {"generator": GENERATOR, "version": VERSION, **{k: getattr(tag, k) for k in tag.__dataclass_fields__}}
    payload = json.dumps(body, separators=(",", ":")).encode("utf-8")
    box = struct.pack(">I4s", 8 + len(TAG_UUID) + len(payload), b"uuid") + TAG_UUID + payload
    with open(path, "ab") as f:
        f.write(box)


def _first_type(path: Path) -> bytes | None:
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError:
        return None
    return head[4:8] if len(head) == 8 else None


def read_render_tag(path: str | os.PathLike[str]) -> RenderTag | None:
    """The tag of a synthetic render, or None when ``path`` carries none (or cannot be read)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            offset = 0
            for _ in range(_MAX_BOXES):
                if offset + 8 > size:
                    return None
                f.seek(offset)
                length, kind = struct.unpack(">I4s", f.read(8))
                header = 8
                if offset == 0 and kind != b"ftyp":
                    return None
                if length == 1:  # a 64-bit size follows
                    (length,) = struct.unpack(">Q", f.read(8))
                    header = 16
                elif length == 0:  # the box runs to the end of the file
                    length = size - offset
                if length < header or offset + length > size:
                    return None
                if kind == b"uuid" and length - header > len(TAG_UUID) and f.read(len(TAG_UUID)) == TAG_UUID:
                    return _parse(f.read(min(length - header - len(TAG_UUID), _MAX_PAYLOAD)))
                offset += length
    except (OSError, struct.error):
        return None
    return None


def _parse(payload: bytes) -> RenderTag | None:
    try:
        data = json.loads(payload.decode("utf-8"))
        if data.get("generator") != GENERATOR or data.get("version") != VERSION:
            return None
        tag = RenderTag(str(data["layout"]), int(data["frames"]), int(data["width"]), int(data["height"]),
                        float(data["fps"]))  # fmt: skip
    except (UnicodeDecodeError, json.JSONDecodeError, AttributeError, KeyError, TypeError, ValueError):
        return None
    return tag
