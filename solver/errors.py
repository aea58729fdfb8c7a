"""The `solver` package's exception."""

from __future__ import annotations


class SolverError(Exception):
    """A fit that cannot be set up from its inputs (unmappable skeleton, no usable keypoints, bad options)."""
