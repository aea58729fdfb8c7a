"""synthetic package."""

from .errors import SyntheticError as SyntheticError
