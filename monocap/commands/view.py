"""`monocap view FILE.bvh [MORE.bvh ...]`: play BVH files in 3D in the browser (a local page, loopback only).

A folder stands for every ``person_<id>.bvh`` in it (the result of ``monocap video --people``), in order of identity:
they are in one world, so the page's default layout (overlaid) shows them where they stood.
"""

from __future__ import annotations

import re
import webbrowser
from pathlib import Path

import typer

import bvh

from ..errors import MonocapError
from ..progress import progress_bar
from ..viewer import DEFAULT_PORT, make_server, pack_motion, url_of

_BAR_FROM = 20_000  # frames: a progress bar only for files that take a noticeable time to pack


def expand(paths: list[Path]) -> list[Path]:
    """Each folder replaced by its ``person_<id>.bvh`` files, by identity; MonocapError for a folder without any."""
    out = []
    for path in paths:
        if not path.is_dir():
            out.append(path)
            continue
        found = [p for p in path.iterdir() if re.fullmatch(r"person_[0-9]+\.bvh", p.name)]
        if not found:
            raise MonocapError(f"{path}: a folder without person_<id>.bvh files (monocap video --people writes them)")
        out += sorted(found, key=lambda p: int(p.stem.split("_")[1]))
    return out


def register(app: typer.Typer) -> None:
    @app.command("view")
    def view(
        files: list[Path] = typer.Argument(
            ...,
            metavar="FILE.bvh",
            help="One or more BVH files (shown overlaid, in different colours), or a folder of monocap video "
            "--people (every person_<id>.bvh in it).",
        ),
        port: int = typer.Option(DEFAULT_PORT, "--port", help="Port on 127.0.0.1 (0 picks a free one)."),
        no_browser: bool = typer.Option(False, "--no-browser", help="Print the URL only; do not open a browser."),
    ) -> None:
        """Play BVH files in 3D in the browser: orbit, scrub, speed, body fat, joint angles. Ctrl-C stops."""
        motions = [(path, bvh.load(path)) for path in expand(files)]  # every file loads before any server starts
        packed = []
        for path, motion in motions:
            if motion.num_frames < _BAR_FROM:
                packed.append(pack_motion(path, motion))
                continue
            with progress_bar(f"packing {path.name}", motion.num_frames) as advance:
                packed.append(pack_motion(path, motion, advance))
        server = make_server(packed, port)
        url = url_of(server)
        typer.echo(f"monocap view: serving {len(packed)} file(s) at {url} (Ctrl-C to stop)")
        if not no_browser:
            webbrowser.open(url)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            typer.echo("monocap view: stopped")
        finally:
            server.server_close()
