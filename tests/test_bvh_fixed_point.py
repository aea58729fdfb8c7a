"""The motion block's fast path (`bvh.fixed_point`) gives the same float64 bits as ``float(token)``.

Known answers: Python's own correctly rounded ``float()`` of every token, and numpy's float reader on the shared
files. Every format writers use (``%.4f``, ``%.6f``, ``%g``, ``%.9e``, ``%.17g``, tabs, CRLF, blank lines, any
magnitude) is read, bit for bit; blocks it must not read (nan, a lone sign or point, two points or a sign inside a
number, an ``e`` that joins nothing, control characters, a short line, too many or too few lines) return None, so
the float reader and its errors take over, and `bvh.load` then still gives every value right or the same error.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest
from conftest import shared_bvh_files
from hypothesis import example, given, settings
from hypothesis import strategies as st

import bvh
from bvh import fixed_point, long_numbers
from bvh.fixed_point import fixed_point_values
from bvh.parser import _split_header

HEADER = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n\tEnd Site\n\t{\n"
HEADER += "\t\tOFFSET 0 1 0\n\t}\n}\nMOTION\n"


def _decimal(rng: np.random.Generator) -> str:
    """A number as writers print them: no sign, ``-`` or ``+``; 1-17 digits; the point anywhere or absent;
    sometimes an exponent (``e``/``E``, signed or not, -30 to 30)."""
    digits = "".join(rng.choice(list("0123456789"), size=int(rng.integers(1, 18))))
    sign = str(rng.choice(["", "-", "+"], p=[0.5, 0.4, 0.1]))
    if rng.random() < 0.2:
        text = sign + digits  # an integer
    else:
        cut = int(rng.integers(0, len(digits) + 1))  # 0: ".123", len: "123."
        text = f"{sign}{digits[:cut]}.{digits[cut:]}"
    if rng.random() < 0.25:
        text += str(rng.choice(["e", "E"])) + str(rng.choice(["", "+", "-"])) + str(int(rng.integers(0, 31)))
    return text


def _block(rows: list[list[str]], newline: str = "\n", sep: str = " ") -> bytes:
    return "".join(sep.join(r) + newline for r in rows).encode()


def _expected(rows: list[list[str]]) -> np.ndarray:
    return np.array([[float(t) for t in r] for r in rows])


def _same_bits(a: np.ndarray | None, b: np.ndarray) -> bool:
    return a is not None and a.shape == b.shape and bool(np.all(a.view(np.int64) == b.view(np.int64)))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(("newline", "sep"), [("\n", " "), ("\r\n", "\t"), ("\n", "  "), ("\n", " \t ")])
def test_same_bits_as_float(seed: int, newline: str, sep: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # many pieces, most shorter than one line: every cut at a line end and the scratch's regrowth are exercised
    monkeypatch.setattr(fixed_point, "PIECE_BYTES", 97)
    rng = np.random.default_rng(seed)
    rows = [[_decimal(rng) for _ in range(7)] for _ in range(60)]
    rows[3] = ["-0", "-0.000", "+0.5", "007.250", ".5", "5.", "-.125"]  # signs, zeros, points at either end
    rows[4] = ["-0e0", "1e22", "1e23", "1E-22", "1e-30", "-12345678901234567", "0.1234567890123456789"]
    text = _block(rows, newline, sep)
    got = fixed_point_values(b"ignored" + text, len(b"ignored"), 7, 60)
    want = _expected(rows)
    assert _same_bits(got, want), np.argwhere(got.view(np.int64) != want.view(np.int64))[:5]
    assert np.signbit(got[3]).tolist() == [True, True, False, False, False, False, True]
    assert np.signbit(got[4, 0])


@pytest.mark.parametrize("pieces", [1 << 17, 4096])
@pytest.mark.parametrize("fmt", ["%.4f", "%.6f", "%.9e", "%.6E", "%g", "%.17g", "%.3f"])
@pytest.mark.parametrize("scale", [1.0, 1e3, 1e-3, 1e6])
def test_writers_formats(fmt: str, scale: float, pieces: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Formats writers use, at magnitudes from millimetres to kilometres, give ``float()``'s bits; ``%.17g``
    (most numbers past the exact range) may go to the float reader, with the same bits."""
    monkeypatch.setattr(fixed_point, "PIECE_BYTES", pieces)
    rng = np.random.default_rng(3)
    values = rng.normal(0.0, 60.0, (1200, 3)) * scale
    values[::7, 2] = 0.0
    values[::11, 1] = -0.0
    rows = [[fmt % v for v in row] for row in values]
    got = fixed_point_values(b"\n" + _block(rows), 1, 3, 1200)
    if fmt != "%.17g" or got is not None:
        assert _same_bits(got, _expected(rows))
    text = HEADER + "Frames: 1200\nFrame Time: 0.04\n" + _block(rows).decode()
    assert _same_bits(bvh.loads(text).values, _expected(rows))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**53 - 1), st.integers(0, 22), st.booleans())
