"""The CLI commands, one module each. Every module here defines ``register(app)``; `register_all` finds them."""

from __future__ import annotations

import importlib
import pkgutil

import typer

_registered: set[int] = set()

# Commands in the order `monocap --help` lists them; modules not named here follow alphabetically.
ORDER = ("demo", "video", "fit", "calibrate", "batch", "detect", "synth", "eval", "plot", "view", "info", "export")


def register_all(app: typer.Typer) -> None:
    """Add every command module's commands to ``app`` (once per app)."""
    if id(app) in _registered:
        return
    names = [m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")]
    names.sort(key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))
    for name in names:
        importlib.import_module(f"{__name__}.{name}").register(app)
    from typer.core import TyperCommand

    from ..cli_format import MonocapCommand

    for info in app.registered_commands:  # one help style for every command (see `monocap.cli_format`)
        if info.cls in (None, TyperCommand):
            info.cls = MonocapCommand
    _registered.add(id(app))
