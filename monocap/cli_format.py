"""How every command's help reads: usage lines and argument names in capitals (``VIDEO``, ``[FILE]``,
``FILES...``), not typer's ``{input}`` and ``<list[Path]>``; and summaries in ``monocap --help`` given whole (the
first sentence of the command's help), not cut with "...".
"""

from __future__ import annotations

from typing import Any

from typer.core import TyperCommand


def _argument_name(param: Any) -> str:
    name = param.metavar or param.name.upper()
    return f"{name}..." if param.nargs != 1 else name


def _is_argument(param: Any) -> bool:
    return getattr(param, "param_type_name", "") == "argument"


class MonocapCommand(TyperCommand):
    """A typer command whose help shows arguments by their metavar (or their name in capitals)."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if _is_argument(param):
                name = _argument_name(param)
                pieces.append(name if param.required else f"[{name}]")
            else:
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces

    def format_options(self, ctx: Any, formatter: Any) -> None:
        args, opts = [], []
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if _is_argument(param):
                args.append((_argument_name(param), record[1]))
            else:
                opts.append(record)
        if args:
            with formatter.section("Arguments"):
                formatter.write_dl(args)
        if opts:
            with formatter.section("Options"):
                formatter.write_dl(opts)

    def get_short_help_str(self, limit: int = 45) -> str:
        """The first sentence of the help, whole (the command list wraps it)."""
        if self.short_help:
            return self.short_help
        text = " ".join((self.help or "").split("\n\n")[0].split())
        end = text.find(". ")
        return text if end < 0 else text[: end + 1]
