"""Reading BVH text: `load` and `loads`.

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
from dataclasses import dataclass

import numpy as np

from .errors import BVHError
from .fixed_point import fixed_point_values
from .motion import Motion
from .skeleton import EndSite, Skeleton, canonical_channel


class BVHWarning(UserWarning):
    """Something readable but suspicious in a BVH file (for example more data lines than declared frames)."""


@dataclass
class _Token:
    text: str
    line: int
    column: int


_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_FRAMES = re.compile(rb"^\s*Frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"^\s*Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


class _Header:
    """Tokens of the hierarchy part, with positions, consumed by a recursive-descent parser."""

    def __init__(self, lines: list[str], motion_line: int | None = None):
        self.tokens: list[_Token] = []
        self.motion_line = motion_line  # where MOTION stands, if the file has one
        for n, line in enumerate(lines, start=1):
            for m in _TOKEN.finditer(line):
                self.tokens.append(_Token(m.group(), n, m.start() + 1))
        self.pos = 0
        self.last_line = max(len(lines), 1)

    def peek(self) -> _Token | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def next(self, expected: str) -> _Token:
        tok = self.peek()
        if tok is None:
            if self.motion_line is not None:
                raise BVHError(f"MOTION comes too early; expected {expected}", line=self.motion_line, column=1)
            raise BVHError(f"file ends early; expected {expected}", line=self.last_line, column=1)
        self.pos += 1
        return tok

    def rest_of_line(self, line: int) -> list[_Token]:
        out = []
        while (tok := self.peek()) is not None and tok.line == line and tok.text != "{":
            out.append(tok)
            self.pos += 1
        return out


def _is_count(text: str) -> bool:
    """A whole number written with ASCII digits only (``str.isdigit`` also accepts '²', which int() rejects)."""
    return text.isascii() and text.isdigit()


def _number(tok: _Token, what: str) -> float:
    try:
        if "_" in tok.text:  # float() accepts 1_000; BVH readers do not
            raise ValueError
        value = float(tok.text)
    except ValueError:
        raise BVHError(f"bad number {tok.text!r} in {what}", line=tok.line, column=tok.column) from None
    if not np.isfinite(value):
        raise BVHError(f"{tok.text!r} in {what} is not a finite number", line=tok.line, column=tok.column)
    return value


class _HierarchyParser:
    def __init__(self, header: _Header):
        self.h = header
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[list[float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: list[EndSite] = []
        self.where: dict[str, _Token] = {}

    def parse(self) -> Skeleton:
        tok = self.h.next("HIERARCHY")
        if tok.text.upper() != "HIERARCHY":
            raise BVHError(f"expected HIERARCHY, found {tok.text!r}", line=tok.line, column=tok.column)
        while (tok := self.h.peek()) is not None and tok.text.upper() == "ROOT":
            self.h.pos += 1
            self._joint(tok, parent=-1)
        if not self.names:
            tok = self.h.peek()
            found = repr(tok.text) if tok else "end of file"
            raise BVHError(
                f"expected ROOT after HIERARCHY, found {found}",
                line=tok.line if tok else (self.h.motion_line or self.h.last_line),
                column=tok.column if tok else 1,
            )
        try:
            return Skeleton(
                tuple(self.names),
                tuple(self.parents),
                np.array(self.offsets),
                tuple(self.channels),
                tuple(self.end_sites),
            )
        except BVHError as err:
            raise BVHError(err.message, line=1, column=1) from None

    def _joint(self, keyword: _Token, parent: int) -> None:
        name_tokens = self.h.rest_of_line(keyword.line)
        if not name_tokens:
            raise BVHError(f"{keyword.text} needs a name", line=keyword.line, column=keyword.column)
        name = " ".join(t.text for t in name_tokens)
        if name in self.where:
            raise BVHError(
                f"duplicate joint name {name!r} (first at line {self.where[name].line})",
                line=name_tokens[0].line,
                column=name_tokens[0].column,
            )
        self.where[name] = name_tokens[0]
        self._brace_open(f"'{{' after {keyword.text} {name}")
        index = len(self.names)
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append(self._offset(name))
        self.channels.append(self._channels(name))
        while True:
            tok = self.h.next(f"'}}' closing joint {name!r}")
            word = tok.text.upper()
            if tok.text == "}":
                return
            if word == "JOINT":
                self._joint(tok, parent=index)
            elif word == "END":
                self._end_site(tok, index)
            else:
                raise BVHError(
                    f"unknown keyword {tok.text!r} in joint {name!r}; expected JOINT, End Site or '}}'",
                    line=tok.line,
                    column=tok.column,
                )

    def _brace_open(self, expected: str) -> None:
        tok = self.h.next(expected)
        if tok.text != "{":
            raise BVHError(f"expected {expected}, found {tok.text!r}", line=tok.line, column=tok.column)

    def _offset(self, owner: str) -> list[float]:
        tok = self.h.next(f"OFFSET of {owner!r}")
        if tok.text.upper() != "OFFSET":
            raise BVHError(f"expected OFFSET in {owner!r}, found {tok.text!r}", line=tok.line, column=tok.column)
        values = []
        for _ in range(3):
            t = self.h.next(f"3 numbers after OFFSET in {owner!r}")
            if t.line != tok.line or t.text in "{}":
                raise BVHError(f"OFFSET of {owner!r} needs 3 numbers", line=tok.line, column=tok.column)
            values.append(_number(t, f"OFFSET of {owner!r}"))
        return values

    def _channels(self, owner: str) -> tuple[str, ...]:
        tok = self.h.peek()
        if tok is None or tok.text.upper() != "CHANNELS":
            return ()  # a joint without CHANNELS is a fixed joint
        self.h.pos += 1
        count_tok = self.h.next(f"channel count after CHANNELS in {owner!r}")
        if not _is_count(count_tok.text):
            raise BVHError(
                f"expected a channel count (0 to 6) after CHANNELS, found {count_tok.text!r}",
                line=count_tok.line,
                column=count_tok.column,
            )
        count = int(count_tok.text)
        names = self.h.rest_of_line(count_tok.line)
        if len(names) != count or count > 6:
            raise BVHError(
                f"CHANNELS of {owner!r} says {count} but lists {len(names)} names",
                line=count_tok.line,
                column=count_tok.column,
            )
        out = []
        for t in names:
            canon = canonical_channel(t.text)
            if canon is None:
                raise BVHError(
                    f"unknown channel {t.text!r}; valid: Xposition Yposition Zposition Xrotation Yrotation Zrotation",
                    line=t.line,
                    column=t.column,
                )
            if canon in out:
                raise BVHError(f"channel {canon} listed twice in {owner!r}", line=t.line, column=t.column)
            out.append(canon)
        return tuple(out)

    def _end_site(self, tok: _Token, parent: int) -> None:
        rest = self.h.rest_of_line(tok.line)
        if not rest or rest[0].text.lower() != "site":
            raise BVHError("expected 'End Site'", line=tok.line, column=tok.column)
        name = " ".join(t.text for t in rest[1:]) or None
        owner = f"End Site of {self.names[parent]!r}"
        self._brace_open(f"'{{' after {owner}")
        offset = self._offset(owner)
        close = self.h.next(f"'}}' closing {owner}")
        if close.text != "}":
            raise BVHError(f"expected '}}' closing {owner}, found {close.text!r}", line=close.line, column=close.column)
        self.end_sites.append(EndSite(parent, np.array(offset), name))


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


def _parse(raw: bytes, strict: bool) -> Motion:
    lines, frames, data_at, frame_time, data_line = _split_header(raw)
    skeleton = _HierarchyParser(_Header(lines, motion_line=len(lines) + 1)).parse()
    channels = skeleton.num_channels
    values = None
    if channels == 0:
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


def load(path: str | os.PathLike[str], *, strict: bool = True) -> Motion:
    """Read a BVH file. Errors are `BVHError` located as ``path:line:column``."""
    p = os.fspath(path)
    try:
        with open(p, "rb") as f:
            raw = f.read()
    except FileNotFoundError:
        raise BVHError("no such file", path=p) from None
    except IsADirectoryError:
        raise BVHError("is a directory, not a BVH file", path=p) from None
    except OSError as err:
        raise BVHError(f"cannot read: {err.strerror}", path=p) from None
    try:
        return _parse(raw, strict)
    except BVHError as err:
        raise err.with_path(p) from None
