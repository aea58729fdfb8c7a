"""The `capture` package's exception."""

from __future__ import annotations


class CaptureError(Exception):
    """Bad keypoint files, camera files, videos or pose models. The message is one line: where (``file:line``
    for text files), what was found, and what is valid or how to fix it."""
