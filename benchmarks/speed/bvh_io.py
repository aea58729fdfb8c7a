"""Time BVH load and dump: monocap's `bvh` against bvhio and pybvh (the `bench` extra), and a load's peak memory.

Usage: python benchmarks/speed/bvh_io.py [--frames 100000] [--repeats 15] [--bvhio-frames 5000] [--quick]

Files: ../shared/data/bvh/cmu_cgspeed/01_01.bvh (2752 frames, 31 joints, 96 channels: CMU's ``%.4f`` with bare
integers), a file generated here with 01_01's hierarchy and its data lines tiled to ``--frames`` frames (text kept
as the original writes it), and 01_01's values written again as other writers print them: ``%.9e`` (scientific
notation), Blender's ``%.6f``, C's ``%g`` (a varying count of decimals, exponents for small values), ``%.6f`` in
millimetres (x1000) with tabs and CRLF, and ``%.17g`` (17 significant digits, as Python's repr writes: past 2^53,
where `bvh.fixed_point` certifies each value by integer arithmetic). Dumps are timed on the first three. Each
timing is the best of ``--repeats`` runs (wall time), the libraries' runs interleaved. bvhio reads and writes frame
by frame in Python; on the big file it is timed on its first ``--bvhio-frames`` frames and extrapolated per frame
(marked ``*``). Peak memory of a load is measured with tracemalloc (numpy reports its buffers to it), the file's
bytes included, as a multiple of the size of the float64 values array.

It also prints what the ratios depend on: pybvh (like ``np.loadtxt`` and every reader that converts text with
CPython's ``float()``) spends most of a load in that conversion, whose speed differs about threefold between
CPython builds and versions (``float("-17.3198")``'s time is printed); and where our load's time goes, stage by
stage (`bvh.fixed_point`'s functions timed inside the loads).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
import time
import timeit
import tracemalloc
import warnings
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_cgspeed" / "01_01.bvh"
sys.path.insert(0, str(ROOT / "benchmarks"))  # the shared helpers

import _report  # noqa: E402
import numpy as np  # noqa: E402

import bvh  # noqa: E402

# our load's stages, as the profiler names their functions: (label, file in the project, function name); a stage's
# time includes the stages it calls (cumulative time). Read from a profile of the public `bvh.load`, so that no
# private name of `bvh` is imported here.
STAGES = [
    ("header and hierarchy", "bvh/parser.py", "_split_header"),
    ("header and hierarchy", "bvh/hierarchy.py", "parse"),
    ("tokens (the separators)", "bvh/fixed_point.py", "_tokens"),
    ("digits to integers (words, SWAR)", "bvh/fixed_point.py", "_integers"),
    ("integers to floats (division)", "bvh/fixed_point.py", "_scaled"),
    ("integers to floats (division)", "bvh/fixed_point.py", "_scaled_exponents"),
    ("integers to floats (division)", "bvh/fixed_point.py", "_times_exponents"),
    ("line check", "bvh/fixed_point.py", "_rows_ok"),
    ("motion block, all of it", "bvh/fixed_point.py", "_collect"),
    ("reading the file in pieces", "bvh/fixed_point.py", "_stream_spans"),
    ("float reader (np.loadtxt)", "bvh/parser.py", "_fast_values"),
]


def best_of(runs: dict[str, tuple[int, Callable[[], object]]]) -> dict[str, float]:
    """The shortest wall time (seconds) of each of ``runs`` (name -> (repeats, fn)), the calls interleaved: round
    k calls every fn that has runs left, so a slow spell of the shared machine hits every library alike (the best
    run is the least disturbed one)."""
    best = dict.fromkeys(runs, float("inf"))
    for k in range(max(n for n, _ in runs.values())):
        for name, (n, fn) in runs.items():
            if k < n:
                start = time.perf_counter()
                fn()
                best[name] = min(best[name], time.perf_counter() - start)
    return best


def tiled_file(source: Path, frames: int, folder: str) -> Path:
    """``source``'s hierarchy with its data lines repeated to ``frames`` frames, written to ``folder``."""
    text = source.read_text(encoding="utf-8")
    head, _, motion = text.partition("MOTION")
    lines = [ln for ln in motion.splitlines() if ln.strip()]
    frame_time, data = lines[1], lines[2:]
    body = [data[i % len(data)] for i in range(frames)]
    path = Path(folder) / f"tiled_{frames}.bvh"
    path.write_text(head + f"MOTION\nFrames: {frames}\n{frame_time}\n" + "\n".join(body) + "\n", encoding="utf-8")
    return path


def formatted_file(
    source: Path, folder: str, fmt: str, scale: float = 1.0, sep: str = " ", newline: str = "\n"
) -> Path:
    """``source`` with every value times ``scale`` printed as ``fmt``, joined by ``sep`` and ``newline``."""
    text = source.read_text(encoding="utf-8")
    head = text[: text.index("MOTION")].replace("\n", newline)
    motion = bvh.load(source)
    rows = "".join(sep.join(fmt % (v * scale) for v in row) + newline for row in motion.values)
    name = f"values_{fmt[1:].replace('.', '_')}_{scale:g}_{len(sep)}{len(newline)}.bvh"
    path = Path(folder) / name
    lines = f"MOTION{newline}Frames: {motion.num_frames}{newline}Frame Time: {motion.frame_time!r}{newline}"
    path.write_bytes((head + lines + rows).encode())
    return path


