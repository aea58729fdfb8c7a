"""What `monocap batch` is given: files, folders, globs and manifests, turned into one `Source` per clip.

Each input argument is

- a **file**: a manifest CSV (its header's first column is ``input``) stands for its rows; a keypoint file (a CSV
  whose header is a keypoint form, `capture.csv_form`, or an OpenPose JSON file) is fitted as `monocap fit` does;
  anything else is a video (a file that is not one fails as that clip, with `monocap video`'s one-line error);
- a **folder**: an OpenPose folder (it holds ``*_keypoints.json``) is one keypoint clip; any other folder stands for
  the clips inside it, at any depth: files with a video suffix (`VIDEO_SUFFIXES`) or a video container's signature,
  and keypoint CSVs (hidden entries, other files and the batch's own output folder are left out);
- a **glob** (``shoot/*.mp4``, ``caps/**/video.mp4``) that names no existing path: each match, as above.

Kinds are told apart by content, not by name, except that a folder's files with a video suffix are taken as videos
whatever they hold (so that a corrupt take is reported, not silently left out).

**Manifest** (``input,output,skeleton,camera,...``): one clip per row; ``input`` (required) is a file or an
OpenPose folder, ``output`` (optional) the BVH to write, relative to the output folder; any other column is an
option of `monocap video` or `monocap fit` by its long name (``fov``, ``focal-35mm`` or ``focal_35mm``, ``map``,
``contacts`` with true/false, ...), for that row only; an empty cell takes the command line's value. Relative paths
in a manifest are relative to the manifest's folder.
"""

from __future__ import annotations

import csv
import glob
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import MonocapError

VIDEO_SUFFIXES = frozenset(
    {".mp4", ".m4v", ".mov", ".avi", ".webm", ".mkv", ".mpg", ".mpeg", ".wmv", ".flv", ".3gp", ".ts", ".mts"}
)
HEAD_BYTES = 4096  # how much of a file is read to tell its kind
KINDS = ("video", "keypoints")


@dataclass(frozen=True)
class Source:
    """One clip among the inputs.

    Attributes:
        path: the video, keypoint file or OpenPose folder (absolute).
        kind: ``"video"`` (converted as `monocap video` does) or ``"keypoints"`` (as `monocap fit` does).
        base: the folder its output's name mirrors from (the folder given, the file's own folder, the manifest's).
        origin: where the user named it, for messages (``"manifest.csv:3"``, or the path as given).
        output: from a manifest's ``output`` column: the BVH relative to the output folder (None: mirrored).
        options: a manifest row's other non-empty cells, by column name as written (empty for other inputs).
        folder: the folder that relative paths among ``options`` are relative to (the manifest's).
    """

    path: Path
    kind: str
    base: Path
    origin: str
    output: str | None = None
    options: tuple[tuple[str, str], ...] = field(default_factory=tuple)
    folder: Path | None = None


def shown(path: Path) -> str:
    """``path`` (absolute) as a user would name it: relative to the current folder when inside it."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _absolute(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.abspath(os.path.expanduser(path)))


def _is_glob(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def is_openpose_folder(path: Path) -> bool:
    """Whether ``path`` is a folder holding OpenPose ``*_keypoints.json`` files (one keypoint clip)."""
    return path.is_dir() and next(path.glob("*_keypoints.json"), None) is not None


def _video_signature(head: bytes) -> bool:
    """Whether ``head`` (a file's first bytes) starts like a video container: ISO BMFF (MP4, MOV, 3GP), RIFF AVI,
    Matroska / WebM, MPEG program or transport stream, FLV, ASF (WMV)."""
    return (
        head[4:8] in (b"ftyp", b"moov", b"mdat", b"wide", b"free", b"skip")
        or (head[:4] == b"RIFF" and head[8:12] == b"AVI ")
        or head[:4] == b"\x1a\x45\xdf\xa3"
        or head[:4] == b"\x00\x00\x01\xba"
        or (len(head) > 188 and head[0] == 0x47 and head[188] == 0x47)
        or head[:3] == b"FLV"
        or head[:4] == b"\x30\x26\xb2\x75"
    )


def sniff(path: Path) -> str:
    """A file's kind by its content: ``"video"`` (a container's signature), ``"manifest"``, ``"keypoints"`` (a
    keypoint CSV, or JSON: an OpenPose frame), ``"text"`` (other text) or ``"binary"`` (other bytes, an empty or
    unreadable file)."""
    from capture import csv_form

    try:
        with open(path, "rb") as f:
            head = f.read(HEAD_BYTES)
    except OSError:
        return "binary"
    if _video_signature(head):
        return "video"
    if not head or b"\0" in head:
        return "binary"
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError as err:  # a multi-byte character cut at the end of the head is still text
        if err.start < len(head) - 4:
            return "binary"
        text = head[: err.start].decode("utf-8-sig")
    if text.lstrip().startswith("{"):
        return "keypoints"
    header = next((row for row in csv.reader(text.splitlines()) if any(cell.strip() for cell in row)), [])
    if header and header[0].strip().lower() == "input":
        return "manifest"
    return "keypoints" if csv_form(header) else "text"


def _walk(folder: Path, exclude: Path) -> Iterator[tuple[Path, str]]:
    """The clips inside ``folder`` (any depth, sorted by path; not inside ``exclude``), with their kinds."""
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        keep = []
        for name in sorted(dirs):
            sub = here / name
            if name.startswith(".") or sub == exclude:
                continue
            if is_openpose_folder(sub):
                yield sub, "keypoints"
            else:
                keep.append(name)
        dirs[:] = keep
        for name in sorted(files):
            if name.startswith("."):
                continue
            path = here / name
            if path.suffix.lower() in VIDEO_SUFFIXES:
                yield path, "video"
                continue
            kind = sniff(path)
            if kind == "video" or (kind == "keypoints" and path.suffix.lower() == ".csv"):
                yield path, kind


def _manifest_cells(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """A manifest's header (names normalised: lower case, ``-`` as ``_``, leading ``--`` dropped) and its
    non-empty rows with their line numbers."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise MonocapError(f"{path}: cannot read the manifest ({err})") from None
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), start=1) if any(c.strip() for c in row)]
    if not rows:
        raise MonocapError(f"{path}: the manifest is empty; expected a header such as input,output,camera")
    line, header = rows[0]
    names = [cell.strip().lower().removeprefix("--").replace("-", "_") for cell in header]
    for n, name in enumerate(names):
        if not name:
            raise MonocapError(f"{path}:{line}: column {n + 1} of the header has no name")
        if name in names[:n]:
            raise MonocapError(f"{path}:{line}: column {header[n].strip()!r} is given twice")
    return names, rows[1:]


