"""The motion block's fast path: every number read as an integer ``m`` and a power of ten, in numpy passes.

A number ``[+-]digits[.digits][(e|E)[+-]digits]`` is ``m * 10^j``: ``m`` its digits as an integer, ``j`` its
exponent less its count of decimals. When ``|m| < 2^53`` and ``|j| <= 22``, ``m`` and ``10^|j|`` are exact in
float64 and IEEE multiplication or division rounds the exact result once, so the value is bit for bit what
``float(token)`` gives (Clinger's fast path), negative zero included. Every writer seen (CMU's ``%.4f`` with bare
integers, Blender's ``%.6f``, C's ``%g``, ``%.9e``) stays in that range; a number outside it (17 significant
digits, ``1e-30``) is read by ``float()`` alone (a block made mostly of them, ``%.17g``, goes to the float
reader, whose one C loop is then faster). A block with anything else (``nan``, ``1,5``, a lone sign, two
points in a number, a sign inside one, a line with another count, more than `MAX_WIDTH` characters in a number)
gives None, and the caller's float reader and its errors take over.

No text parser is involved (CPython's ``float()``, which ``np.loadtxt`` calls, differs threefold in speed between
builds, and so does every reader built on it): the block is cut into pieces of about `PIECE_BYTES` at line ends
(temporaries stay small; `fixed_point_stream` reads the pieces from the file, so that a load's peak memory is
the values plus one piece's temporaries, not the file's bytes) and each piece takes a fixed number of numpy passes:

1. tokens (`_tokens`): the edges of the runs of non-separators, one ``np.flatnonzero`` over a byte mask; an ``e``
   separates a mantissa from its exponent.
2. digits (`_integers`): each token's last 8, 16, 24 or 32 bytes (its sign may fall outside) as 64-bit words,
   gathered through an unaligned view (`_windows`); the bytes before the token and its non-digits cleared; the
   point's place found by one multiplication of a word, eight digits made an integer by three (SWAR, as simdjson
   and fast_float parse eight digits); the point's zero digit taken out of ``m`` by one division by ``10^k1``.
3. values (`_scaled`): ``m / 10^k``, signs applied by the divisor; with exponents ``m * 10^j`` or ``m / 10^-j``
   (`_times_exponents` where every number has one, ``%e``: mantissas and exponents read apart; else
   `_scaled_exponents`).
4. checks: only space, tab, LF and CR LF between numbers; every byte of a number a digit, its sign (first) or its
   point (one); a digit in each; every line ``channels`` numbers (`_rows_ok`).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from functools import cache
from typing import BinaryIO

import numpy as np

from .long_numbers import EXACT, MAX_POW, read_long

PIECE_BYTES = 1 << 17  # text per piece: its temporaries (about 13 bytes a byte) stay small, its calls few
MAX_WIDTH = 32  # the most characters of a number (its sign aside) read here
_POW10 = 10.0 ** np.arange(MAX_POW + 1)
_SIGNED_POW10 = np.r_[_POW10, -_POW10]
_DEN = np.r_[1.0, 10.0 ** np.arange(MAX_WIDTH)]  # by k1 (decimals + 1, 0 without a point): 10^(k1 - 1), 1 for 0
_SIGNED_DEN = np.r_[_DEN, -_DEN]  # the same, negated from index MAX_WIDTH + 1 on
# 10^k1, past int64 its largest value (m < 9.1e18: a point 19 or more digits from the end has zeros before it)
_INT_POW10 = np.r_[10 ** np.arange(19, dtype=np.int64), np.full(MAX_WIDTH - 18, 2**63 - 1)]
_NEWLINE, _TAB, _CR, _MINUS, _PLUS, _DOT, _ZERO, _E = (ord(c) for c in "\n\t\r-+.0e")
_U8 = np.uint64(8)
_TOP = np.uint64(56)


@cache
def _word_tables(width: int) -> tuple[np.ndarray, list[np.uint64]]:
    """For tokens read through ``width``-byte windows (``n = width // 8`` words): ``keep [n, MAX_WIDTH + 2]``,
    the mask of word ``i`` keeping a token's last ``length`` bytes (all of them past ``width``), and
    ``places [n]``, the multipliers whose product's top byte is ``k1`` (the bytes from a point to the window's end)
    for a word holding one point."""
    n = width // 8
    column = np.arange(width).reshape(n, 8)  # [word, byte]
    length = np.arange(MAX_WIDTH + 2)  # a length past width: a sign outside the window
    kept = column[:, None, :] >= width - length[None, :, None]  # [word, length, byte]
    keep = (kept * (np.uint64(0xFF) << (_U8 * np.arange(8, dtype=np.uint64)))).sum(axis=2, dtype=np.uint64)
    places = [np.uint64(sum((8 * (n - 1 - i) + 1 + t) << (8 * t) for t in range(8))) for i in range(n)]
    return keep, places


def fixed_point_values(raw: bytes, start: int, channels: int, frames: int) -> np.ndarray | None:
    """The ``[frames, channels]`` float64 values of ``raw[start:]``, or None unless the block is exactly
    ``frames`` lines (blank lines aside) of ``channels`` numbers each (then the caller reads it as floats and
    reports what is wrong). Bit for bit ``float(token)`` for every token."""
    if sys.byteorder != "little":
        return None  # the point's place is read from a bool mask viewed as little-endian words
    if start <= MAX_WIDTH or raw[start - 1] not in b" \t\r\n":
        raw, start = _PAD + raw[start:], len(_PAD)  # windows reach back MAX_WIDTH bytes
    return _collect(_spans(raw, start), channels, frames)


def fixed_point_stream(head: bytes, rest: BinaryIO, channels: int, frames: int) -> np.ndarray | None:
    """As `fixed_point_values` for a block that starts with ``head`` and goes on in the file ``rest`` (read from
    its position to its end in pieces of `PIECE_BYTES`): the file's text is never held whole, so a load's peak
    memory is the values and one piece's temporaries."""
    if sys.byteorder != "little":
        return None
    return _collect(_stream_spans(head, rest), channels, frames)


