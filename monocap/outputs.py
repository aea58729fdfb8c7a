"""Writing outputs safely: never over an input, never half-written.

`atomic_output(path)` yields a temporary path in the target's folder (same extension, so writers that pick a
format from it still work); the file is renamed onto the target only when the block finishes without an exception.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from .errors import MonocapError


def check_not_input(output: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str] | None]) -> None:
    """MonocapError if ``output`` is one of ``inputs`` (same file or same path)."""
    out = Path(output).resolve()
    for item in inputs:
        if item is None:
            continue
        src = Path(item)
        same = src.resolve() == out or (src.exists() and out.exists() and os.path.samefile(src, out))
        if same:
            raise MonocapError(f"{output}: the output would overwrite the input {item}; choose another output path")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[str]:
    """A temporary path to write to; renamed to ``path`` on success, deleted on any failure or interrupt."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise MonocapError(f"{path}: folder {folder} does not exist; create it or choose another output path")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=folder)
    os.close(fd)
    try:
        yield tmp
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