def read_manifest(path: Path) -> list[Source]:
    """The clips of a manifest CSV, one per row (see the module docstring); MonocapError (``file:line: ...``) for a
    row without an input, with more cells than the header, or naming a folder that is not an OpenPose folder."""
    names, rows = _manifest_cells(path)
    folder = path.parent
    found = []
    for line, cells in rows:
        where = f"{shown(path)}:{line}"
        if len(cells) > len(names):
            raise MonocapError(f"{where}: {len(cells)} cells, but the header names {len(names)} columns")
        values = {name: cell.strip() for name, cell in zip(names, cells, strict=False) if cell.strip()}
        text = values.pop("input", "")
        if not text:
            raise MonocapError(f"{where}: no input (the 'input' column names the clip's video or keypoint file)")
        clip = _absolute(folder / text)
        if not clip.exists():
            raise MonocapError(f"{where}: {text}: no such file or folder")
        if clip.is_dir() and not is_openpose_folder(clip):
            raise MonocapError(
                f"{where}: {text} is a folder; a manifest row names one clip (a video, a keypoint file or an "
                "OpenPose folder)"
            )
        kind = "keypoints" if clip.is_dir() or sniff(clip) == "keypoints" else "video"
        output = values.pop("output", None)
        found.append(Source(clip, kind, folder, where, output, tuple(values.items()), folder))
    return found


def _expand(argument: str) -> list[Path]:
    """The paths an input argument names: itself when it exists, else a glob's matches (sorted)."""
    path = _absolute(argument)
    if path.exists() or not _is_glob(argument):
        if not path.exists():
            raise MonocapError(f"{argument}: no such file or folder")
        return [path]
    matches = sorted(_absolute(m) for m in glob.glob(os.path.expanduser(argument), recursive=True))
    if not matches:
        raise MonocapError(f"{argument}: no file or folder matches this pattern")
    return matches


def find_sources(arguments: Sequence[str], exclude: Path) -> list[Source]:
    """Every clip the input arguments name, in the order given (a folder's by path), each once; MonocapError when
    an argument names nothing, or when no clip is found at all. ``exclude``: the output folder, never searched."""
    found: list[Source] = []
    seen: set[Path] = set()
    exclude = _absolute(exclude)

    def add(source: Source) -> None:
        key = source.path.resolve()
        if key not in seen:
            seen.add(key)
            found.append(source)

    for argument in arguments:
        for path in _expand(argument):
            if path.is_dir() and not is_openpose_folder(path):
                for clip, kind in _walk(path, exclude):
                    add(Source(clip, kind, path, shown(clip)))
                continue
            kind = "keypoints" if path.is_dir() else sniff(path)
            if kind == "manifest":
                for source in read_manifest(path):
                    add(source)
            else:
                add(Source(path, "keypoints" if kind == "keypoints" else "video", path.parent, shown(path)))
    if not found:
        raise MonocapError(
            f"no clip found in {', '.join(arguments)}: expected videos, keypoint files, folders holding them, or a "
            "manifest CSV"
        )
    return found