def test_correctly_rounded(m: int, k: int, negative: bool) -> None:
    """``m / 10^k`` is Python's correctly rounded decimal for every exact ``m`` and ``k <= 22``."""
    digits = str(m).rjust(k + 1, "0")
    token = ("-" if negative else "") + digits[: len(digits) - k] + "." + digits[len(digits) - k :]
    got = fixed_point_values(token.encode() + b"\n", 0, 1, 1)
    assert _same_bits(got, np.array([[float(token)]]))


@settings(max_examples=500, deadline=None)
@given(st.integers(2**53, 10**18 - 1), st.integers(0, 22), st.booleans())
@example(2**53 + 1, 0, False)  # halfway between two doubles: a tie, to even
@example(2**54 + 2, 0, True)
@example(9007199254740993, 16, False)
@example(4503599627370497 * 2**5, 5, False)
def test_long_mantissas_correctly_rounded(m: int, k: int, negative: bool) -> None:
    """17 and 18 significant digits (past 2^53, where ``m / 10^k`` alone can round twice): the value certified by
    integer arithmetic, or else ``float()``'s, is ``float()``'s."""
    digits = str(m).rjust(k + 1, "0")
    token = ("-" if negative else "") + digits[: len(digits) - k] + "." + digits[len(digits) - k :]
    got = fixed_point_values(token.encode() + b"\n", 0, 1, 1)
    assert _same_bits(got, np.array([[float(token)]]))


@pytest.mark.parametrize(
    "token",
    ["9007199254740991.3", "9007199254740991.7", "-9007199254740991.3", "18014398509481983.4", "0.1250000000000000069"],
)
def test_just_below_a_power_of_two(token: str) -> None:
    """Below 2^53 the doubles are twice as dense as above it: ``x = 2^53 - 0.7`` rounds down to ``2^53 - 1``,
    though ``2^53`` is within half of its own spacing (the certified path must not take it)."""
    assert _same_bits(fixed_point_values(token.encode() + b"\n", 0, 1, 1), np.array([[float(token)]]))


def test_seventeen_digits_certified_not_parsed(monkeypatch: pytest.MonkeyPatch) -> None:
    """``%.17g`` of random values (Python's repr writes as many digits): read by the certified path, ``float()``
    for at most a few in a thousand."""
    rng = np.random.default_rng(11)
    values = rng.normal(0.0, 60.0, (2000, 4))
    rows = [[f"{v:.17g}" for v in row] for row in values]
    calls: list[bytes] = []
    monkeypatch.setattr(long_numbers, "float", lambda text: calls.append(text) or float(text), raising=False)
    got = fixed_point_values(_block(rows), 0, 4, 2000)
    assert _same_bits(got, _expected(rows))
    assert len(calls) <= values.size // 200


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 10**17), st.integers(0, 17), st.integers(-40, 40), st.sampled_from(["e", "E"]))
def test_exponents_correctly_rounded(m: int, k: int, exponent: int, e: str) -> None:
    """``m * 10^j`` with an exponent: bit for bit ``float()``, in the exact range and out of it (17 digits,
    ``|j| > 22``, read by ``float()``)."""
    digits = str(m).rjust(k + 1, "0")
    token = f"{digits[: len(digits) - k]}.{digits[len(digits) - k :]}{e}{exponent:+d}"
    got = fixed_point_values(b"-" + token.encode() + b" " + token.encode() + b"\n", 0, 2, 1)
    assert _same_bits(got, np.array([[float("-" + token), float(token)]]))


