"""Time BVH load and dump: monocap's `bvh` against bvhio and pybvh (the `bench` extra), and a load's peak memory.

Usage: python benchmarks/bvh_io.py [--frames 100000] [--repeats 15] [--bvhio-frames 5000]

Files: ../shared/data/bvh/cmu_cgspeed/01_01.bvh (2752 frames, 31 joints, 96 channels), a file generated here
with 01_01's hierarchy and its data lines tiled to ``--frames`` frames (text kept as the original writes it: plain
decimals, which `bvh.load` parses as integers, `bvh.fixed_point`), and 01_01 with every value in scientific notation
(``%.9e``, as some exporters write: parsed as floats, as pybvh parses every file: its worst case). Each timing is
the best of ``--repeats`` runs (wall time), the libraries' runs interleaved. bvhio reads and writes frame by frame
in Python; on the big file it is timed on its first ``--bvhio-frames`` frames and extrapolated per frame (marked
``*``). Peak memory of a load is measured with tracemalloc (numpy reports its buffers to it), the file's bytes
included, as a multiple of the size of the float64 values array.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tracemalloc
import warnings
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_cgspeed" / "01_01.bvh"
sys.path.insert(0, str(ROOT))

import bvh  # noqa: E402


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


def formatted_file(source: Path, folder: str, fmt: str) -> Path:
    """``source`` with every value printed as ``fmt`` (``%.9e``: scientific notation, which `bvh.fixed_point`
    does not take as integers, so the block is parsed as floats, as pybvh parses every file)."""
    text = source.read_text(encoding="utf-8")
    head = text[: text.index("MOTION")]
    motion = bvh.load(source)
    rows = "".join(" ".join(fmt % v for v in row) + "\n" for row in motion.values)
    path = Path(folder) / f"values_{fmt[1:].replace('.', '_')}.bvh"
    path.write_text(
        head + f"MOTION\nFrames: {motion.num_frames}\nFrame Time: {motion.frame_time!r}\n" + rows, encoding="utf-8"
    )
    return path


def peak_load_memory(path: Path) -> tuple[int, int]:
    """(peak traced bytes during `bvh.load`, bytes of the values array)."""
    tracemalloc.start()
    motion = bvh.load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak, motion.values.nbytes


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
    return f"| {label:<34} | " + " | ".join(f"{c:>14}" for c in cells) + " |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000, help="frames of the generated file")
    parser.add_argument("--repeats", type=int, default=15, help="best of this many runs, interleaved")
    parser.add_argument("--bvhio-frames", type=int, default=5000, help="frames bvhio is timed on for the big file")
    args = parser.parse_args(argv)
    if not SOURCE.exists():
        raise SystemExit(f"{SOURCE} is absent (the shared test material lives in ../shared beside the project)")
    libs = _libraries()
    with tempfile.TemporaryDirectory() as folder:
        big = tiled_file(SOURCE, args.frames, folder)
        small_bvhio = tiled_file(SOURCE, min(args.bvhio_frames, args.frames), folder)
        sci = formatted_file(SOURCE, folder, "%.9e")
        cases = [
            ("01_01.bvh (2752 frames)", SOURCE, SOURCE),
            (f"{args.frames} frames", big, small_bvhio),
            ("01_01, values as %.9e", sci, sci),
        ]
        results: list[tuple[str, dict[str, float], dict[str, str]]] = []
        for name, path, bvhio_path in cases:
            frames = bvh.load(path).num_frames
            bvhio_frames = bvh.load(bvhio_path).num_frames
            for op in ("load", "dump"):
                runs, scale, marks = {}, {}, {}
                for lib, (load, dump) in libs.items():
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
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(
            f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average {load:.1f}; best of {args.repeats};"
        )
        print("wall times in ms (bvhio: one run when timed on more than 3000 frames)")
        print(_row("case", ["monocap bvh", "pybvh", "bvhio", "pybvh/ours", "bvhio/ours"]))
        print("|" + "-" * 36 + ("|" + "-" * 16) * 5 + "|")
        for label, t, marks in results:
            ours = t["monocap bvh"]
            cells = [f"{t[lib] * 1e3:.1f}{marks[lib]}" for lib in ("monocap bvh", "pybvh", "bvhio")]
            cells += [f"{t['pybvh'] / ours:.1f}x", f"{t['bvhio'] / ours:.1f}x{marks['bvhio']}"]
            print(_row(label, cells))
        print()
        for name, path, _ in cases:
            peak, nbytes = peak_load_memory(path)
            size = path.stat().st_size
            print(
                f"peak memory of a load, {name}: {peak / 2**20:.1f} MiB = {peak / nbytes:.2f}x the float64 values "
                f"({nbytes / 2**20:.1f} MiB; the file is {size / 2**20:.1f} MiB)"
            )
        if args.bvhio_frames < args.frames:
            print(f"* bvhio timed on the first {args.bvhio_frames} frames and extrapolated per frame to {args.frames}.")


if __name__ == "__main__":
    main()
