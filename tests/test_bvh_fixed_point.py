"""The motion block's integer fast path (`bvh.fixed_point`) gives the same float64 bits as ``float(token)``.

Known answers: Python's own correctly rounded ``float()`` of every token, and numpy's float reader on the shared
files. Blocks it must not read (an exponent, nan, two points in a number, a lone point or sign, more digits than
float64 holds exactly, a short line, too many or too few lines) return None, so the float reader and its errors
take over; `bvh.load` then still gives every value right.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest
from conftest import shared_bvh_files
from hypothesis import given, settings
from hypothesis import strategies as st

import bvh
from bvh import fixed_point
from bvh.fixed_point import fixed_point_values
from bvh.parser import _split_header

HEADER = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n\tEnd Site\n\t{\n"
HEADER += "\t\tOFFSET 0 1 0\n\t}\n}\nMOTION\n"


def _decimal(rng: np.random.Generator) -> str:
    """A plain decimal as writers print them: no sign, ``-`` or ``+``; 1-15 digits; the point anywhere or absent."""
    digits = "".join(rng.choice(list("0123456789"), size=int(rng.integers(1, 16))))
    sign = str(rng.choice(["", "-", "+"], p=[0.5, 0.4, 0.1]))
    if rng.random() < 0.2:
        return sign + digits  # an integer
    cut = int(rng.integers(0, len(digits) + 1))  # 0: ".123", len: "123."
    return f"{sign}{digits[:cut]}.{digits[cut:]}"


def _block(rows: list[list[str]], newline: str = "\n", sep: str = " ") -> bytes:
    return "".join(sep.join(r) + newline for r in rows).encode()


def _expected(rows: list[list[str]]) -> np.ndarray:
    return np.array([[float(t) for t in r] for r in rows])


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all(a.view(np.int64) == b.view(np.int64)))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(("newline", "sep"), [("\n", " "), ("\r\n", "\t"), ("\n", "  ")])
def test_same_bits_as_float(seed: int, newline: str, sep: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fixed_point, "PIECE_BYTES", 97)  # many pieces: every cut at a line end is exercised
    rng = np.random.default_rng(seed)
    rows = [[_decimal(rng) for _ in range(7)] for _ in range(60)]
    rows[3] = ["-0", "-0.000", "+0.5", "007.250", ".5", "5.", "-.125"]  # signs, zeros, points at either end
    text = _block(rows, newline, sep)
    got = fixed_point_values(b"ignored" + text, len(b"ignored"), 7, 60)
    assert got is not None
    want = _expected(rows)
    assert _same_bits(got, want), np.argwhere(got.view(np.int64) != want.view(np.int64))[:5]
    assert np.signbit(got[3]).tolist() == [True, True, False, False, False, False, True]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**53 - 1), st.integers(0, 22), st.booleans())
def test_correctly_rounded(m: int, k: int, negative: bool) -> None:
    """``m / 10^k`` is Python's correctly rounded decimal for every exact ``m`` and ``k <= 22``."""
    digits = str(m).rjust(k + 1, "0")
    token = ("-" if negative else "") + digits[: len(digits) - k] + "." + digits[len(digits) - k :]
    got = fixed_point_values(token.encode() + b"\n", 0, 1, 1)
    assert got is not None
    assert _same_bits(got, np.array([[float(token)]]))


@pytest.mark.parametrize(
    "text",
    [
        "1.5 2.5\n1e-5 3\n",  # an exponent
        "1.5 nan\n1 2\n",
        "1.2.3 4\n5 6\n",  # two points in one number
        "12 3.4.5\n6.5 7.5\n",  # ... and as many points as numbers
        "1 2 .\n3 4\n",  # a lone point would vanish and leave the right count
        "1 -\n3 4\n",
        "1-2 3\n4 5\n",
        "1-2 .\n4 5\n",  # numpy's text reader would take "1-2" as two numbers, and the point vanishes
        "-. 3\n4 5\n",
        "1 +\n4 5\n",
        "1\r2\r",  # lines ended by CR alone
        "12345678901234567 1\n2 3\n",  # more digits than float64 holds exactly
        "1.00000000000000000000001 1\n2 3\n",  # 23 decimals
        "1 2\n3\n",  # a short line
        "1 2\n3 4\n5 6\n",  # an extra line
        "1 2\n",  # a missing line
        "1,5 2\n3 4\n",
    ],
)
def test_not_plain_gives_none(text: str) -> None:
    assert fixed_point_values(text.encode(), 0, 2, 2) is None


