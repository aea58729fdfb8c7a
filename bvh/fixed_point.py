"""The motion block's fast path: plain decimals (``-17.3198``, ``0``, ``.5``) read as integers.

A token of the form ``[+-]digits[.digits]`` with ``k`` digits after the point is the integer ``m`` of its digits
over ``10^k``. numpy's text reader (``np.fromstring(sep=" ")``) parses integers about four times as fast as
``np.loadtxt`` parses floats (no correctly rounded ``strtod`` per value), and ``m / 10^k`` in float64 is the
correctly rounded value of the decimal whenever ``|m| < 2^53`` and ``k <= 22`` (both operands are exact, and IEEE
division rounds its exact quotient): the result is bit for bit what ``float(token)`` gives, negative zero included.
Most writers print a fixed number of decimals (CMU's ``%.4f``, Blender's ``%.6f``), so this covers most real
files; a block with anything else (an exponent, ``nan``, more than 15 significant digits, an odd character) returns
None and the caller reads it as floats.
Checked here, since that reader neither checks lines nor stops loudly on everything: every line holds ``channels``
numbers, every number at most one point and a digit, and the reader gives exactly one integer per number (it
would read ``1-2`` as two, and it warns where it stops short: ``1e5``, ``nan``, ``1,5``).

The block is read in pieces of about `PIECE_BYTES` cut at line ends, each parsed into its rows of a preallocated
array, so a load's peak memory stays near the file's bytes plus the values.
"""

from __future__ import annotations

import warnings

import numpy as np

PIECE_BYTES = 1 << 16  # text per piece: small enough that its temporaries stay a few MB, large enough to be fast
_SPACE = b" \t\r\n"
_POW10 = 10.0 ** np.arange(23)  # exact in float64
_EXACT = 2**53  # integers below this are exact in float64
_DOT, _MINUS, _PLUS, _NEWLINE = ord("."), ord("-"), ord("+"), ord("\n")


def fixed_point_values(raw: bytes, start: int, channels: int, frames: int) -> np.ndarray | None:
    """The ``[frames, channels]`` float64 values of ``raw[start:]``, or None unless the block is exactly
    ``frames`` lines (blank lines aside) of ``channels`` plain decimals each (then the caller reads it as floats
    and reports what is wrong)."""
    out = np.empty((frames, channels))
    row = 0
    pos, end = start, len(raw)
    while pos < end:
        cut = raw.find(b"\n", min(pos + PIECE_BYTES, end))
        stop = end if cut < 0 else cut + 1
        # from the line end before: a piece that starts with a space spares `_tokens` a copy for its first token
        piece = raw[pos - 1 if pos > 0 and raw[pos - 1] in _SPACE else pos : stop]
        pos = stop
        values = _piece_values(piece, channels)
        if values is None or row + values.shape[0] > frames:
            return None
        out[row : row + values.shape[0]] = values
        row += values.shape[0]
    return out if row == frames else None


def _tokens(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs of non-space bytes of ``b [bytes]`` (uint8): their ``(starts, stops)``, ``[tokens]`` each."""
    space = b <= 32
    edges = np.flatnonzero(space[1:] != space[:-1]) + 1
    if b.size and not space[0]:
        edges = np.r_[0, edges]
    if b.size and not space[-1]:
        edges = np.r_[edges, b.size]
    return edges[0::2], edges[1::2]


def _decimals(
    piece: bytes, b: np.ndarray, starts: np.ndarray, stops: np.ndarray, digits: bytes
) -> tuple[np.ndarray, np.ndarray] | None:
    """Each token's digits after its point and whether it has one, ``([tokens], [tokens])``; None where a token
    has two points (``digits``: the piece without its points)."""
    points = len(piece) - len(digits)
    decimals = np.zeros(starts.size, dtype=np.int64)
    if not points:
        return decimals, np.zeros(starts.size, dtype=bool)
    # most writers print one number of decimals k: then every point is k bytes before its token's end
    first = piece.find(b".")
    k = int(stops[np.searchsorted(stops, first, side="right")]) - 1 - first
    pointed = (stops - starts > k) & (b[np.maximum(stops - 1 - k, 0)] == _DOT)
    if np.count_nonzero(pointed) == points:  # every point, each inside its own token
        decimals[pointed] = k
        return decimals, pointed
    # else: the tokens that lost a point (one each at most) and the points pair up, both in order
    starts2, stops2 = _tokens(np.frombuffer(digits, dtype=np.uint8))
    if starts2.size != starts.size:
        return None  # a token that was only a point vanished
    lost = (stops - starts) - (stops2 - starts2)
    dotted = np.flatnonzero(lost)
    if lost.max() > 1 or dotted.size != points:
        return None
    decimals[dotted] = stops[dotted] - 1 - np.flatnonzero(b == _DOT)
    return decimals, lost > 0


def _piece_values(piece: bytes, channels: int) -> np.ndarray | None:
    """``[rows, channels]`` values of a piece of whole lines of plain decimals (None if it does not add up)."""
    b = np.frombuffer(piece, dtype=np.uint8)
    starts, stops = _tokens(b)
    if not starts.size:
        return np.empty((0, channels))
    if b"\r" in piece and piece.count(b"\r") != piece.count(b"\r\n"):
        return None  # lines ended by CR alone: numpy's float reader decides
    # every line that is not blank holds `channels` tokens
    ends = np.r_[np.flatnonzero(b == _NEWLINE), b.size]
    per_line = np.diff(np.searchsorted(starts, ends), prepend=0)
    per_line = per_line[per_line > 0]
    if np.any(per_line != channels):
        return None
    digits = piece.translate(None, b".")
    found = _decimals(piece, b, starts, stops, digits)
    if found is None:
        return None
    decimals, pointed = found
    # a digit in every token (not "-", ".", "-."), so each gives numpy's reader at least one number
    first = b[starts]
    signed = (first == _MINUS) | (first == _PLUS)
    if np.any(stops - starts - signed - pointed < 1) or decimals.max() >= _POW10.size:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy warns (rather than raising) where it stops short
        try:
            m = np.fromstring(digits, dtype=np.int64, sep=" ")  # text mode: whitespace between numbers
        except (ValueError, DeprecationWarning):
            return None
    if m.size != starts.size or np.abs(m).max() >= _EXACT:
        return None  # "1-2" gave two numbers; "1e5", "nan" stopped the reader (it warns)
    values = m / _POW10[decimals]
    negative_zero = (m == 0) & (first == _MINUS)
    if negative_zero.any():
        values[negative_zero] = -0.0
    return values.reshape(per_line.size, channels)
