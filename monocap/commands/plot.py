"""`monocap plot FILE.bvh [MORE.bvh ...] --joints LeftKnee,RightKnee [--angles | --positions] -o PLOT.png`.

Joint angle curves (flexion angles, degrees, 0 = straight: see `monocap.angles`) or world position curves (x, y,
z in the files' guessed unit) over time in seconds, one panel per joint (per joint and axis for positions), every
file overlaid in its own colour with a legend by file name. The PNG is exactly ``--size`` pixels. Drawn with
matplotlib's Agg canvas directly (no pyplot, so no global backend state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import typer

import bvh

from ..angles import flexion_angles, resolve_joint
from ..errors import MonocapError
from ..outputs import atomic_output, check_not_input

DPI = 100
KINDS = ("angles", "positions")


def joint_curves(motion: bvh.Motion, joints: Sequence[str], kind: str) -> dict[str, np.ndarray]:
    """Requested name -> curve: flexion angle ``[frames]`` (degrees) or world position ``[frames, 3]``."""
    names = [resolve_joint(motion, j) for j in joints]
    if kind == "angles":
        values = flexion_angles(motion, names)
        return {j: values[:, n] for n, j in enumerate(joints)}
    if kind == "positions":
        pos = motion.world_positions()
        sk = motion.skeleton
        return {j: pos[:, sk.index(name)] for j, name in zip(joints, names, strict=True)}
    raise MonocapError(f"unknown plot kind {kind!r}; valid: {', '.join(KINDS)}")


def parse_size(text: str) -> tuple[int, int]:
    """``"1200x800"`` -> (1200, 800); MonocapError otherwise."""
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        w = h = 0
    if len(parts) != 2 or not (50 <= w <= 10000 and 50 <= h <= 10000):
        raise MonocapError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, each 50 to 10000 (e.g. 1200x800)")
    return w, h


def _labels(paths: Sequence[str]) -> list[str]:
    stems = [Path(p).name for p in paths]
    return [str(p) if stems.count(s) > 1 else s for p, s in zip(paths, stems, strict=True)]


def make_figure(
    motions: Sequence[bvh.Motion],
    labels: Sequence[str],
    joints: Sequence[str],
    kind: str = "angles",
    size: tuple[int, int] = (1200, 800),
):  # -> matplotlib.figure.Figure (imported lazily)
    """The plot as a matplotlib Figure of ``size`` pixels; each Line2D's data is (time s, value), label = file."""
    from matplotlib.figure import Figure

    if not joints:
        raise MonocapError("no joints to plot: pass --joints A,B,...")
    fig = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI, layout="constrained")
    cols = 3 if kind == "positions" else 1
    axes = fig.subplots(len(joints), cols, squeeze=False, sharex=True)
    colours = [f"C{i % 10}" for i in range(len(motions))]
    for motion, label, colour in zip(motions, labels, colours, strict=True):
        try:
            curves = joint_curves(motion, joints, kind)
        except MonocapError as err:
            raise MonocapError(f"{label}: {err}") from None
        time = np.arange(motion.num_frames) * motion.frame_time
        for row, joint in enumerate(joints):
            for col in range(cols):
                y = curves[joint] if kind == "angles" else curves[joint][:, col]
                axes[row, col].plot(time, y, color=colour, label=label, linewidth=1.2)
    units = {bvh.guess_units(m).unit for m in motions}
    unit = units.pop() if len(units) == 1 else "unknown"
    unit = "file units" if unit == "unknown" else unit
    for row, joint in enumerate(joints):
        for col in range(cols):
            ax = axes[row, col]
            if kind == "angles":
                ax.set_ylabel(f"{joint}\nflexion (deg)")
            else:
                ax.set_ylabel(f"{joint}\n{'xyz'[col]} ({unit})")
            ax.grid(True, alpha=0.3)
    for col in range(cols):
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].legend(loc="best", fontsize="small")
    if kind == "angles":
        fig.suptitle("flexion angle: 180 - the angle between parent and child segments (0 = straight)", fontsize=9)
    else:
        fig.suptitle("world joint positions", fontsize=9)
    return fig


def write_plot(
    paths: Sequence[str | Path],
    out: str | Path,
    joints: Sequence[str],
    kind: str = "angles",
    size: tuple[int, int] = (1200, 800),
) -> None:
    """Read the BVH files and write the PNG plot ``out`` (atomically)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if Path(out).suffix.lower() != ".png":
        raise MonocapError(f"{out}: the plot is written as PNG; give the output a .png name")
    check_not_input(out, paths)
    motions = [bvh.load(p) for p in paths]
    fig = make_figure(motions, _labels([str(p) for p in paths]), joints, kind, size)
    FigureCanvasAgg(fig)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")


def register(app: typer.Typer) -> None:
    @app.command("plot")
    def plot(
        files: list[Path] = typer.Argument(..., help="One or more BVH files (overlaid)."),
        joints: str = typer.Option(..., "--joints", help="Comma-separated joints (names, or LeftKnee-style)."),
        angles: bool = typer.Option(False, "--angles", help="Flexion angle curves in degrees (the default)."),
        positions: bool = typer.Option(False, "--positions", help="World position curves (x, y, z)."),
        output: Path = typer.Option(..., "-o", "--output", help="The PNG to write."),
        size: str = typer.Option("1200x800", "--size", help="Image size in pixels, WIDTHxHEIGHT."),
    ) -> None:
        """Plot joint flexion angles (or positions) over time from BVH files, overlaid, to a PNG."""
        if angles and positions:
            raise MonocapError("choose one of --angles and --positions")
        names = [j.strip() for j in joints.split(",") if j.strip()]
        write_plot(files, output, names, "positions" if positions else "angles", parse_size(size))
        typer.echo(f"wrote {output}")
