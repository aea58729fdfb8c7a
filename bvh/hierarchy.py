"""Reading the HIERARCHY part of BVH text (`bvh.parser` finds it and reads the motion block): tokens with their
line and column, and a recursive-descent parser into a `Skeleton`. Errors are `BVHError` at ``line:column``."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .errors import BVHError
from .skeleton import EndSite, Skeleton, canonical_channel


@dataclass
class _Token:
    text: str
    line: int
    column: int


_TOKEN = re.compile(r"[{}]|[^\s{}]+")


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