def _float_reader(text: str, channels: int, frames: int) -> np.ndarray | None:
    """What a correct reader gives: every line's tokens through ``float()``, or None where that fails."""
    rows = [line.split() for line in text.split("\n") if line.split()]
    if len(rows) != frames or any(len(r) != channels for r in rows):
        return None
    try:
        values = np.array([[float(t) for t in r] for r in rows]).reshape(frames, channels)
    except ValueError:
        return None
    return values if np.isfinite(values).all() else None


@settings(max_examples=500, deadline=None)
@given(st.text(alphabet="0123456789.+-eE \t\n", max_size=80), st.integers(1, 3))
@example("1-2 3\n", 2)
@example("1e5e5 1\n", 2)
@example("1e 5\n", 2)
@example(".e5 1\n", 2)
@example("1.5e5.5 1\n", 2)
@example("1.2.3 4\n", 2)
@example("-\n", 1)
def test_any_text_reads_as_float_or_none(text: str, channels: int) -> None:
    """On any text of digits, signs, points, exponents and whitespace: the fast path gives ``float()``'s bits
    for what ``float()`` reads, and None for the rest."""
    frames = max(1, len([ln for ln in text.split("\n") if ln.split()]))
    want = _float_reader(text, channels, frames)
    got = fixed_point_values(text.encode(), 0, channels, frames)
    if want is None:
        assert got is None
    elif max(len(t.lstrip("+-")) for t in text.split()) <= fixed_point.MAX_WIDTH:
        assert _same_bits(got, want)
    else:
        assert got is None or _same_bits(got, want)


@pytest.mark.parametrize(
    "text",
    [
        "1.5 nan\n1 2\n",
        "1.5 inf\n1 2\n",
        "1e999 1\n2 3\n",  # finite digits, infinite value: the float reader reports it
        "1.2.3 4\n5 6\n",  # two points in one number
        "12 3.4.5\n6.5 7.5\n",  # ... and as many points as numbers
        "1 2 .\n3 4\n",  # a lone point
        "1 -\n3 4\n",
        "1-2 3\n4 5\n",  # a sign inside a number
        "--1 3\n4 5\n",
        "+-1 3\n4 5\n",
        "-. 3\n4 5\n",
        "1 +\n4 5\n",
        "1e 2\n3 4\n",  # an exponent without digits
        "1e+ 2\n3 4\n",
        "e5 2\n3 4\n",  # an exponent without a mantissa
        "1 e5\n3 4\n",
        "1ee5 2\n3 4\n",
        "1e5e5 2\n3 4\n",
        "1.5e5.5 2\n3 4\n",  # a point in an exponent
        ".e5 2\n3 4\n",
        "1\r2\r",  # lines ended by CR alone
        "1\x0c2\n3 4\n",  # a form feed
        "1\x00 2\n3 4\n",
        "1,5 2\n3 4\n",
        "1_0 2\n3 4\n",  # float() reads this, BVH readers do not
        "1 2\xc2\xa0\n3 4\n",  # a no-break space
        "0x10 2\n3 4\n",
        "1." + "0" * 40 + " 2\n3 4\n",  # longer than MAX_WIDTH
        "1 2\n3\n",  # a short line
        "1 2 3\n4\n",  # a long line, and a short one making up the count
        "1 2\n3 4\n5 6\n",  # an extra line
        "1 2\n",  # a missing line
    ],
)
def test_not_readable_gives_none(text: str) -> None:
    assert fixed_point_values(text.encode(), 0, 2, 2) is None


