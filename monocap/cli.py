"""The `monocap` command line: a thin layer that parses options, calls the library and maps errors to exit codes.

Every command lives in `monocap.commands.<name>` and registers itself on `app`. `main` is the console entry point:
user errors print one line ``monocap: error: ...`` and exit 2; Ctrl-C exits 130 leaving no partial output;
anything else is an internal failure (exit 1, with the traceback, since that is a bug to report).
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Sequence

import typer

from . import __version__
from .errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USER, user_errors

app = typer.Typer(
    name="monocap",
    help="Monocular motion capture: video or 2D keypoints -> BVH on your own skeleton.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"monocap {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Show the version."),
) -> None:
    """Monocular motion capture: video or 2D keypoints -> BVH on your own skeleton."""


def _register() -> None:
    from .commands import register_all

    register_all(app)


def error(message: str) -> None:
    """Print a one-line error to stderr."""
    text = " ".join(str(message).split())
    print(f"monocap: error: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (the console script exits with it)."""
    _register()
    args = list(sys.argv[1:] if argv is None else argv) or ["--help"]
    told = False  # whether the interruption message was printed already
    try:
        result = app(args=args, prog_name="monocap", standalone_mode=False)
        code = result if isinstance(result, int) else EXIT_OK
    except typer.Exit as exc:
        code = exc.exit_code
    except typer.Abort:
        error("interrupted; no output was written")
        code, told = EXIT_INTERRUPTED, True
    except typer.TyperException as exc:
        error(exc.format_message() + " (see monocap --help)")
        code = EXIT_USER
    except KeyboardInterrupt:
        error("interrupted; no output was written")
        code, told = EXIT_INTERRUPTED, True
    except user_errors() as exc:
        error(str(exc))
        code = EXIT_USER
    except Exception:
        traceback.print_exc()
        error("internal failure (a bug in monocap: please report it with the traceback above)")
        code = EXIT_INTERNAL
    if code == EXIT_INTERRUPTED and not told:  # typer turns Ctrl-C inside a command into a silent exit code 130
        error("interrupted; no output was written")
    if argv is None:
        sys.exit(code)
    return code
