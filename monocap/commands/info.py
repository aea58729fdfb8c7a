"""`monocap info FILE.bvh`: what is in a BVH file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

import bvh


def describe(path: str, motion: bvh.Motion) -> dict[str, Any]:
    """A JSON-ready description of a BVH file: joints, channels, frames, rate, and the unit/up-axis guess."""
    sk = motion.skeleton
    guess = bvh.guess_units(motion)
    return {
        "path": path,
        "joints": [
            {
                "name": sk.names[j],
                "parent": sk.names[p] if p >= 0 else None,
                "offset": [float(x) for x in sk.offsets[j]],
                "channels": list(sk.channels[j]),
                "rotation_order": sk.rotation_order(j),
            }
            for j, p in enumerate(sk.parents)
        ],
        "end_sites": [
            {"parent": sk.names[s.parent], "name": s.name, "offset": [float(x) for x in s.offset]} for s in sk.end_sites
        ],
        "num_joints": sk.num_joints,
        "num_channels": sk.num_channels,
        "rotation_orders": sorted({sk.rotation_order(j) for j in range(sk.num_joints)} - {""}),
        "frames": motion.num_frames,
        "frame_time": motion.frame_time,
        "fps": motion.fps,
        "duration": motion.duration,
        "up_axis_guess": guess.up_axis,
        "unit_guess": guess.unit,
        "height_in_file_units": guess.height,
    }


def _tree(motion: bvh.Motion) -> list[str]:
    sk = motion.skeleton
    depth = [0] * sk.num_joints
    lines = []
    for j, p in enumerate(sk.parents):
        depth[j] = depth[p] + 1 if p >= 0 else 0
        chans = sk.channels[j]
        pos = "".join(c[0] for c in chans if c.endswith("position"))
        rot = sk.rotation_order(j)
        desc = ", ".join(x for x in (f"pos {pos}" if pos else "", f"rot {rot}" if rot else "") if x) or "fixed"
        lines.append(f"{'  ' * depth[j]}{sk.names[j]}  [{desc}]")
    return lines


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info(
        file: Path = typer.Argument(..., metavar="FILE.bvh", help="A BVH file."),
        as_json: bool = typer.Option(False, "--json", help="Print a machine-readable JSON description."),
    ) -> None:
        """Show a BVH file's joints (tree), channel orders, frames, frame rate, duration, unit and up axis."""
        motion = bvh.load(file)
        d = describe(str(file), motion)
        if as_json:
            typer.echo(json.dumps(d, indent=2))
            return
        typer.echo(f"{file}")
        typer.echo(f"  joints: {d['num_joints']} ({len(d['end_sites'])} End Sites), channels: {d['num_channels']}")
        typer.echo(f"  rotation orders: {', '.join(d['rotation_orders']) or 'none'}")
        typer.echo(
            f"  frames: {d['frames']}, frame time {d['frame_time']!r} s ({d['fps']:.4g} fps), "
            f"duration {d['duration']:.3f} s (the last frame's time; frames start at 0)"
        )
        typer.echo(
            f"  guess: up axis {d['up_axis_guess']}, unit {d['unit_guess']} "
            f"(figure {d['height_in_file_units']:.4g} file units tall)"
        )
        typer.echo("  hierarchy:")
        for line in _tree(motion):
            typer.echo(f"    {line}")