def test_mixed_decimals_next_to_the_common_count() -> None:
    """A point inside a token counts as that token's: "66" ends 5 bytes after the point of "3.5"."""
    rows = [["1.2345", "3.5", "66"], ["-2.0000", "7", "0.25"]]
    assert _same_bits(fixed_point_values(_block(rows), 0, 3, 2), _expected(rows))


def test_blank_lines_and_no_final_newline() -> None:
    got = fixed_point_values(b"\n1 2.5\n\n  \n-3 4\n\n-5.25 6", 0, 2, 3)
    assert _same_bits(got, np.array([[1, 2.5], [-3, 4], [-5.25, 6]]))


def test_many_blank_lines_between_rows() -> None:
    """Gaps of more than 16 bytes between rows take the line-by-line count."""
    text = b"1 2" + b"\n" * 20 + b"3 4\n" + b"  \t \n" * 9 + b" 5 6 \n"
    assert _same_bits(fixed_point_values(text, 0, 2, 3), np.array([[1.0, 2], [3, 4], [5, 6]]))
    assert fixed_point_values(b"1 2" + b"\n" * 20 + b"3 4 5\n" + b"\n" * 20 + b"6\n", 0, 2, 3) is None
    # gaps of 2 to 16 bytes, the last row short and at the very end
    got = fixed_point_values(b"1 2\n\n\n\n\n\n\n\n\n\n\n\n3 4\r\n \t\n5 6", 0, 2, 3)
    assert _same_bits(got, np.array([[1.0, 2], [3, 4], [5, 6]]))


def test_load_falls_back_to_floats() -> None:
    """A file the fast path refuses (a number longer than MAX_WIDTH in its last line) still loads, every value
    right."""
    rows = [["1.5", "-2", "3.25"]] * 5 + [["1e-3", "0." + "0" * 33 + "1", "-0.5"]]
    text = HEADER + "Frames: 6\nFrame Time: 0.04\n" + _block(rows).decode()
    assert fixed_point_values(text.encode(), text.index("1.5"), 3, 6) is None
    assert _same_bits(bvh.loads(text).values, _expected(rows))


@pytest.mark.parametrize(
    ("last_line", "message"),
    [("1 2 x", "bad number 'x' in frame 5"), ("1 2 1e999", "is not a finite number"), ("1 2", "frame 5 has 2 values")],
)
def test_refused_blocks_keep_their_errors(last_line: str, message: str) -> None:
    """Where the fast path gives None, the float reader's error, with its line and column, is the same as
    before."""
    text = HEADER + "Frames: 6\nFrame Time: 0.04\n" + "1.5 -2 3.25\n" * 5 + last_line + "\n"
    with pytest.raises(bvh.BVHError, match=message) as err:
        bvh.loads(text)
    assert err.value.line == text.count("\n")


def test_declared_frames_warn_and_error_as_before() -> None:
    body = HEADER + "Frames: 2\nFrame Time: 0.04\n1 2 3\n4 5 6\n"
    with pytest.warns(bvh.BVHWarning, match="1 data lines after the 2 declared frames"):
        assert bvh.loads(body + "7 8 9\n").num_frames == 2
    with pytest.raises(bvh.BVHError, match="declares 3 frames but has 2"):
        bvh.loads(body.replace("Frames: 2", "Frames: 3"))


def test_cmu_takes_the_fast_path() -> None:
    """CMU's ``%.4f`` with bare integers (the benchmark's file) is read here: no detour through floats."""
    path = next((p for p in shared_bvh_files() if p.name == "01_01.bvh"), None)
    if path is None:
        pytest.skip("../shared/data/bvh/cmu_cgspeed/01_01.bvh is not here")
    raw = path.read_bytes()
    _, frames, data_at, _, _ = _split_header(raw)
    assert fixed_point_values(raw, data_at, 96, frames) is not None


