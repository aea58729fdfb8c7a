"""Writing outputs safely, by one rule for every command (docs/commands.md, "Outputs and folders"):

- the folders an output needs are created (when it is written; removed again when that write fails and they are
  still empty);
- an output that exists already is refused unless the command is given ``--force`` (it is then replaced); an
  input of the command is never written over, ``--force`` or not;
- two outputs of one command never share a path;
- a command that writes a whole folder (`monocap synth`, `monocap demo`) writes into a new or empty folder, or
  with ``--force`` into one that the same command wrote before (nothing in it but that command's own file names);
  never into a folder that holds anything else (another command's output, or the user's files);
- every output is written to a temporary file in its folder and renamed onto its name once complete
  (`atomic_output`), so an error or Ctrl-C never leaves a half-written file.

`check_outputs` and `check_output_folder` apply the rule before any long work; each problem is a one-line
`MonocapError`. Outputs and inputs are given as ``(label, path)`` pairs: the label says how the user named the file
(``"-o"``, ``"--keypoints-out"``, ``"the sidecar of --keypoints-out k.csv"``), so a message can say which two
options collide.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path

from .errors import MonocapError

Named = tuple[str, "str | os.PathLike[str] | None"]
"""``(label, path)``: a file as the user named it (the path may be None: an optional file that was not given)."""


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name the same file: the same absolute path (symbolic links resolved), or, for files that
    exist, the same file on disk (a hard link)."""
    pa, pb = Path(a), Path(b)
    if pa.resolve() == pb.resolve():
        return True
    try:
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False


def check_not_input(output: str | os.PathLike[str], inputs: Sequence[str | os.PathLike[str] | None]) -> None:
    """MonocapError if ``output`` is one of ``inputs`` (same path or same file)."""
    for item in inputs:
        if item is not None and same_file(item, output):
            raise MonocapError(f"{output}: the output would overwrite the input {item}; choose another output path")


def _folder_of(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def check_creatable(path: Path) -> None:
    """MonocapError when the folder ``path`` goes into could not be created or written: a part of it is a file, or
    the nearest folder that exists is not writable."""
    folder = _folder_of(path)
    existing = folder
    while not existing.exists() and existing != existing.parent:
        if existing.is_symlink():  # a dangling link where a folder should be
            raise MonocapError(f"{path}: cannot create folder {folder}: {existing} is a broken link")
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise MonocapError(f"{path}: cannot create folder {folder}: {existing} is a file, not a folder")
    if existing.is_dir() and not os.access(existing, os.W_OK | os.X_OK):
        raise MonocapError(f"{path}: folder {existing} is not writable; choose another output path")


def check_outputs(outputs: Sequence[Named], inputs: Sequence[Named] = (), *, force: bool = False) -> None:
    """Apply the module's rule to the files a command will write, before it does any work: MonocapError (one line)
    when two outputs share a path, an output is an input, an output exists and ``force`` is not set, an output is a
    folder, or an output's folder cannot be created."""
    given = [(label, Path(path)) for label, path in outputs if path is not None]
    sources = [(label, Path(path)) for label, path in inputs if path is not None]
    for n, (label, out) in enumerate(given):
        for other, earlier in given[:n]:
            if same_file(earlier, out):
                raise MonocapError(
                    f"{out}: {other} and {label} would both write this file; give each output its own path"
                )
        for source, src in sources:
            if same_file(src, out):
                raise MonocapError(f"{out}: {label} would overwrite the input ({source}); choose another output path")
        if out.is_dir():
            raise MonocapError(f"{out}: {label} is an existing folder; give a file name")
        if out.exists() and not force:
            raise MonocapError(
                f"{out}: {label} exists already; pass --force to overwrite it, or choose another output path"
            )
        check_creatable(out)


def check_output_folder(
    folder: Path, own: Collection[str], *, command: str, marker: str, force: bool, inputs: Sequence[Named] = ()
) -> None:
    """The folder rule for a command that writes a whole folder (``own``: the names it writes there; ``marker``:
    the one of them that it always writes, relative to ``folder``). MonocapError unless ``folder`` is new or empty,
    or (with ``force``) holds only ``own`` names, ``marker`` among them. Hidden entries (``.name``) are not looked
    at. An input inside the folder under one of ``own`` names is refused even with ``force``."""
    if folder.exists() and not folder.is_dir():
        raise MonocapError(f"{folder}: exists and is not a folder; choose another output folder with -o DIR")
    if not folder.exists():
        check_creatable(folder / "x")
        return
    entries = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    if not entries:
        return
    foreign = [name for name in entries if name not in own]
    if foreign or not (folder / marker).exists():
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise MonocapError(
            f"{folder}: the folder holds files that monocap {command} did not write ({shown or 'no ' + marker}); "
            f"choose a new or empty folder with -o DIR (monocap {command} never writes into another folder, "
            "even with --force)"
        )
    if not force:
        raise MonocapError(
            f"{folder}: the folder holds an earlier monocap {command} output; pass --force to replace it, or "
            "choose another folder with -o DIR"
        )
    for label, src in inputs:
        if src is None:
            continue
        for name in own:
            if same_file(src, folder / name):
                raise MonocapError(
                    f"{folder / name}: the output would overwrite the input ({label}); choose another output folder"
                )


def _make_folders(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; returns those created, outermost first."""
    missing = []
    probe = folder
    while not probe.exists() and probe != probe.parent:
        missing.append(probe)
        probe = probe.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise MonocapError(f"{folder}: cannot create the output folder ({err.strerror})") from None
    return missing[::-1]


def _remove_empty(folders: list[Path]) -> None:
    for made in reversed(folders):
        try:
            made.rmdir()
        except OSError:  # not empty: another output went there
            return


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[str]:
    """A temporary path to write to; renamed to ``path`` on success, deleted on any failure or interrupt. The folder
    is created when missing (and removed again on failure while still empty)."""
    target = Path(path)
    created = _make_folders(_folder_of(target))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=_folder_of(target))
    except BaseException:
        _remove_empty(created)
        raise
    os.close(fd)
    try:
        yield tmp
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        _remove_empty(created)
        raise
