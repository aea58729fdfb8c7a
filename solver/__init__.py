"""solver package."""

from .errors import SolverError as SolverError
