"""The `bvh` package's exception: what went wrong, where (file:line:column) and what was expected."""

from __future__ import annotations


class BVHError(Exception):
    """A BVH file or skeleton that cannot be read or used.

    ``str(error)`` is one line: ``path:line:column: message``, with the location parts present when known.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None, column: int | None = None):
        self.message = message
        self.path = path
        self.line = line
        self.column = column
        super().__init__(self._format())

    def _format(self) -> str:
        where = [str(p) for p in (self.path, self.line, self.column) if p is not None]
        return f"{':'.join(where)}: {self.message}" if where else self.message

    def with_path(self, path: str) -> BVHError:
        """The same error, located in ``path``."""
        return BVHError(self.message, path=path, line=self.line, column=self.column)
