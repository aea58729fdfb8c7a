"""Reading BVH text: `load` and `loads` (the HIERARCHY part is parsed by `bvh.hierarchy`).

What is accepted (as real files write it): tabs, CRLF, blank lines, trailing and leading spaces, scientific notation,
``Frames: 0``, Frame Time without a leading zero, ROOTs with 0, 3 or 6 channels in any order, several ROOTs,
non-root joints with position channels, leaf joints without End Site, ``End Site`` / ``End site`` with or without a
name, names with ``:``, ``.`` and spaces (kept as written, inner whitespace collapsed to one space).

Declared frame count vs data lines: the declared count is read; extra lines give a `BVHWarning`; missing lines are
a `BVHError` unless ``strict=False``, which reads the complete frames that are there.

Errors carry ``path:line:column`` and say what was expected. The motion block is parsed straight from the file's
bytes: each number as an integer and a power of ten, in numpy passes (`bvh.fixed_point`: decimals and exponents,
the same float64 bits as ``float()``, with no text parser whose speed varies between builds), else, where that
finds anything it does not read, by numpy's float reader (``np.loadtxt``, which also checks that every line has the
same number of values); only when that does not add up either is it re-read line by line to find the faulty place
or count the extra lines.
"""

from __future__ import annotations

import io
import os
import re
import warnings
from typing import BinaryIO

import numpy as np

from .errors import BVHError
from .fixed_point import fixed_point_stream, fixed_point_values
from .hierarchy import _Header, _HierarchyParser, _is_count
from .motion import Motion


class BVHWarning(UserWarning):
    """Something readable but suspicious in a BVH file (for example more data lines than declared frames)."""


