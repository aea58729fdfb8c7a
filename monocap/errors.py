"""The error root and its mapping to exit codes.

Each package owns its exception (`bvh.BVHError`, `capture.CaptureError`, `solver.SolverError`,
`synthetic.SyntheticError`); the lower packages may not import this app package, so the "root" is this list:
`USER_ERRORS` holds every exception that means *bad input* (exit code 2, one line, no traceback).
`MonocapError` is the app's own (bad options, an output that would overwrite an input). Anything else is an
internal failure (exit code 1).
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USER = 2
EXIT_INTERRUPTED = 130


class MonocapError(Exception):
    """A user error found by the app itself: a bad option, a path conflict, a missing file."""


class Interrupted(Exception):
    """Ctrl-C, after a command that keeps the part of its work it finished (`monocap batch`) stopped cleanly; the
    message says what was kept (the CLI prints it instead of "no output was written" and exits 130)."""


def user_errors() -> tuple[type[BaseException], ...]:
    """Every exception class that means bad input: the app's own and each package's."""
    from bvh.errors import BVHError
    from capture.errors import CaptureError
    from solver.errors import SolverError
    from synthetic.errors import SyntheticError

    return (MonocapError, BVHError, CaptureError, SolverError, SyntheticError)