def peak_load_memory(path: Path) -> tuple[int, int]:
    """(peak traced bytes during `bvh.load`, bytes of the values array)."""
    tracemalloc.start()
    motion = bvh.load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak, motion.values.nbytes


def stage_times(path: Path, repeats: int) -> tuple[float, dict[str, float]]:
    """(the best of ``repeats`` plain `bvh.load` of ``path``, seconds, and the seconds in each of `STAGES` of the
    fastest of ``repeats`` profiled loads: each stage's cumulative time, summed over its functions)."""
    best = min(timeit.repeat(lambda: bvh.load(path), number=1, repeat=repeats))
    best_total, best_spent = float("inf"), {}
    for _ in range(repeats):
        prof = cProfile.Profile()
        start = time.perf_counter()
        prof.runcall(bvh.load, path)
        total = time.perf_counter() - start
        if total >= best_total:
            continue
        best_total, best_spent = total, {}
        for (filename, _, func), row in pstats.Stats(prof).stats.items():  # type: ignore[attr-defined]
            for label, file, name in STAGES:
                if func == name and Path(filename).as_posix().endswith(file):
                    best_spent[label] = best_spent.get(label, 0.0) + row[3]  # cumulative seconds
    return best, best_spent


def pybvh_share(path: Path, pybvh_load: Callable[[str], object], repeats: int) -> tuple[float, float]:
    """(pybvh's best load of ``path``, the best ``np.loadtxt`` of its motion block alone), seconds."""
    raw = path.read_bytes()
    start = raw.index(b"Frame Time")
    start = raw.index(b"\n", start) + 1
    text = raw[start:].decode()

    def loadtxt() -> object:
        return np.loadtxt(io.StringIO(text), ndmin=2)

    best = best_of({"pybvh": (repeats, lambda: pybvh_load(str(path))), "loadtxt": (repeats, loadtxt)})
    return best["pybvh"], best["loadtxt"]


def _libraries():
    import bvhio
    import pybvh

    def pybvh_load(p):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pybvh.read_bvh_file(p, world_up="+y")

    return {
        "monocap bvh": (bvh.load, bvh.dump),
        "pybvh": (pybvh_load, lambda m, p: pybvh.write_bvh_file(m, p)),
        "bvhio": (bvhio.readAsBvh, lambda m, p: bvhio.writeBvh(p, m)),
    }


def _row(label: str, cells: list[str]) -> str:
    return f"| {label:<36} | " + " | ".join(f"{c:>14}" for c in cells) + " |"


def _environment() -> str:
    versions = ", ".join(f"{name} {metadata.version(name)}" for name in ("numpy", "pybvh", "bvhio"))
    simd = ""
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

        found = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
        simd = f"; numpy SIMD baseline {' '.join(__cpu_baseline__) or '-'}, dispatched {' '.join(found) or '-'}"
    except ImportError:
        pass
    cpu = ""
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "")
    load = " ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    parse = min(timeit.repeat("float(s)", setup="s = '-17.3198'", number=100_000, repeat=5)) / 100_000
    return (
        f"{time.strftime('%Y-%m-%d %H:%M')}; python {sys.version.split()[0]}, {versions}; {os.cpu_count()} CPUs"
        f" ({cpu or 'CPU unknown'}){simd}; load average {load} (1, 5, 15 min)\n"
        f"float('-17.3198') in this python: {parse * 1e9:.0f} ns (CPython's own conversion, which np.loadtxt and "
        "pybvh use: its speed, which differs about threefold between CPython builds, sets pybvh's)"
    )


