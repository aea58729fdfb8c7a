"""The `synthetic` package's exception."""

from __future__ import annotations


class SyntheticError(Exception):
    """Bad options for a synthetic capture (unknown motion, a camera that sees nothing, an unmappable skeleton)."""