_PAD = b"\n" * (MAX_WIDTH + 1)


def _spans(raw: bytes, start: int) -> Iterator[tuple[bytes, np.ndarray, int, int]]:
    """``(text, text as uint8, pos, stop)`` of each piece of whole lines of ``raw[start:]`` (about `PIECE_BYTES`)."""
    whole = np.frombuffer(raw, dtype=np.uint8)
    pos, end = start, len(raw)
    while pos < end:
        cut = raw.find(b"\n", min(pos + PIECE_BYTES, end))
        stop = end if cut < 0 else cut + 1
        yield raw, whole, pos, stop
        pos = stop


def _stream_spans(head: bytes, rest: BinaryIO) -> Iterator[tuple[bytes, np.ndarray, int, int]]:
    """As `_spans` over ``head`` and then the rest of the file ``rest``: each piece's whole lines after `_PAD`."""
    carry = head
    while True:
        more = rest.read(PIECE_BYTES)
        text = carry + more if carry else more
        if not more:  # the end of the file: what is left is the last piece
            if text:
                piece = _PAD + text
                yield piece, np.frombuffer(piece, dtype=np.uint8), len(_PAD), len(piece)
            return
        cut = text.rfind(b"\n")
        piece, carry = _PAD + text[: cut + 1], text[cut + 1 :]  # no line end yet (cut -1): all of it carried
        if cut >= 0:
            yield piece, np.frombuffer(piece, dtype=np.uint8), len(_PAD), len(piece)


def _collect(spans: Iterable[tuple[bytes, np.ndarray, int, int]], channels: int, frames: int) -> np.ndarray | None:
    """The ``[frames, channels]`` values of the pieces, or None where a piece does not read or the rows do not add
    up to ``frames``."""
    out = np.empty((frames, channels))
    row = 0
    for raw, whole, pos, stop in spans:
        values = _piece_values(raw, whole, pos, stop, channels)
        if values is None or row + values.shape[0] > frames:
            return None
        out[row : row + values.shape[0]] = values
        row += values.shape[0]
    return out if row == frames else None