_FRAMES = re.compile(rb"^\s*Frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"^\s*Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _split_header(raw: bytes) -> tuple[list[str], int, int, float, int]:
    """Find MOTION, Frames and Frame Time. Returns (hierarchy lines, frames, data offset, frame time, data line)."""
    pos = 0
    lines: list[str] = []
    motion_line = None
    n = 0
    while pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        line = raw[pos:end]
        n += 1
        pos = end + 1
        if line.strip().upper() == b"MOTION":
            motion_line = n
            break
        lines.append(_decode(line))
    if motion_line is None:
        _HierarchyParser(_Header(lines)).parse()  # report a broken hierarchy first
        raise BVHError(
            "no MOTION section: the file ends after the hierarchy; expected MOTION, Frames, Frame Time",
            line=n,
            column=1,
        )
    fields = {}
    for key, pattern in (("Frames", _FRAMES), ("Frame Time", _FRAME_TIME)):
        while True:
            end = raw.find(b"\n", pos)
            end = len(raw) if end < 0 else end
            line = raw[pos:end]
            n += 1
            pos = end + 1
            if line.strip():
                break
            if pos > len(raw):
                raise BVHError(f"file ends early; expected '{key}:'", line=n, column=1)
        m = pattern.match(line)
        if not m:
            raise BVHError(f"expected '{key}: <number>', found {_decode(line.strip())!r}", line=n, column=1)
        fields[key] = (m.group(1).decode("latin-1"), n)
    frames_text, frames_line = fields["Frames"]
    if not _is_count(frames_text):
        raise BVHError(f"Frames must be a whole number >= 0, found {frames_text!r}", line=frames_line, column=1)
    time_text, time_line = fields["Frame Time"]
    try:
        frame_time = float(time_text)
    except ValueError:
        raise BVHError(f"bad Frame Time {time_text!r}; expected seconds per frame", line=time_line, column=1) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise BVHError(f"Frame Time must be positive, found {time_text!r}", line=time_line, column=1)
    return lines, int(frames_text), min(pos, len(raw)), frame_time, n + 1


def _slow_values(data: bytes, first_line: int, channels: int, frames: int, strict: bool) -> np.ndarray:
    """Line-by-line read of the motion block, to find and report exactly what is wrong."""
    rows: list[list[float]] = []
    extra = 0
    next_line = first_line  # the line after the last frame read
    for n, raw_line in enumerate(data.split(b"\n"), start=first_line):
        line = _decode(raw_line)
        tokens = list(re.finditer(r"\S+", line))
        if not tokens:
            continue
        if len(rows) >= frames:
            extra += 1
            continue
        if len(tokens) != channels:
            if not strict and len(tokens) < channels and len(rows) < frames:
                break  # a cut-off last line
            raise BVHError(
                f"frame {len(rows)} has {len(tokens)} values; expected {channels} (one per channel)",
                line=n,
                column=1,
            )
        row = []
        for m in tokens:
            try:
                if "_" in m.group():
                    raise ValueError
                value = float(m.group())
            except ValueError:
                raise BVHError(f"bad number {m.group()!r} in frame {len(rows)}", line=n, column=m.start() + 1) from None
            if not np.isfinite(value):
                raise BVHError(
                    f"{m.group()!r} in frame {len(rows)} is not a finite number", line=n, column=m.start() + 1
                )
            row.append(value)
        rows.append(row)
        next_line = n + 1
    if len(rows) < frames and strict:
        raise BVHError(
            f"frame {len(rows)} is missing: the file declares {frames} frames but has {len(rows)}; it may be cut "
            "short (read what is there with strict=False)",
            line=next_line,
            column=1,
        )
    if extra:
        warnings.warn(f"{extra} data lines after the {frames} declared frames were ignored", BVHWarning, stacklevel=4)
    return np.array(rows, dtype=np.float64).reshape(len(rows), channels)


def _fast_values(raw: bytes, data_at: int, channels: int, frames: int) -> np.ndarray | None:
    """The motion block read by numpy's C reader, or None when it does not add up (then `_slow_values` reports).

    Reads one row more than declared to notice extra lines; every row read must have ``channels`` values.
    The text is not copied (the reader streams from a view of ``raw``).
    """
    stream = io.BytesIO(raw)
    stream.seek(data_at)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no data" / blank-line notices of loadtxt
            values = np.loadtxt(stream, dtype=np.float64, comments=None, ndmin=2, max_rows=frames + 1)
    except ValueError:
        return None
    if values.shape[0] < frames or (values.size and values.shape[1] != channels):
        return None
    if not np.isfinite(values).all():
        return None
    if values.shape[0] > frames:
        return None  # extra lines: the slow path counts them and warns
    return values


def _parse(raw: bytes, strict: bool, rest: BinaryIO | None = None) -> Motion:
    """The motion of ``raw``, the whole file; or with ``rest``, of ``raw`` (its text up to past the Frame Time
    line) and then the rest of the open file ``rest``, read in pieces by the fast path (`fixed_point_stream`);
    where that does not read it, the file is read whole from its start and parsed again."""
    lines, frames, data_at, frame_time, data_line = _split_header(raw)
    skeleton = _HierarchyParser(_Header(lines, motion_line=len(lines) + 1)).parse()
    channels = skeleton.num_channels
    if rest is not None:
        values = fixed_point_stream(raw[data_at:], rest, channels, frames) if channels and frames else None
        if values is None:
            rest.seek(0)
            return _parse(rest.read(), strict)
    elif channels == 0:
        if raw[data_at:].strip():
            warnings.warn(
                f"the hierarchy has no channels; the values after Frame Time (line {data_line}) were ignored",
                BVHWarning,
                stacklevel=3,
            )
        values = np.zeros((frames, 0))
    elif frames == 0:
        values = _slow_values(raw[data_at:], data_line, channels, frames, strict) if raw[data_at:].strip() else None
        values = np.zeros((0, channels)) if values is None else values
    else:
        values = fixed_point_values(raw, data_at, channels, frames)
        if values is None:
            values = _fast_values(raw, data_at, channels, frames)
        if values is None:
            values = _slow_values(raw[data_at:], data_line, channels, frames, strict)
    values.flags.writeable = False  # handed to Motion without a copy
    return Motion(skeleton, frame_time, values)


def loads(text: str, *, strict: bool = True) -> Motion:
    """Parse BVH text. ``strict=False`` reads the complete frames of a file that is cut short."""
    return _parse(text.encode("utf-8"), strict)


_HEADER_END = re.compile(rb"^[ \t]*MOTION[ \t\r]*\n.*?^[ \t]*Frame[ \t]+Time[ \t]*:[^\n]*\n", re.I | re.M | re.S)
HEADER_BYTES = 1 << 16  # read first; then as much again each time, until the header (to its Frame Time line) is in
MAX_HEADER_BYTES = 1 << 24  # beyond this without one, the file is read whole (and its error found there)


def load(path: str | os.PathLike[str], *, strict: bool = True) -> Motion:
    """Read a BVH file. Errors are `BVHError` located as ``path:line:column``.

    The header is read first; the motion block then goes from the file to the values in pieces (`_parse`), so
    that the file's text is never in memory whole unless the fast path cannot read it."""
    p = os.fspath(path)
    try:
        with open(p, "rb") as f:
            head = f.read(HEADER_BYTES)
            found = _HEADER_END.search(head) is not None
            while not found and len(head) < MAX_HEADER_BYTES and (more := f.read(len(head))):  # doubling
                head += more
                found = _HEADER_END.search(head) is not None
            if not found:  # no header that the motion block could follow: the whole file, for the errors
                head += f.read()
            try:
                return _parse(head, strict, f if found else None)
            except BVHError as err:
                raise err.with_path(p) from None
    except FileNotFoundError:
        raise BVHError("no such file", path=p) from None
    except IsADirectoryError:
        raise BVHError("is a directory, not a BVH file", path=p) from None
    except OSError as err:
        raise BVHError(f"cannot read: {err.strerror}", path=p) from None