@pytest.mark.parametrize("path", shared_bvh_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shared_files_match_float_reader(path) -> None:
    """Every real file is read here (the one with a data line more than it declares aside) with numpy's float
    reader's bits, which are ``float()``'s."""
    raw = path.read_bytes()
    _, frames, data_at, _, _ = _split_header(raw)
    if frames == 0:
        pytest.skip("no frames")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", bvh.BVHWarning)  # Boxing_Toes has a data line more than it declares
        channels = bvh.load(path).skeleton.num_channels
    stream = io.BytesIO(raw)
    stream.seek(data_at)
    lines = np.loadtxt(stream, comments=None, ndmin=2).shape[0]
    got = fixed_point_values(raw, data_at, channels, frames)
    if lines != frames:
        assert got is None  # the float reader then counts the extra lines and warns
        return
    stream.seek(data_at)
    assert _same_bits(got, np.loadtxt(stream, comments=None, ndmin=2, max_rows=frames))


def test_written_files_take_the_fast_path() -> None:
    """What `bvh.dumps` writes (``%.6f``) is read here, tiny and large values included, within 5e-7."""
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


@pytest.mark.parametrize(("piece", "header"), [(97, 50), (4096, 1 << 16)])
def test_a_file_streamed_in_pieces_reads_as_its_text(tmp_path, monkeypatch, piece: int, header: int) -> None:
    """`bvh.load` reads the header, then the motion block from the file in pieces (`fixed_point_stream`): the same
    bits as `bvh.loads` of the whole text, with pieces shorter than a line, a header longer than one read, CRLF and
    a last line without its line end; a block the fast path does not read (extra lines, a ``nan``) is read again
    whole, with the same warning or error as from the text."""
    monkeypatch.setattr(fixed_point, "PIECE_BYTES", piece)
    monkeypatch.setattr(bvh.parser, "HEADER_BYTES", header)
    rng = np.random.default_rng(5)
    rows = [[_decimal(rng) for _ in range(3)] for _ in range(300)]
    text = HEADER + "Frames: 300\r\nFrame Time: 0.0333\r\n" + _block(rows, "\r\n").decode()[:-2]
    path = tmp_path / "a.bvh"
    path.write_bytes(text.encode())
    got = bvh.load(path)
    assert _same_bits(got.values, bvh.loads(text).values) and _same_bits(got.values, _expected(rows))
    path.write_bytes((text + "\r\n1 2 3\r\n").encode())  # a line more than declared
    with pytest.warns(bvh.BVHWarning, match="1 data lines after the 300 declared frames"):
        assert _same_bits(bvh.load(path).values, _expected(rows))
    bad = text.replace(rows[200][1], "nan", 1)
    path.write_bytes(bad.encode())
    with pytest.raises(bvh.BVHError) as load_err:
        bvh.load(path)
    with pytest.raises(bvh.BVHError) as text_err:
        bvh.loads(bad)
    assert str(load_err.value) == f"{path}:{text_err.value}"


def test_a_load_never_holds_the_file_s_text_whole(tmp_path, monkeypatch) -> None:
    """The streamed motion block: a load's peak memory (tracemalloc, which sees numpy's buffers) stays below the
    values plus a quarter of the file, where holding the text would take the whole file plus the values (pieces
    of 16 KiB here, so that one piece's temporaries are small beside the file)."""
    import tracemalloc

    monkeypatch.setattr(fixed_point, "PIECE_BYTES", 1 << 14)
    rng = np.random.default_rng(2)
    values = rng.uniform(-180.0, 180.0, (20000, 12))
    header = HEADER
    skeleton = bvh.loads(header + "Frames: 0\nFrame Time: 0.04\n").skeleton
    body = "\n".join(" ".join(f"{v:.9e}" for v in row) for row in values.reshape(-1, 3))
    path = tmp_path / "big.bvh"
    path.write_text(header + f"Frames: {values.size // 3}\nFrame Time: 0.04\n" + body + "\n")
    size = path.stat().st_size
    tracemalloc.start()
    motion = bvh.load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert motion.skeleton.names == skeleton.names
    np.testing.assert_allclose(motion.values, values.reshape(-1, 3), rtol=1e-9)
    assert size > 2 * motion.values.nbytes
    assert peak < motion.values.nbytes + size / 4, (peak, size, motion.values.nbytes)