def _piece_values(raw: bytes, whole: np.ndarray, pos: int, stop: int, channels: int) -> np.ndarray | None:
    """``[rows, channels]`` values of the whole lines ``raw[pos:stop]`` (None if they do not add up).
    ``whole``: ``raw`` as uint8."""
    cr = 0
    if raw.find(b"\r", pos, stop) >= 0:
        cr = raw.count(b"\r", pos, stop)
        if cr != raw.count(b"\r\n", pos, stop):
            return None  # lines ended by CR alone: numpy's float reader decides
    tabs = raw.count(b"\t", pos, stop) if raw.find(b"\t", pos, stop) >= 0 else 0
    b = whole[pos - 1 : stop]  # from the separator before, so that every token starts at an edge
    newlines = np.count_nonzero(b == _NEWLINE)  # b[0] included, as in `_rows_ok`
    if np.count_nonzero(b < 32) - int(b[0] < 32) != newlines - int(b[0] == _NEWLINE) + cr + tabs:
        return None  # another control character
    sci = raw.find(b"e", pos, stop) >= 0 or raw.find(b"E", pos, stop) >= 0
    exp_mark = (b | 0x20) == _E if sci else None
    starts, stops = _tokens(b, exp_mark)
    if not starts.size:
        return np.empty((0, channels))
    if sci and _every_number_has_exponent(starts, stops, exp_mark):  # %e: mantissas and exponents apart
        mantissas = _integers(raw, pos - 1, b, starts[::2], stops[::2])
        exponents = _integers(raw, pos - 1, b, starts[1::2], stops[1::2])
        if mantissas is None or exponents is None:
            return None
        scaled = _times_exponents(mantissas, exponents)
        if scaled is None:
            return None
        (values, m, j, hard), starts, ends = scaled, starts[::2], stops[1::2]
    else:
        found = _integers(raw, pos - 1, b, starts, stops)
        if found is None:
            return None
        m, k1, minus, pointed, decimals, hard = found
        if sci:
            scaled = _scaled_exponents(b, starts, stops, exp_mark, m, k1, minus, pointed, hard)
            if scaled is None:
                return None
            values, starts, ends, m, j, hard = scaled
        else:
            values, ends, j = _scaled(m, k1, minus, pointed, decimals), stops, None
    past = hard is not None or int(m.max()) >= EXACT
    if past or (j is not None and not -MAX_POW <= int(j.min()) <= int(j.max()) <= MAX_POW):  # past the exact range
        if j is None:
            j = pointed.astype(np.int64)
            j -= k1
        if not read_long(raw, pos - 1, values, starts, ends, m, j, hard):
            return None
    if values.size % channels or not _rows_ok(b, starts, ends, channels, newlines):
        return None
    return values.reshape(-1, channels)


