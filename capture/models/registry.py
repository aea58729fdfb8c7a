"""Named public pose models (``--model NAME``), downloaded once into a user cache and verified.

Cache folder: ``$MONOCAP_CACHE_DIR`` when set, else ``~/.cache/monocap/models``. A download goes to
``<file>.part`` in that folder and is renamed onto its final name only once complete and verified, so an
interrupted or corrupt download never leaves a file under the final name (an interrupted one is resumed with an
HTTP Range request when the server allows it). Verification: the entry's published sha256 when known; the
OpenMMLab ``onnx_sdk`` archives publish none, so for them the sha256 of the first download is recorded beside it
(``<file>.sha256``) and every later use is checked against that record (trust on first use). Archives (``.zip``)
are unpacked: the ``.onnx`` member is extracted next to the archive.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import CaptureError

_OPENMMLAB = "https://download.openmmlab.com/mmpose/v1/projects/rtmposev1/onnx_sdk/"


@dataclass(frozen=True)
class RegistryEntry:
    """A named model.

    Attributes:
        name: what ``--model`` accepts.
        url: where it is published (an ``.onnx`` file or a ``.zip`` holding one).
        sha256: hex digest of the file at ``url``, or None where none is published (trust on first use).
        model_type: its family (``rtmpose``, ``yolox``, ...), passed to `load_model`.
        detector: the registry name of the person detector it is paired with (top-down models), or None.
        description: one line for listings.
    """

    name: str
    url: str
    sha256: str | None
    model_type: str
    detector: str | None
    description: str


REGISTRY: dict[str, RegistryEntry] = {
    e.name: e
    for e in (
        RegistryEntry(
            "rtmpose-m",
            _OPENMMLAB + "rtmpose-m_simcc-body7_pt-body7_420e-256x192-e48f03d0_20230504.zip",
            None,
            "rtmpose",
            "yolox-m",
            "RTMPose-m body7 256x192, COCO-17 (Apache-2.0; rtmlib 'balanced'), with YOLOX-m",
        ),
        RegistryEntry(
            "rtmpose-s",
            _OPENMMLAB + "rtmpose-s_simcc-body7_pt-body7_420e-256x192-acd4a1ef_20230504.zip",
            None,
            "rtmpose",
            "yolox-tiny",
            "RTMPose-s body7 256x192, COCO-17 (Apache-2.0; rtmlib 'lightweight'), with YOLOX-tiny",
        ),
        RegistryEntry(
            "yolox-m",
            _OPENMMLAB + "yolox_m_8xb8-300e_humanart-c2c7a14a.zip",
            None,
            "yolox",
            None,
            "YOLOX-m person detector trained on Human-Art (Apache-2.0), for top-down models",
        ),
        RegistryEntry(
            "yolox-tiny",
            _OPENMMLAB + "yolox_tiny_8xb8-300e_humanart-6f3252f9.zip",
            None,
            "yolox",
            None,
            "YOLOX-tiny person detector trained on Human-Art (Apache-2.0), for top-down models",
        ),
    )
}
"""The named models. MoveNet has no official ONNX release, so it is not here: convert it and pass the file."""


def cache_dir() -> Path:
    """The model cache folder (not created)."""
    env = os.environ.get("MONOCAP_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "monocap" / "models"


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def download(
    url: str,
    dest: Path,
    *,
    sha256: str | None = None,
    progress: Callable[[int, int | None], None] | None = None,
    timeout: float = 60.0,
) -> Path:
    """Download ``url`` to ``dest`` through ``dest.part`` (resumed with a Range request when it exists), check
    ``sha256`` when given, then rename. ``progress(bytes_so_far, total_or_None)`` is called as blocks arrive.
    CaptureError (one line) on an HTTP or network error or a checksum mismatch; the final name is never left
    holding a partial or unverified file."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    have = part.stat().st_size if part.exists() else 0
    total: int | None = None
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            resumed = have > 0 and response.status == 206
            if not resumed:
                have = 0
            length = response.headers.get("Content-Length")
            total = have + int(length) if length is not None else None
            with open(part, "ab" if resumed else "wb") as f:
                done = have
                if progress:
                    progress(done, total)
                for block in iter(lambda: response.read(1 << 16), b""):
                    f.write(block)
                    done += len(block)
                    if progress:
                        progress(done, total)
    except urllib.error.HTTPError as e:
        e.close()  # it holds the response's socket
        if e.code == 416 and have:  # the .part is already complete: fall through to verification
            pass
        else:
            raise CaptureError(f"download of {url} failed: HTTP {e.code} {e.reason}; {_by_hand(dest)}") from None
    except (urllib.error.URLError, OSError, TimeoutError) as e:
        reason = getattr(e, "reason", e)
        raise CaptureError(f"download of {url} failed: {reason}; {_by_hand(dest)}") from None
    if total is not None and part.stat().st_size != total:
        raise CaptureError(
            f"download of {url} was cut short ({part.stat().st_size} of {total} bytes); run again to resume"
        )
    if sha256 is not None:
        got = sha256_of(part)
        if got != sha256.lower():
            part.unlink()
            raise CaptureError(f"download of {url} is corrupt: sha256 {got}, expected {sha256}; deleted, run again")
    os.replace(part, dest)
    return dest


def _by_hand(dest: Path) -> str:
    return f"no network? download that file by other means and put it at {dest}, then run again"


def _extract_onnx(archive: Path) -> Path:
    """The ``.onnx`` member of a zip archive, extracted beside it (atomically) as ``<archive stem>.onnx``."""
    out = archive.with_suffix(".onnx")
    if out.exists():
        return out
    try:
        with zipfile.ZipFile(archive) as z:
            members = [m for m in z.namelist() if m.endswith(".onnx")]
            if not members:
                raise CaptureError(f"{archive}: the archive holds no .onnx file")
            tmp = out.with_name(out.name + ".part")
            with z.open(members[0]) as src, open(tmp, "wb") as dst:
                for block in iter(lambda: src.read(1 << 20), b""):
                    dst.write(block)
    except zipfile.BadZipFile:
        raise CaptureError(f"{archive}: not a zip archive; delete it and run again") from None
    os.replace(tmp, out)
    return out


def fetch(name: str, *, progress: Callable[[int, int | None], None] | None = None, cache: Path | None = None) -> Path:
    """The local ``.onnx`` file of registry model ``name``, downloading and verifying it on first use."""
    entry = REGISTRY.get(name)
    if entry is None:
        raise CaptureError(f"unknown model name {name!r}; known: {', '.join(REGISTRY)} (or pass an .onnx path)")
    folder = cache or cache_dir()
    dest = folder / entry.url.rsplit("/", 1)[-1]
    record = dest.with_name(dest.name + ".sha256")
    if not dest.exists():
        download(entry.url, dest, sha256=entry.sha256, progress=progress)
        if entry.sha256 is None:
            record.write_text(sha256_of(dest) + "\n")
    expected = entry.sha256 or (record.read_text().strip() if record.exists() else None)
    if expected is not None and sha256_of(dest) != expected:
        raise CaptureError(f"cached model {dest} does not match its sha256 {expected}; delete it and run again")
    return _extract_onnx(dest) if dest.suffix == ".zip" else dest
