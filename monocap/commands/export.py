"""`monocap export FILE.bvh --positions OUT.csv --angles OUT.csv`: motion as spreadsheets."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import typer

import bvh

from ..errors import MonocapError
from ..options import force_option
from ..outputs import atomic_output, check_outputs


def write_positions_csv(motion: bvh.Motion, path: str) -> None:
    """World position of every joint every frame: columns ``frame,time,joint,x,y,z`` (file units)."""
    pos = motion.world_positions()
    frames, joints = pos.shape[:2]
    names = [_quote(n) for n in motion.skeleton.names]
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write("frame,time,joint,x,y,z\n")
        row = "%d,%.6f,%s,%.9g,%.9g,%.9g\n"
        for t in range(frames):
            time = t * motion.frame_time
            f.write("".join(row % (t, time, names[j], *pos[t, j]) for j in range(joints)))


def write_angles_csv(motion: bvh.Motion, path: str) -> None:
    """Rotation channel values in degrees, one row per frame: ``frame,time,<joint>.<channel>,...``."""
    sk = motion.skeleton
    cols = [c for j in range(sk.num_joints) for c in sk.rotation_columns[j]]
    labels = sk.channel_labels()
    header = ["frame", "time"] + [_quote(labels[c]) for c in cols]
    vals = motion.values[:, cols]
    times = np.arange(motion.num_frames) * motion.frame_time
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(header) + "\n")
        fmt = "%d,%.6f" + ",%.9g" * len(cols) + "\n"
        for t in range(motion.num_frames):
            f.write(fmt % (t, times[t], *vals[t]))


def _quote(text: str) -> str:
    """A CSV field: quoted (inner quotes doubled) when it holds a comma, a quote or a line break."""
    if any(ch in text for ch in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        file: Path = typer.Argument(..., metavar="FILE.bvh", help="A BVH file."),
        positions: Path | None = typer.Option(None, "--positions", help="CSV of joint world positions."),
        angles: Path | None = typer.Option(None, "--angles", help="CSV of rotation channel values (degrees)."),
        force: bool = force_option(),
    ) -> None:
        """Export world joint positions and/or joint angles of a BVH file to CSV, for spreadsheets."""
        if positions is None and angles is None:
            raise MonocapError("nothing to export: pass --positions OUT.csv and/or --angles OUT.csv")
        check_outputs([("--positions", positions), ("--angles", angles)], [("the BVH file", file)], force=force)
        motion = bvh.load(file)
        with contextlib.ExitStack() as stack:  # both files or neither
            if positions is not None:
                write_positions_csv(motion, stack.enter_context(atomic_output(positions)))
            if angles is not None:
                write_angles_csv(motion, stack.enter_context(atomic_output(angles)))
        for out in (positions, angles):
            if out is not None:
                typer.echo(f"wrote {out}")