def _tokens(b: np.ndarray, exp_mark: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The runs of non-separators of ``b [bytes]`` (whose first byte is a separator): ``(starts, stops)``,
    ``[tokens]`` each. Separators: bytes <= 32 and, where ``exp_mark [bytes]`` is given, its bytes (``e``, ``E``).
    A token lies between two separators (one ``np.flatnonzero``, about six times as fast as finding the edges of
    the runs); the empty ones, between two adjacent separators (CR LF, blank lines, runs of spaces), are dropped."""
    separator = b <= 32
    if exp_mark is not None:
        separator |= exp_mark
    at = np.flatnonzero(separator)
    if not separator[-1]:  # the file's last number, with no newline after it
        at = np.append(at, b.size)
    starts = at[:-1] + 1
    stops = at[1:]
    if int((stops - starts).min()) == 0:
        kept = stops != starts
        starts, stops = starts[kept], stops[kept]
    return starts, stops


def _integers(
    raw: bytes, lo: int, b: np.ndarray, starts: np.ndarray, stops: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int | None, np.ndarray | None] | None:
    """Each token's ``m`` (its digits as an integer), ``k1`` (decimals + 1, 0 without a point), ``minus`` and
    ``pointed``, ``[tokens]`` each; the one ``k1`` of every pointed token if they share it (0 without points, else
    None); where ``m`` is not exact (``[tokens]`` bool, or None if nowhere: past 18 digits), to be read by
    float(). ``m`` may pass 2^53 (see `bvh.long_numbers`).
    None where a byte of a token is not a digit, its leading sign or its one point, or a token has no digit.
    ``b`` is ``raw[lo:]``; ``starts``, ``stops`` index it."""
    lengths = stops - starts
    first = b[starts]
    minus = first == _MINUS
    signed = minus | (first == _PLUS)
    longest = int(lengths.max())
    if longest % 8 == 1 and signed[lengths == longest].all():
        longest -= 1  # a sign may fall outside the window: CMU's "-123.4567" takes one word, not two
    if longest > MAX_WIDTH:
        return None
    width = max(-(-longest // 8) * 8, 8)  # a lone sign: longest 0
    n = width // 8
    keep, places = _word_tables(width)
    words = _windows(raw, stops + (lo - width), n)
    for i in range(n):
        words[i] &= keep[i].take(lengths)
    digits = words.view(np.uint8)
    digits -= np.uint8(_ZERO)
    dots = (digits == np.uint8(_DOT - _ZERO + 256)).view(np.uint64)
    is_digit = digits < 10
    digits *= is_digit
    k1 = dots[0] * places[0]
    k1 >>= _TOP
    for i in range(1, n):
        k1 += (dots[i] * places[i]) >> _TOP
    k1 = k1.view(np.int64)
    del dots
    pointed = k1 != 0
    npointed = np.count_nonzero(pointed)
    # every byte of a token is a digit, its sign or its point: a sign inside, a second point, a letter miss a digit
    if np.count_nonzero(is_digit) != int(lengths.sum()) - np.count_nonzero(signed) - npointed:
        return None
    some = is_digit.view(np.uint64)
    if not np.all(some[0] if n == 1 else np.bitwise_or.reduce(some, axis=0)):
        return None  # "-", ".", "-."
    del is_digit, some, signed, lengths
    a, long = _eight_digit_sum(words)
    decimals: int | None = 0
    m = a
    if npointed:
        kmax = int(k1.max())
        decimals = kmax if np.count_nonzero(k1 == kmax) == npointed else None
        if decimals is not None and kmax > 18:
            pass  # zeros before every point: m = a
        elif decimals is not None:  # one count of decimals (%.4f, %.6f)
            q = a // 10**kmax  # the digits before the point
            q *= 9 * 10 ** (kmax - 1)
            q *= pointed
            m = a - q  # before * 10^k1 + after  ->  before * 10^(k1 - 1) + after
        else:
            m, after = np.divmod(a, _INT_POW10.take(k1))
            m *= _INT_POW10.take(np.maximum(k1 - 1, 0))
            m += after
    return m, k1, minus, pointed, decimals, long


def _windows(raw: bytes, at: np.ndarray, n: int) -> np.ndarray:
    """``[n, tokens]`` uint64: the ``8 n`` bytes of ``raw`` from ``at`` (``[tokens]``) as little-endian words,
    gathered through an unaligned 8-byte view (numpy copies unaligned items safely on every platform)."""
    view = np.ndarray((len(raw) - 7,), dtype="<u8", buffer=raw, strides=(1,))
    words = np.empty((n, at.size), dtype=np.uint64)
    for i in range(n):
        words[i] = view[at + 8 * i if i else at]
    return words


def _eight_digit_sum(words: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """``words [n, tokens]``: bytes 0-9, a token's most significant in word 0's low byte (changed in place).
    Returns the integers they spell, ``[tokens]`` int64, and where that would overflow (``[tokens]`` bool, or
    None where it cannot: n < 3)."""
    x = words
    x *= np.uint64(2561)  # pairs: 10 * low byte + high byte
    x >>= _U8
    x &= np.uint64(0x00FF00FF00FF00FF)
    x *= np.uint64(6553601)  # quads: 100 * low pair + high pair
    x >>= np.uint64(16)
    x &= np.uint64(0x0000FFFF0000FFFF)
    x *= np.uint64(42949672960001)  # eights: 10000 * low quad + high quad
    x >>= np.uint64(32)
    x = x.view(np.int64)
    if x.shape[0] == 1:
        return x[0], None
    total = x[0] * 100_000_000
    total += x[1]
    long = None
    for i in range(2, x.shape[0]):
        big = total >= 90_000_000_000  # times 10^8 would pass 9e18
        long = big if long is None else long | big
        total *= 100_000_000
        total += x[i]
    return total, long


def _scaled(m: np.ndarray, k1: np.ndarray, minus: np.ndarray, pointed: np.ndarray, decimals: int | None) -> np.ndarray:
    """``[tokens]`` float64: ``+-m / 10^(k1 - 1)`` (``k1`` 0: ``+-m``), one correctly rounded division each;
    ``decimals``: the ``k1`` of every pointed token where they share one (see `_integers`)."""
    if decimals is not None:
        den = _DEN[decimals]
        which = minus.view(np.uint8) * np.uint8(2)
        which += pointed.view(np.uint8)
        return m / np.array([1.0, den, -1.0, -den]).take(which)
    return m / _SIGNED_DEN.take(k1 + minus * _DEN.size)


def _every_number_has_exponent(starts: np.ndarray, stops: np.ndarray, exp_mark: np.ndarray) -> bool:
    """Whether the tokens (``[tokens]`` each) alternate mantissa, ``e``, exponent: every even token followed by an
    ``e``, every odd one after one, and no other ``e`` (``exp_mark [bytes]``), so each ``e`` joins a pair."""
    return (
        starts.size % 2 == 0
        and np.count_nonzero(exp_mark) * 2 == starts.size
        and bool(exp_mark[stops[::2]].all())
        and bool(exp_mark[starts[1::2] - 1].all())
    )


def _times_exponents(
    mantissas: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int | None, np.ndarray | None],
    exponents: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int | None, np.ndarray | None],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | None:
    """``(values, m, j, hard)``, ``[numbers]`` each (``hard``: see `_integers`, or None), from `_integers` of the
    mantissas and of their exponents; None where an exponent has a point."""
    m, k1, minus, pointed, _, hard = mantissas
    x, _, x_minus, x_pointed, _, x_hard = exponents
    if x_pointed.any():
        return None  # "1e5.5"
    j = np.where(x_minus, -x, x)
    j += pointed
    j -= k1  # the value is m * 10^j
    if x_hard is not None:
        hard = x_hard if hard is None else hard | x_hard
    return _powers(m, j, minus), m, j, hard


def _powers(m: np.ndarray, j: np.ndarray, minus: np.ndarray) -> np.ndarray:
    """``+-m * 10^j``, ``[numbers]`` float64: one correctly rounded multiplication or division where ``|j| <= 22``
    and ``m < 2^53`` (elsewhere an approximation, for `bvh.long_numbers.read_long` to replace)."""
    j = np.clip(j, -MAX_POW, MAX_POW)
    up = _POW10.take(np.maximum(j, 0))  # one of up and down is 1: a single rounding
    down = _SIGNED_POW10.take(np.maximum(-j, 0) + minus * _POW10.size)
    up *= m
    up /= down
    return up


def _scaled_exponents(
    b: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    exp_mark: np.ndarray,
    m: np.ndarray,
    k1: np.ndarray,
    minus: np.ndarray,
    pointed: np.ndarray,
    hard: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | None:
    """Tokens split at ``e`` made numbers again: ``(values, starts, ends, m, j, hard)``, ``[numbers]`` each, a
    number ending where its exponent ends (``hard``: see `_integers`, or None). None where an ``e`` does not join a
    mantissa to an exponent of digits right after it."""
    is_exp = exp_mark[starts - 1]
    has_exp = exp_mark[np.minimum(stops, b.size - 1)]
    joins = np.count_nonzero(has_exp)
    if joins != np.count_nonzero(exp_mark) or joins != np.count_nonzero(is_exp) or has_exp[-1] or is_exp[0]:
        return None
    numbers: slice | np.ndarray
    if 2 * joins == starts.size and is_exp[1::2].all() and has_exp[::2].all():  # every number has one (%e)
        numbers = joined = slice(0, None, 2)
        exps: slice | np.ndarray = slice(1, None, 2)
    else:
        if np.any(is_exp[1:] != has_exp[:-1]) or np.any(is_exp & has_exp):
            return None
        numbers = ~is_exp
        joined = np.flatnonzero(has_exp)
        exps = joined + 1
    if np.any(starts[exps] != stops[joined] + 1) or np.any(pointed[exps]):
        return None  # "1 e5", "1e5.5"
    exponent = np.where(minus[exps], -m[exps], m[exps])
    j = pointed.astype(np.int64)
    j -= k1  # minus the decimals
    j[joined] += exponent  # the value is m * 10^j
    if hard is not None:
        hard = hard.copy()
        hard[joined] |= hard[exps]  # an exponent past 18 digits
        hard = hard[numbers]
    j, m, minus = j[numbers], m[numbers], minus[numbers]
    ends = stops.copy()
    ends[joined] = stops[exps]
    return _powers(m, j, minus), starts[numbers], ends[numbers], m, j, hard


def _rows_ok(b: np.ndarray, starts: np.ndarray, stops: np.ndarray, channels: int, newlines: int) -> bool:
    """Whether the numbers from ``starts`` to ``stops`` (``[numbers]``, a multiple of ``channels``) make lines of
    ``channels``: every newline of ``b`` lies between one row's last number and the next row's first, and each such
    gap but the last holds one."""
    last = stops[channels - 1 :: channels]
    gap = np.subtract(starts[channels::channels], last[:-1])  # but the last row's, which runs to the piece's end
    widest = int(gap.max()) if gap.size else 0
    leading = np.count_nonzero(b[: starts[0]] == _NEWLINE)
    trailing = np.count_nonzero(b[last[-1] :] == _NEWLINE)
    if widest <= 1:  # one byte between rows (LF): the newline
        return bool(np.all(b[last[:-1]] == _NEWLINE)) and leading + gap.size + trailing == newlines
    if widest > 16:  # many blank lines or spaces between rows: count the numbers on each line instead
        ends = np.flatnonzero(b == _NEWLINE)
        per_line = np.diff(np.searchsorted(starts, ends), prepend=0, append=starts.size)
        return bool(np.all(per_line[per_line > 0] == channels))
    offsets = np.arange(widest)
    at = np.minimum(last[:-1, None] + offsets, b.size - 1)
    per_gap = np.count_nonzero((b[at] == _NEWLINE) & (offsets < gap[:, None]), axis=1)
    return bool(np.all(per_gap > 0)) and int(per_gap.sum()) + leading + trailing == newlines
