"""Every command's help and usage errors, as a new user reads them (issue 26.5): ``-h`` everywhere, usage lines in
capitals (no typer ``{input}`` or ``<list[Path]>``), whole summaries in ``monocap --help``, ``-o/--output`` and
``--force`` on every command that writes, and usage errors that point to the command's own help."""

from __future__ import annotations

import re

import pytest

COMMANDS = ("demo", "video", "fit", "detect", "synth", "eval", "plot", "view", "info", "export")
WRITES = ("demo", "video", "fit", "detect", "synth", "plot", "export")
USAGE = {
    "video": "Usage: monocap video [OPTIONS] VIDEO",
    "fit": "Usage: monocap fit [OPTIONS] KEYPOINTS",
    "detect": "Usage: monocap detect [OPTIONS] VIDEO",
    "synth": "Usage: monocap synth [OPTIONS] [FILE.bvh]",
    "eval": "Usage: monocap eval [OPTIONS] RESULT.bvh TRUTH.bvh",
    "plot": "Usage: monocap plot [OPTIONS] FILE.bvh...",
    "view": "Usage: monocap view [OPTIONS] FILE.bvh...",
    "info": "Usage: monocap info [OPTIONS] FILE.bvh",
    "export": "Usage: monocap export [OPTIONS] FILE.bvh",
    "demo": "Usage: monocap demo [OPTIONS]",
}


@pytest.mark.parametrize("command", COMMANDS)
def test_dash_h_is_help_and_the_usage_line_reads(cli, command):
    code, long_help, _ = cli(command, "--help")
    assert code == 0
    code, short_help, err = cli(command, "-h")
    assert code == 0 and err == "" and short_help == long_help
    assert long_help.splitlines()[0] == USAGE[command]
    assert "{" not in long_help and "<list[" not in long_help
    if command in WRITES:
        assert "--force" in long_help
    if command in WRITES and command != "export":  # export's outputs are --positions and --angles
        assert "-o, --output" in long_help


def test_root_help_gives_each_command_its_whole_summary(cli):
    from monocap.cli import _register, app

    _register()
    code, out, _ = cli("-h")
    commands = out.split("Commands:")[1]
    assert code == 0 and "..." not in commands
    text = " ".join(commands.split())
    for info in app.registered_commands:
        first = " ".join(info.callback.__doc__.split("\n\n")[0].split())
        first = first[: first.find(". ") + 1] if ". " in first else first
        assert f"{info.name} {first}" in text, info.name


@pytest.mark.parametrize(
    ("args", "where"),
    [
        (("fit", "--bogus"), "see monocap fit --help"),
        (("video", "clip.mp4"), "see monocap video --help"),  # -o missing
        (("eval", "a.bvh"), "see monocap eval --help"),
        (("nosuchcommand",), "see monocap --help"),
    ],
)
def test_usage_errors_point_to_the_commands_own_help(cli, args, where):
    code, _, err = cli(*args)
    assert code == 2 and err.startswith("monocap: error: ") and err.count("\n") == 1
    assert err.rstrip().endswith(f"({where})"), err


@pytest.mark.parametrize("command", ["video", "fit"])
def test_lens_options_say_which_side(cli, command):
    code, out, _ = cli(command, "-h")
    text = " ".join(out.split())
    assert code == 0
    assert re.search(r"--fov <float> Field of view in degrees across the image's LONG side", text)
    for flag in ("--fov-h", "--fov-v", "--focal-35mm", "--focal "):
        assert flag in text
    assert "43.27 mm" in text
