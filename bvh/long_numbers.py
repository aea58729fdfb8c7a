"""Numbers past the exact range of `bvh.fixed_point`: 17 or 18 significant digits, or ``|j| > 22``.

``m * 10^j`` with ``m >= 2^53`` is not exact as ``fl(m) / 10^-j``: two roundings, and 14% of the 17-digit values
``%.17g`` writes (measured on 200,000 of them) come out an ulp off. `read_long` certifies the nearest double by
exact integer arithmetic (128-bit products in pairs of uint64 words: no text parser, no Python loop) and leaves to
``float()`` only what it cannot certify (exact ties, powers of two, ``j > 0``, ``|j| > 22``, more than 18
digits), so the values are bit for bit ``float(token)``'s.
"""

from __future__ import annotations

import numpy as np

EXACT = 2**53  # integers below this are exact in float64
MAX_POW = 22  # 10^22 is the largest power of ten exact in float64
_POW5 = 5 ** np.arange(MAX_POW + 1, dtype=np.uint64)  # exact: 5^22 < 2^52


def read_long(
    raw: bytes,
    lo: int,
    values: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    m: np.ndarray,
    j: np.ndarray,
    hard: np.ndarray | None,
) -> bool:
    """Makes ``values`` right where ``m * 10^j`` (``[numbers]`` each) is past the exact range: certified by exact
    integer arithmetic where ``m`` is exact and ``-22 <= j <= 0`` (`_certified`), else ``float()`` of the text
    (``raw[lo:]`` from ``starts`` to ``ends``). False where that is infinite, or where most numbers need
    ``float()`` (then the float reader, one C loop, is faster)."""
    outside = (j > MAX_POW) | (j < -MAX_POW)
    if hard is not None:
        outside |= hard
    big = m >= EXACT
    big &= ~outside
    candidates = np.flatnonzero(big & (j <= 0))
    failed = _certified(values, m, j, candidates) if candidates.size else candidates
    which = np.union1d(np.flatnonzero(outside | (big & (j > 0))), failed)
    if which.size > values.size // 16 + 8:
        return False
    try:
        for i, start, end in zip(which.tolist(), starts[which].tolist(), ends[which].tolist(), strict=True):
            values[i] = float(raw[lo + start : lo + end])
    except ValueError:
        return False
    return bool(np.isfinite(values[which]).all())  # "1e999": the float reader reports it


def _certified(values: np.ndarray, m: np.ndarray, j: np.ndarray, which: np.ndarray) -> np.ndarray:
    """Corrects ``values [numbers]`` at ``which`` (indices) to the double nearest ``m / 10^-j`` (``2^53 <= m <
    2^63``, ``-22 <= j <= 0``), where exact 128-bit integer comparisons certify it; returns the indices left
    uncertain (a tie, a power of two, more than one step off), for ``float()``.

    ``values`` holds ``+-fl(fl(m) / 10^k)``, within an ulp or so. A candidate ``q = M 2^E`` (``M`` 53 bits) is
    the nearest double iff ``x = m / (5^k 2^k)`` lies strictly between its midpoints ``(2M +- 1) 2^(E-1)``, that is
    iff ``(2M - 1) 5^k 2^t < m < (2M + 1) 5^k 2^t`` with ``t = E - 1 + k``, compared as integers of up to 106 bits
    (both sides scaled by ``2^max(-t, 0)``)."""
    sign = np.copysign(1.0, values[which])
    q = np.abs(values[which])
    mi = m[which].view(np.uint64)
    five = _POW5.take(-j[which])
    k = -j[which]
    unsure = np.zeros(which.size, dtype=bool)
    for _ in range(2):
        f, e = np.frexp(q)
        mq = (f * 2.0**53).astype(np.uint64)
        t = e.astype(np.int64) - 54 + k
        right = np.maximum(-t, 0).view(np.uint64)
        left = np.maximum(t, 0).view(np.uint64)
        rh, rl = _shifted(np.zeros_like(mi), mi, right)
        uh, ul = _shifted(*_product(2 * mq + np.uint64(1), five), left)
        dh, dl = _shifted(*_product(2 * mq - np.uint64(1), five), left)
        above = (rh > uh) | ((rh == uh) & (rl >= ul))  # at or past the midpoint above
        below = (rh < dh) | ((rh == dh) & (rl <= dl))
        tie = ((rh == uh) & (rl == ul)) | ((rh == dh) & (rl == dl))
        # below a power of two the spacing halves; a tie would also end unsure after two steps, not at once
        unsure |= tie | (mq == np.uint64(1 << 52))
        q = np.where(above, np.nextafter(q, np.inf), np.where(below, np.nextafter(q, 0.0), q))
        if not (above | below).any():
            break
    else:
        unsure |= above | below
    values[which] = sign * q
    return which[unsure]


def _product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``a * b`` (uint64, ``a < 2^56``, ``b < 2^52``) as 128 bits: ``(high, low)`` uint64 words."""
    low32 = np.uint64(0xFFFFFFFF)
    a0, a1, b0, b1 = a & low32, a >> np.uint64(32), b & low32, b >> np.uint64(32)
    p00 = a0 * b0
    middle = a0 * b1 + a1 * b0  # < 2^57
    low = p00 + (middle << np.uint64(32))
    high = a1 * b1 + (middle >> np.uint64(32)) + (low < p00)
    return high, low


def _shifted(high: np.ndarray, low: np.ndarray, by: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 128 bits ``(high, low)`` shifted left by ``by`` (uint64, 0-127; numpy's shifts by 64 or more give 0)."""
    back = np.uint64(64) - by  # wraps past 64: a shift that gives 0
    over = by - np.uint64(64)
    return (high << by) | (low >> back) | (low << over), low << by
