"""The CLI's basics: help, version, and the error mapping."""

from __future__ import annotations

from monocap import __version__


def test_version(cli):
    code, out, _ = cli("--version")
    assert code == 0
    assert out.strip() == f"monocap {__version__}"


def test_help_lists_commands(cli):
    code, out, _ = cli("--help")
    assert code == 0
    for command in ("info", "export"):
        assert command in out


def test_unknown_option_is_one_line_exit_2(cli):
    code, _, err = cli("info", "--no-such-option")
    assert code == 2
    assert err.strip().count("\n") == 0 and err.startswith("monocap: error:")
