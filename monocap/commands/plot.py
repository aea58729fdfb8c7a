"""`monocap plot FILE.bvh [MORE.bvh ...] --joints LeftKnee,RightKnee [--positions] [--stance FIT.json] -o PLOT.png`.

Joint angle curves (flexion angles, degrees, 0 = straight: see `monocap.angles`) or world position curves (x, y,
z in the files' guessed unit) over time in seconds, one panel per joint (per joint and axis for positions), every
file overlaid in its own colour with a legend by file name. With ``--stance``, the frames a fit held each foot
planted (the sidecar's ``planted`` runs, `solver.FitDiagnostics.planted`) are shaded behind the curves, the left
foot in the upper half of each panel and the right in the lower half: the stance phases of a gait. The PNG is
exactly ``--size`` pixels. Drawn with matplotlib's Agg canvas directly (no pyplot, so no global backend state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import typer

import bvh

from ..angles import flexion_angles, resolve_joint
from ..errors import MonocapError
from ..options import force_option
from ..outputs import atomic_output, check_outputs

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


STANCE_COLOURS = {"left": "0.25", "right": "0.65"}  # greys: the files take the colour cycle


def read_stance(path: str | Path) -> dict[str, list[tuple[int, int]]]:
    """The planted frame runs of a fit sidecar (``OUT.fit.json``), by side: ``{"left": [(first, last), ...],
    "right": [...]}`` (frames, inclusive; the heel's and toes' runs of one side merged). MonocapError, one line,
    for a missing, unreadable or foreign file."""
    import json

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MonocapError(
            f"{path}: no such file (--stance takes the .fit.json that monocap fit or video wrote)"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MonocapError(f"{path}: not a readable JSON file ({err}); --stance takes a .fit.json sidecar") from None
    planted = data.get("planted") if isinstance(data, dict) else None
    if not isinstance(planted, dict):
        raise MonocapError(f"{path}: no 'planted' entry; --stance takes the .fit.json that monocap fit or video wrote")
    out: dict[str, list[tuple[int, int]]] = {"left": [], "right": []}
    for name, runs in planted.items():
        side = str(name).split("_")[0]
        ok = side in out and isinstance(runs, list)
        ok = ok and all(isinstance(r, list) and len(r) == 2 and all(isinstance(v, int) for v in r) for r in runs)
        if not ok:
            raise MonocapError(
                f"{path}: planted entry {name!r} is not a list of [first, last] frame runs of a left_ or right_ point"
            )
        out[side] += [(int(a), int(b)) for a, b in runs]
    return out


def _shade_stance(axes: np.ndarray, stance: dict[str, list[tuple[int, int]]], frame_time: float) -> None:
    """Shade each side's planted runs in every panel (left: the upper half, right: the lower half)."""
    for side, (y0, y1) in (("left", (0.5, 1.0)), ("right", (0.0, 0.5))):
        for n, (a, b) in enumerate(sorted(set(stance.get(side, [])))):
            for ax in axes.flat:
                ax.axvspan(
                    a * frame_time,
                    (b + 1) * frame_time,
                    ymin=y0,
                    ymax=y1,
                    color=STANCE_COLOURS[side],
                    alpha=0.15,
                    linewidth=0,
                    label=f"{side} foot planted" if n == 0 and ax is axes.flat[0] else None,
                )


def _labels(paths: Sequence[str]) -> list[str]:
    stems = [Path(p).name for p in paths]
    return [str(p) if stems.count(s) > 1 else s for p, s in zip(paths, stems, strict=True)]


def make_figure(
    motions: Sequence[bvh.Motion],
    labels: Sequence[str],
    joints: Sequence[str],
    kind: str = "angles",
    size: tuple[int, int] = (1200, 800),
    stance: dict[str, list[tuple[int, int]]] | None = None,
):  # -> matplotlib.figure.Figure (imported lazily)
    """The plot as a matplotlib Figure of ``size`` pixels; each Line2D's data is (time s, value), label = file.
    ``stance`` (`read_stance`): planted frame runs by side, shaded on the first file's time axis."""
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
    if stance:
        _shade_stance(axes, stance, motions[0].frame_time)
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
    stance: str | Path | None = None,
    *,
    force: bool = False,
) -> None:
    """Read the BVH files (and the ``stance`` sidecar) and write the PNG plot ``out`` (atomically; an existing
    ``out`` only with ``force``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if Path(out).suffix.lower() != ".png":
        raise MonocapError(f"{out}: the plot is written as PNG; give the output a .png name")
    inputs = [(f"the BVH file {p}", p) for p in paths] + [("--stance", stance)]
    check_outputs([("-o", out)], inputs, force=force)
    runs = read_stance(stance) if stance is not None else None
    motions = [bvh.load(p) for p in paths]
    fig = make_figure(motions, _labels([str(p) for p in paths]), joints, kind, size, runs)
    FigureCanvasAgg(fig)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")


def register(app: typer.Typer) -> None:
    @app.command("plot")
    def plot(
        files: list[Path] = typer.Argument(..., metavar="FILE.bvh", help="One or more BVH files (overlaid)."),
        joints: str = typer.Option(..., "--joints", help="Comma-separated joints (names, or LeftKnee-style)."),
        positions: bool = typer.Option(
            False, "--positions", help="World position curves (x, y, z) instead of the flexion angles (degrees)."
        ),
        output: Path = typer.Option(..., "-o", "--output", help="The PNG to write."),
        size: str = typer.Option("1200x800", "--size", help="Image size in pixels, WIDTHxHEIGHT."),
        stance: Path | None = typer.Option(
            None, "--stance", help="A fit's .fit.json: shade the frames each foot was planted (stance phases)."
        ),
        force: bool = force_option(),
    ) -> None:
        """Plot joint flexion angles (or positions) over time from BVH files, overlaid, to a PNG."""
        names = [j.strip() for j in joints.split(",") if j.strip()]
        kind = "positions" if positions else "angles"
        write_plot(files, output, names, kind, parse_size(size), stance, force=force)
        typer.echo(f"wrote {output}")
