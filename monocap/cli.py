"""The `monocap` command line: a thin layer that parses options, calls the library and maps errors to exit codes.

Every command lives in `monocap.commands.<name>` and registers itself on `app`. `main` is the console entry point:
user errors print one line ``monocap: error: ...`` and exit 2 (a wrong option or argument ends with where to read
the command's help: ``(see monocap fit --help)``); Ctrl-C exits 130 leaving no partial output; anything else is an
internal failure (exit 1, with the traceback, since that is a bug to report). ``-h`` is ``--help`` everywhere.

Ctrl-C in the console command ends the process with ``os._exit`` once the message is out and every partial output
removed: background threads (decoding ahead, a model call, the solver's warm-up inside an import of JAX or a
compilation) are not waited for, so the process stops at once, and none of them can abort it on the way out (a
normal exit while a thread is inside JAX's native code aborts: "terminate called ...", exit code 134).
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Sequence

import typer

from . import __version__
from .errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USER, Interrupted, user_errors

app = typer.Typer(
    name="monocap",
    help="Monocular motion capture: video or 2D keypoints -> BVH on your own skeleton.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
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
        ctx = getattr(exc, "ctx", None)
        where = ctx.command_path if ctx is not None and ctx.command_path else "monocap"
        error(f"{exc.format_message()} (see {where} --help)")
        code = EXIT_USER
    except KeyboardInterrupt:
        error("interrupted; no output was written")
        code, told = EXIT_INTERRUPTED, True
    except Interrupted as exc:  # a command that keeps what it finished says what it kept
        error(str(exc))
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
        if code == EXIT_INTERRUPTED:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        sys.exit(code)
    return code
