"""`monocap batch` before any Ray: its options are video's and fit's; files, folders, globs and manifests become
clips told apart by content; outputs mirror the inputs' names; clashes, the folder rule and ``--resume``'s idea of
complete; temporary files of a dead attempt. Everything here is checked before a worker starts, so no test here
starts Ray (an error in the plan is a one-line error and writes nothing)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from monocap.batch import find_sources, plan_batch
from monocap.batch.inputs import sniff
from monocap.batch.plan import clip_outputs, is_complete, remove_partial
from monocap.errors import MonocapError

LONG_CSV = "frame,keypoint,x,y,score\n0,nose,10,10,1\n"
WIDE_CSV = "frame,nose_x,nose_y\n0,10,10\n"
MP4_HEAD = b"\x00\x00\x00\x18ftypmp42" + bytes(16)  # an ISO BMFF file's first box


def _commands():
    import typer.main

    from monocap.cli import _register, app

    _register()
    group = typer.main.get_command(app)
    return {name: group.commands[name] for name in ("video", "fit", "batch")}


def _one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("monocap: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_batch_takes_every_option_of_video_and_fit_as_declared_there() -> None:
    """Same names, defaults and help (one declaration: the batch's signature is built from theirs), except the
    input, -o and the options that name one file there (flags here) or mean another thing (--force), and video's
    --people (a folder of files per clip: not a batch option)."""
    commands = _commands()
    batch = {p.name: p for p in commands["batch"].params}
    assert "people" not in batch
    own = {"input", "keypoints", "output", "keypoints_out", "preview", "force", "people"}
    checked = set()
    for name in ("video", "fit"):
        for param in commands[name].params:
            if param.name in own or param.name == "help":
                continue
            twin = batch[param.name]
            assert (twin.opts, twin.secondary_opts, twin.default, twin.help) == (
                param.opts,
                param.secondary_opts,
                param.default,
                param.help,
            ), param.name
            checked.add(param.name)
    assert len(checked) == 27  # video's 23 (model ... contacts, body options), fit's --fps --size --layout --slow-error
    for name in ("keypoints_out", "preview", "force", "resume"):
        assert batch[name].is_flag, name
    assert batch["address"].opts == ["--address"] and batch["workers"].opts == ["--workers"]


def test_kinds_are_told_apart_by_content(tmp_path: Path) -> None:
    (tmp_path / "clip").write_bytes(MP4_HEAD)
    (tmp_path / "long.txt").write_text(LONG_CSV)
    (tmp_path / "wide.dat").write_text(WIDE_CSV)
    (tmp_path / "frame.json").write_text('{"people": []}')
    (tmp_path / "m.txt").write_text("input,output,fov\na.mp4,,60\n")
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    (tmp_path / "noise.csv").write_bytes(bytes(range(256)))
    kinds = {p.name: sniff(p) for p in sorted(tmp_path.iterdir())}
    assert kinds == {
        "clip": "video",
        "long.txt": "keypoints",
        "wide.dat": "keypoints",
        "frame.json": "keypoints",
        "m.txt": "manifest",
        "notes.csv": "text",
        "noise.csv": "binary",
    }


def _tree(root: Path) -> None:
    """A shoot: videos at two depths, a keypoint CSV with its sidecar, an OpenPose folder, other files."""
    (root / "day1" / "pose").mkdir(parents=True)
    (root / "day2").mkdir()
    (root / "day1" / "take1.mp4").write_bytes(b"not really a video: a corrupt take is still a take")
    (root / "day1" / "take2.MOV").write_bytes(MP4_HEAD)
    (root / "day1" / "unnamed").write_bytes(MP4_HEAD)  # a video without a suffix, by its signature
    (root / "day1" / "pose" / "f_000000000000_keypoints.json").write_text('{"people": []}')
    (root / "day2" / "run.csv").write_text(LONG_CSV)
    (root / "day2" / "run.json").write_text('{"fps": 30, "width": 640, "height": 480}')  # its sidecar: not a clip
    (root / "day2" / "camera.json").write_text("{}")
    (root / "day2" / "notes.txt").write_text("who was where")
    (root / "day2" / "table.csv").write_text("a,b\n1,2\n")
    (root / "day2" / ".hidden.mp4").write_bytes(MP4_HEAD)


def test_a_folder_stands_for_the_clips_inside_it(tmp_path: Path) -> None:
    _tree(tmp_path / "shoot")
    (tmp_path / "shoot" / "out").mkdir()
    (tmp_path / "shoot" / "out" / "old.mp4").write_bytes(MP4_HEAD)  # inside the output folder: never searched
    found = find_sources([str(tmp_path / "shoot")], exclude=tmp_path / "shoot" / "out")
    got = [(s.path.relative_to(tmp_path / "shoot").as_posix(), s.kind) for s in found]
    assert got == [
        ("day1/pose", "keypoints"),
        ("day1/take1.mp4", "video"),
        ("day1/take2.MOV", "video"),
        ("day1/unnamed", "video"),
        ("day2/run.csv", "keypoints"),
    ]


def _plan(tmp_path: Path, arguments: list[str], outdir: Path, **flags):
    def make(source, bvh_path):
        from monocap.fit_job import FitJob
        from monocap.video_job import VideoJob

        if source.kind == "keypoints":
            return FitJob(input=source.path, output=bvh_path, fps=30.0, size="640x480")
        return VideoJob(input=source.path, output=bvh_path, model="markers")

    return plan_batch(find_sources(arguments, exclude=outdir), outdir, make, **flags)


def test_outputs_mirror_the_inputs_names_below_their_common_folder(tmp_path: Path) -> None:
    _tree(tmp_path / "shoot")
    out = tmp_path / "result"
    plan = _plan(tmp_path, [str(tmp_path / "shoot")], out, keypoints=True, preview=True)
    assert [c.output for c in plan.clips] == [
        "day1/pose.bvh",
        "day1/take1.bvh",
        "day1/take2.bvh",
        "day1/unnamed.bvh",
        "day2/run.bvh",
    ]
    take1 = plan.clips[1]
    assert [p.relative_to(out).as_posix() for p in take1.outputs] == [
        "day1/take1.bvh",
        "day1/take1.fit.json",
        "day1/take1.actor.json",
        "day1/take1.keypoints.csv",
        "day1/take1.keypoints.json",
        "day1/take1.preview.mp4",
    ]
    assert len(plan.clips[4].outputs) == 3  # a keypoint file's fit: BVH, sidecar, actor profile
    # a glob over two folders: the common folder is their parent
    plan = _plan(tmp_path, [str(tmp_path / "shoot" / "**" / "run.csv"), str(tmp_path / "shoot/day1/take2.MOV")], out)
    assert [c.output for c in plan.clips] == ["day2/run.bvh", "day1/take2.bvh"]
    assert plan.clips[0].input == str(tmp_path / "shoot/day2/run.csv")  # outside the current folder: absolute


def test_a_pattern_or_path_that_names_nothing_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(MonocapError, match="no file or folder matches this pattern"):
        find_sources([str(tmp_path / "*.mp4")], exclude=tmp_path / "out")
    with pytest.raises(MonocapError, match="no such file or folder"):
        find_sources([str(tmp_path / "take.mp4")], exclude=tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MonocapError, match="no clip found"):
        find_sources([str(tmp_path / "empty")], exclude=tmp_path / "out")


def test_two_clips_on_one_output_are_refused_naming_both(cli, tmp_path: Path) -> None:
    (tmp_path / "a.mp4").write_bytes(MP4_HEAD)
    (tmp_path / "a.csv").write_text(LONG_CSV)
    code, _, err = cli("batch", tmp_path / "a.mp4", tmp_path / "a.csv", "-o", tmp_path / "out")
    _one_line_error(code, err, "a.bvh", "a.mp4 and ", "a.csv would both write this file")
    assert not (tmp_path / "out").exists()


def test_a_manifest_gives_each_row_its_options_read_as_the_command_line_reads_them(cli, tmp_path: Path) -> None:
    from monocap.commands.batch import _job_maker

    (tmp_path / "takes").mkdir()
    (tmp_path / "takes" / "a.mp4").write_bytes(MP4_HEAD)
    (tmp_path / "takes" / "b.mp4").write_bytes(MP4_HEAD)
    (tmp_path / "takes" / "cam.json").write_text("{}")
    (tmp_path / "takes" / "pose.csv").write_text(LONG_CSV)
    manifest = tmp_path / "takes" / "list.csv"
    manifest.write_text(
        "input,output,camera,--focal-35mm,contacts,step,fps,size\n"
        "a.mp4,first/a.bvh,cam.json,,false,2,,\n"
        "b.mp4,,,26,,,,\n"
        "\n"
        "pose.csv,,,,,,25,320x240\n"
    )
    sources = find_sources([str(manifest)], exclude=tmp_path / "out")
    assert [(s.kind, s.origin.rsplit(":", 1)[1]) for s in sources] == [
        ("video", "2"),
        ("video", "3"),
        ("keypoints", "5"),
    ]
    ctx = _batch_context()
    values = {p.name: p.default for p in ctx.command.params if p.name not in ("inputs", "outdir")}
    values.update(smooth=2.0, model="markers")  # the command line's, for every row that does not say otherwise
    plan = plan_batch(sources, tmp_path / "out", _job_maker(values, True, True, ctx), keypoints=True, preview=True)
    a, b, pose = (c.job for c in plan.clips)
    for clip in plan.clips[:2]:  # the files the job writes are those the plan checks and resumes by
        assert (clip.job.keypoints_out, clip.job.preview) == (clip.outputs[3], clip.outputs[5])
    assert plan.clips[0].output == "first/a.bvh" and plan.clips[1].output == "b.bvh"
    assert a.setup.camera == tmp_path / "takes" / "cam.json" and a.setup.contacts is False and a.step == 2
    assert a.setup.smooth == 2.0 and a.model == "markers" and a.threads == 1
    assert b.setup.focal_35mm == 26.0 and b.setup.camera is None and b.setup.contacts is True and b.step == 1
    assert (pose.fps, pose.size, pose.input) == (25.0, "320x240", tmp_path / "takes" / "pose.csv")


def _batch_context():
    import typer

    command = _commands()["batch"]
    return typer.Context(command)


@pytest.mark.parametrize(
    ("row", "needles"),
    [
        ("a.mp4,,fvo=60", ["list.csv:2: unknown column 'fvo'", "valid: input, output,", "focal_35mm"]),
        ("a.mp4,,abc", ["list.csv:2: column fov:", "valid number"]),
        ("a.mp4,../../x.bvh,", ["list.csv:2: output '../../x.bvh'", "inside it"]),
        (",,60", ["list.csv:2: no input"]),
        ("missing.mp4,,", ["list.csv:2: missing.mp4: no such file or folder"]),
        ("a.mp4,,500", ["list.csv:2: --fov 500"]),
    ],
)
def test_a_bad_manifest_row_is_a_one_line_error_naming_its_line(cli, tmp_path: Path, row: str, needles) -> None:
    (tmp_path / "a.mp4").write_bytes(MP4_HEAD)
    header = "input,output,fvo" if "fvo" in row else "input,output,fov"
    (tmp_path / "list.csv").write_text(f"{header}\n{row.replace('fvo=', '')}\n")
    code, _, err = cli("batch", tmp_path / "list.csv", "-o", tmp_path / "out")
    _one_line_error(code, err, *needles)
    assert not (tmp_path / "out").exists()


def test_the_output_folder_follows_the_rule_of_folder_commands(cli, tmp_path: Path) -> None:
    (tmp_path / "a.mp4").write_bytes(MP4_HEAD)
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("the user's")
    code, _, err = cli("batch", tmp_path / "a.mp4", "-o", out)
    _one_line_error(code, err, "mine.txt", "monocap batch did not write")
    (out / "mine.txt").unlink()
    (out / "summary.json").write_text("{}")
    (out / "a.bvh").write_text("an earlier batch's")
    code, _, err = cli("batch", tmp_path / "a.mp4", "-o", out)
    _one_line_error(code, err, "earlier monocap batch", "--resume", "--force")
    code, _, err = cli("batch", tmp_path / "a.mp4", "-o", out, "--resume", "--force")
    _one_line_error(code, err, "--resume and --force are mutually exclusive")
    code, _, err = cli("batch", tmp_path, "-o", tmp_path)
    _one_line_error(code, err, "did not write")  # the inputs' own folder holds the user's files


def test_an_output_that_is_an_input_is_refused(cli, tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    (tmp_path / "a.mp4").write_bytes(MP4_HEAD)
    (tmp_path / "out" / "b.fit.json").write_text(LONG_CSV)  # a keypoint file where b.mp4's sidecar will go
    (tmp_path / "b.mp4").write_bytes(MP4_HEAD)
    (tmp_path / "list.csv").write_text("input,output\na.mp4,b.bvh\nout/b.fit.json,x.bvh\n")
    code, _, err = cli("batch", tmp_path / "list.csv", "-o", tmp_path / "out")
    _one_line_error(code, err, "would overwrite this input")


def test_resume_skips_exactly_the_clips_whose_every_output_is_complete(tmp_path: Path) -> None:
    for name in ("a", "b", "c"):
        (tmp_path / "in" / name).mkdir(parents=True)
        (tmp_path / "in" / name / "clip.mp4").write_bytes(MP4_HEAD)
    out = tmp_path / "out"
    plan = _plan(tmp_path, [str(tmp_path / "in")], out, keypoints=True)
    for clip in plan.clips:
        for path in clip.outputs:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"frames": 3, "rmse_px": 0.5}) if path.name.endswith(".fit.json") else "x")
    (out / "summary.json").write_text("{}")
    plan.clips[1].outputs[2].unlink()  # b: its keypoints missing
    plan.clips[2].outputs[1].write_text('{"frames"')  # c: its sidecar unreadable
    again = _plan(tmp_path, [str(tmp_path / "in")], out, keypoints=True, resume=True)
    assert [c.output for c, _ in again.skipped] == ["a/clip.bvh"]
    assert [c.output for c in again.to_run] == ["b/clip.bvh", "c/clip.bvh"]
    assert again.skipped[0][1]["rmse_px"] == 0.5
    assert is_complete(again.clips[0]) is not None and is_complete(again.clips[1]) is None
    forced = _plan(tmp_path, [str(tmp_path / "in")], out, keypoints=True, force=True)
    assert len(forced.to_run) == 3 and not forced.skipped


def test_a_dead_attempts_temporary_files_are_removed_and_no_other(tmp_path: Path) -> None:
    """`outputs.atomic_output` names a temporary file ``.STEM.XXXXXXXX.SUFFIX``; the clip ``take`` must not take
    ``take.x``'s (nor anything else)."""
    from monocap.outputs import atomic_output
    from monocap.video_job import VideoJob

    take = tmp_path / "take.bvh"
    clip = _clip_for(
        VideoJob(input=tmp_path / "take.mp4", output=take), clip_outputs(take, keypoints=True, preview=False)
    )
    left, open_managers = [], []  # kept referenced: a collected manager would remove its file
    for path in clip.outputs:  # an attempt killed while writing: its temporary files stay behind
        open_managers.append(atomic_output(path))
        left.append(Path(open_managers[-1].__enter__()))
    open_managers.append(atomic_output(tmp_path / "take.x.bvh"))
    others = [
        Path(open_managers[-1].__enter__()),
        tmp_path / ".take.bvh.bak",
        tmp_path / "take.bvh.part",
        tmp_path / "notes",
    ]
    for path in others[1:]:
        path.write_text("keep")
    assert all(p.exists() for p in left) and len(left) == 5
    assert sorted(remove_partial(clip)) == sorted(left)
    assert not any(p.exists() for p in left) and all(p.exists() for p in others)


def _clip_for(job, outputs):
    from monocap.batch import Clip

    return Clip(0, str(job.input), str(job.input), "video", job, job.output.name, tuple(outputs))


def test_exit_code_says_whether_all_succeeded() -> None:
    from monocap.batch import BatchOutcome

    def outcome(failed: int, user: int) -> int:
        return BatchOutcome(
            done=3, failed=failed, user_failed=user, skipped=1, frames=9, seconds=1.0, rows=()
        ).exit_code

    assert (outcome(0, 0), outcome(2, 2), outcome(2, 1)) == (0, 2, 1)