def test_mixed_decimals_next_to_the_common_count() -> None:
    """A point inside a token counts as that token's: "66" ends 5 bytes after the point of "3.5"."""
    rows = [["1.2345", "3.5", "66"], ["-2.0000", "7", "0.25"]]
    got = fixed_point_values(_block(rows), 0, 3, 2)
    assert got is not None and _same_bits(got, _expected(rows))


def test_blank_lines_and_no_final_newline() -> None:
    got = fixed_point_values(b"\n1 2.5\n\n  \n-3 4\n\n-5.25 6", 0, 2, 3)
    assert got is not None and _same_bits(got, np.array([[1, 2.5], [-3, 4], [-5.25, 6]]))


def test_load_falls_back_to_floats() -> None:
    """A file the fast path refuses (an exponent in its last line) still loads, every value right."""
    rows = [["1.5", "-2", "3.25"]] * 5 + [["1e-3", "2E2", "-0.5"]]
    text = HEADER + "Frames: 6\nFrame Time: 0.04\n" + _block(rows).decode()
    assert fixed_point_values(text.encode(), text.index("1.5"), 3, 6) is None
    assert _same_bits(bvh.loads(text).values, _expected(rows))


def test_cmu_takes_the_fast_path() -> None:
    """CMU's ``%.4f`` with bare integers (the benchmark's file) is plain decimals: no detour through floats."""
    path = next((p for p in shared_bvh_files() if p.name == "01_01.bvh"), None)
    if path is None:
        pytest.skip("../shared/data/bvh/cmu_cgspeed/01_01.bvh is not here")
    raw = path.read_bytes()
    _, frames, data_at, _, _ = _split_header(raw)
    assert fixed_point_values(raw, data_at, 96, frames) is not None


@pytest.mark.parametrize("path", shared_bvh_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shared_files_match_float_reader(path) -> None:
    """On every real file the fast path reads, it gives numpy's float reader's bits."""
    raw = path.read_bytes()
    _, frames, data_at, _, _ = _split_header(raw)
    if frames == 0:
        pytest.skip("no frames")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)  # Boxing_Toes has a data line more than it declares
        channels = bvh.load(path).skeleton.num_channels
    got = fixed_point_values(raw, data_at, channels, frames)
    if got is None:
        pytest.skip("not plain decimals (read as floats)")
    stream = io.BytesIO(raw)
    stream.seek(data_at)
    want = np.loadtxt(stream, comments=None, ndmin=2, max_rows=frames)
    assert _same_bits(got, want)


def test_written_files_take_the_fast_path() -> None:
    """What `bvh.dumps` writes (``%.6f``) is plain decimals, tiny and large values included, within 5e-7."""
    rng = np.random.default_rng(7)
    values = rng.uniform(-180, 180, (40, 3)) * np.array([1e-9, 1.0, 1e4])  # tiny, degrees, millimetres
    values[:, 1] = 90.0  # a constant channel (written once per block, without trailing zeros)
    motion = bvh.Motion(bvh.loads(HEADER + "Frames: 0\nFrame Time: 0.04\n").skeleton, 0.04, values)
    raw = bvh.dumps(motion).encode()
    _, frames, data_at, _, _ = _split_header(raw)
    got = fixed_point_values(raw, data_at, 3, frames)
    assert got is not None
    assert np.abs(got - values).max() <= 5e-7
    assert _same_bits(bvh.loads(raw.decode()).values, got)