def main(argv: list[str] | None = None) -> None:
    parser_ = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser_.add_argument("--frames", type=int, default=100_000, help="frames of the generated file")
    parser_.add_argument("--repeats", type=int, default=15, help="best of this many runs, interleaved")
    parser_.add_argument("--bvhio-frames", type=int, default=5000, help="frames bvhio is timed on for the big file")
    parser_.add_argument("--quick", action="store_true", help="no bvhio on the other formats (it takes a minute)")
    _report.add_publish_option(parser_)
    args = parser_.parse_args(argv)
    run = _report.Run(__file__, argv)
    if not SOURCE.exists():
        raise SystemExit(f"{SOURCE} is absent (the shared test material lives in ../shared beside the project)")
    libs = _libraries()
    print(_environment())
    with tempfile.TemporaryDirectory() as folder:
        big = tiled_file(SOURCE, args.frames, folder)
        small_bvhio = tiled_file(SOURCE, min(args.bvhio_frames, args.frames), folder)
        sci = formatted_file(SOURCE, folder, "%.9e")
        # (label, file, bvhio's file, ops)
        cases = [
            ("01_01.bvh (2752 frames)", SOURCE, SOURCE, ("load", "dump")),
            (f"{args.frames} frames", big, small_bvhio, ("load", "dump")),
            ("01_01, values as %.9e", sci, sci, ("load", "dump")),
        ]
        for label, fmt, scale, sep, newline in [
            ("01_01 as %.6f (Blender)", "%.6f", 1.0, " ", "\n"),
            ("01_01 as %g", "%g", 1.0, " ", "\n"),
            ("01_01 as %.6f x1000, tabs, CRLF", "%.6f", 1000.0, "\t", "\r\n"),
            ("01_01 as %.17g (17 digits)", "%.17g", 1.0, " ", "\n"),
        ]:
            path = formatted_file(SOURCE, folder, fmt, scale, sep, newline)
            cases.append((label, path, None if args.quick else path, ("load",)))
        results: list[tuple[str, dict[str, float], dict[str, str]]] = []
        for name, path, bvhio_path, ops in cases:
            frames = bvh.load(path).num_frames
            bvhio_frames = bvh.load(bvhio_path).num_frames if bvhio_path else 0
            for op in ops:
                runs, scale, marks = {}, {}, {}
                for lib, (load, dump) in libs.items():
                    if lib == "bvhio" and bvhio_path is None:
                        continue
                    p = bvhio_path if lib == "bvhio" else path
                    n = bvhio_frames if lib == "bvhio" else frames
                    repeats = 1 if (lib == "bvhio" and n > 3000) else args.repeats
                    if op == "load":
                        runs[lib] = (repeats, lambda load=load, p=p: load(str(p)))
                    else:
                        obj = load(str(p))
                        out = os.path.join(folder, f"out_{lib.replace(' ', '_')}.bvh")
                        runs[lib] = (repeats, lambda dump=dump, obj=obj, out=out: dump(obj, out))
                    scale[lib] = frames / n  # per-frame extrapolation where n < frames
                    marks[lib] = "*" if n < frames else ""
                times = {lib: t * scale[lib] for lib, t in best_of(runs).items()}
                results.append((f"{op} {name}", times, marks))
        md_rows, json_rows, notes = [], [], []
        print(f"best of {args.repeats}; wall times in ms (bvhio: one run when timed on more than 3000 frames)")
        print(_row("case", ["monocap bvh", "pybvh", "bvhio", "pybvh/ours", "bvhio/ours"]))
        print("|" + "-" * 38 + ("|" + "-" * 16) * 5 + "|")
        for label, t, marks in results:
            ours = t["monocap bvh"]
            libs_ = ("monocap bvh", "pybvh", "bvhio")
            cells = [f"{t[lib] * 1e3:.1f}{marks[lib]}" if lib in t else "-" for lib in libs_]
            cells.append(f"{t['pybvh'] / ours:.1f}x")
            cells.append(f"{t['bvhio'] / ours:.1f}x{marks['bvhio']}" if "bvhio" in t else "-")
            print(_row(label, cells))
            md_rows.append([label, *(c.replace("*", "\\*") for c in cells)])
            json_rows.append({"case": label, "ms": {k: v * 1e3 for k, v in t.items()}, "extrapolated": marks})
        print()
        for name, path, _, _ in cases[:3]:
            peak, nbytes = peak_load_memory(path)
            size = path.stat().st_size
            line = (
                f"peak memory of a load, {name}: {peak / 2**20:.1f} MiB = {peak / nbytes:.2f}x the float64 values "
                f"({nbytes / 2**20:.1f} MiB; the file is {size / 2**20:.1f} MiB)"
            )
            print(line)
            notes.append(line)
        if args.bvhio_frames < args.frames:
            line = f"\\* bvhio timed on the first {args.bvhio_frames} frames, extrapolated per frame to {args.frames}."
            print(line)
            notes.insert(0, line)
        print()
        print("where the time goes (ms, the fastest load with its stages timed; a stage includes those it calls):")
        for name, path, _, _ in (cases[0], cases[2]):
            whole, spent = stage_times(path, args.repeats)
            parts = ", ".join(f"{label} {t * 1e3:.2f}" for label, t in spent.items())
            line = f"ours, {name}: load {whole * 1e3:.2f} ms ({parts}; profiled)"
            print("  " + line)
            notes.append(line)
            total, conversion = pybvh_share(path, libs["pybvh"][0], args.repeats)
            line = (
                f"pybvh, {name}: load {total * 1e3:.2f} ms; np.loadtxt of the motion block alone (CPython's float() "
                f"on each number) {conversion * 1e3:.2f}"
            )
            print("  " + line)
            notes.append(line)
    if args.publish:
        headers = [f"case (ms, best of {args.repeats})", "monocap bvh", "pybvh", "bvhio", "pybvh/ours", "bvhio/ours"]
        note = "\n".join(f"- {n}" for n in [*notes, _environment().splitlines()[1]])
        results = {"cases": json_rows, "notes": notes, "environment": _environment()}
        run.publish("bvh_io", "docs/performance.md", _report.markdown_table(headers, md_rows), results, note)


if __name__ == "__main__":
    main()
