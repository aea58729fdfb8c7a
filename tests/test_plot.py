"""`monocap plot`: the curves are the file's flexion angles / positions, and the PNG has the asked size."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import bvh
from monocap.angles import flexion_angles, main_child, resolve_joint
from monocap.commands.plot import make_figure
from monocap.errors import MonocapError

FRAMES = 25


def bent(knee_deg: np.ndarray, elbow_deg: np.ndarray, root_z: float = 0.0) -> bvh.Motion:
    """The default T-pose with the left knee bent about X and the right elbow about Y by the given angles."""
    sk = bvh.default_skeleton()
    values = np.zeros((len(knee_deg), sk.num_channels))
    values[:, sk.position_columns[0]] = (0.0, 0.93, root_z)
    knee = dict(zip(sk.rotation_order(sk.index("LeftLeg")), sk.rotation_columns[sk.index("LeftLeg")], strict=True))
    elbow = dict(
        zip(sk.rotation_order(sk.index("RightForeArm")), sk.rotation_columns[sk.index("RightForeArm")], strict=True)
    )
    values[:, knee["X"]] = knee_deg
    values[:, elbow["Y"]] = elbow_deg
    return bvh.Motion(sk, 1 / 30, values)


@pytest.fixture(scope="module")
def two_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plot")
    t = np.linspace(0, 1, FRAMES)
    a = bent(70 * np.sin(np.pi * t) ** 2, -40 * t)
    b = bent(10 + 50 * t, 25 * np.cos(3 * t), root_z=0.5)
    bvh.dump(a, folder / "take1.bvh")
    bvh.dump(b, folder / "take2.bvh")
    return folder, a, b


def test_flexion_of_a_known_bend_is_the_bend():
    knee = np.array([0.0, 15.0, 90.0, 135.0, -30.0])
    elbow = np.array([5.0, -60.0, 0.0, 120.0, 45.0])
    ang = flexion_angles(bent(knee, elbow), ["LeftLeg", "RightForeArm", "RightLeg"])
    np.testing.assert_allclose(ang[:, 0], np.abs(knee), atol=1e-6)
    np.testing.assert_allclose(ang[:, 1], np.abs(elbow), atol=1e-6)
    np.testing.assert_allclose(ang[:, 2], 0.0, atol=1e-6)


def test_main_chain_child_and_anatomical_names():
    sk = bvh.default_skeleton()
    assert sk.names[main_child(sk, sk.index("Spine1"))] == "Neck"
    assert sk.names[main_child(sk, sk.index("Hips"))] == "Spine"
    assert main_child(sk, sk.index("Head")) is None
    m = bvh.default_motion()
    assert [resolve_joint(m, n) for n in ("LeftKnee", "right_elbow", "LeftHip", "Head")] == [
        "LeftLeg",
        "RightForeArm",
        "LeftUpLeg",
        "Head",
    ]
    with pytest.raises(MonocapError, match="no joint named 'Tail'"):
        resolve_joint(m, "Tail")
    with pytest.raises(MonocapError, match="root"):
        flexion_angles(m, ["Hips"])


def _independent_flexion(motion: bvh.Motion, parent: str, joint: str, child: str) -> np.ndarray:
    sk = motion.skeleton
    x = motion.world_positions()
    a, b, c = (x[:, sk.index(n)] for n in (parent, joint, child))
    u, v = a - b, c - b  # the included angle at the joint is between u and v; flexion = 180 - it
    inc = np.degrees(np.arccos(np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)))
    return 180.0 - inc


def test_the_plotted_angle_curves_are_the_files_angles(two_files):
    _, a, b = two_files
    fig = make_figure([a, b], ["take1.bvh", "take2.bvh"], ["LeftKnee", "RightElbow"], "angles", (800, 600))
    knee_ax, elbow_ax = fig.axes[:2]
    lines = knee_ax.get_lines()
    assert [ln.get_label() for ln in lines] == ["take1.bvh", "take2.bvh"]
    for line, motion in zip(lines, (a, b), strict=True):
        np.testing.assert_allclose(line.get_xdata(), np.arange(FRAMES) / 30)
        expected = _independent_flexion(motion, "LeftUpLeg", "LeftLeg", "LeftFoot")
        np.testing.assert_allclose(line.get_ydata(), expected, atol=1e-6)
    for line, motion in zip(elbow_ax.get_lines(), (a, b), strict=True):
        expected = _independent_flexion(motion, "RightArm", "RightForeArm", "RightHand")
        np.testing.assert_allclose(line.get_ydata(), expected, atol=1e-6)


def test_the_plotted_position_curves_are_the_files_positions(two_files):
    _, a, b = two_files
    fig = make_figure([a, b], ["a", "b"], ["LeftFoot"], "positions", (900, 300))
    assert len(fig.axes) == 3
    j = a.skeleton.index("LeftFoot")
    for axis, ax in enumerate(fig.axes):
        for line, motion in zip(ax.get_lines(), (a, b), strict=True):
            np.testing.assert_allclose(line.get_ydata(), motion.world_positions()[:, j, axis])


@pytest.mark.parametrize("size", [(640, 480), (1001, 333)])
def test_cli_writes_a_png_of_the_asked_size(cli, two_files, tmp_path, size):
    folder, _, _ = two_files
    out = tmp_path / "plot.png"
    code, stdout, err = cli(
        "plot",
        folder / "take1.bvh",
        folder / "take2.bvh",
        "--joints",
        "LeftKnee,RightKnee",
        "-o",
        out,
        "--size",
        f"{size[0]}x{size[1]}",
    )
    assert code == 0, err
    assert str(out) in stdout
    image = cv2.imread(str(out))
    assert image.shape == (size[1], size[0], 3)
    assert image.std() > 10  # something is drawn


def test_cli_positions_default_size(cli, two_files, tmp_path):
    folder, _, _ = two_files
    out = tmp_path / "pos.png"
    code, _, err = cli("plot", folder / "take1.bvh", "--positions", "--joints", "Head", "-o", out)
    assert code == 0, err
    assert cv2.imread(str(out)).shape == (800, 1200, 3)


def test_cli_errors_are_one_line_and_write_nothing(cli, two_files, tmp_path):
    folder, _, _ = two_files
    out = tmp_path / "x.png"
    for args, needle in [
        (("--joints", "Tail"), "no joint named 'Tail'"),
        (("--joints", "LeftKnee", "--size", "big"), "--size"),
        (("--joints", "LeftKnee", "--angles"), "No such option: --angles"),  # angles are the default
    ]:
        code, _, err = cli("plot", folder / "take1.bvh", *args, "-o", out)
        assert code == 2 and needle in err and err.count("\n") == 1
    code, _, err = cli("plot", folder / "take1.bvh", "--joints", "LeftKnee", "-o", tmp_path / "x.jpg")
    assert code == 2 and ".png" in err
    assert list(tmp_path.iterdir()) == []


def _stance_file(folder, planted) -> object:
    import json

    path = folder / "take1.fit.json"
    path.write_text(json.dumps({"rmse_px": 1.0, "planted": planted}))
    return path


def test_stance_phases_are_shaded_at_the_planted_frames(two_files, tmp_path):
    """`--stance`: each side's planted runs (heel and toe merged) shaded in every panel, the left foot in the upper
    half and the right in the lower, from the first frame of a run to the end of its last (frames of 1/30 s)."""
    from monocap.commands.plot import read_stance

    _, a, _ = two_files
    path = _stance_file(tmp_path, {"left_heel": [[2, 5]], "left_big_toe": [[4, 9]], "right_ankle": [[12, 20]]})
    stance = read_stance(path)
    assert stance == {"left": [(2, 5), (4, 9)], "right": [(12, 20)]}
    fig = make_figure([a], ["take1.bvh"], ["LeftKnee", "RightKnee"], "angles", (800, 600), stance)
    for ax in fig.axes[:2]:
        spans = sorted(
            (round(p.get_x() * 30, 6), round((p.get_x() + p.get_width()) * 30, 6), round(p.get_y(), 6))
            for p in ax.patches
        )
        # axvspan's y is in axes coordinates: 0.5 for the upper half (left foot), 0 for the lower (right foot)
        assert spans == [(2, 6, 0.5), (4, 10, 0.5), (12, 21, 0.0)]
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "left foot planted" in labels and "right foot planted" in labels


def test_stance_file_errors_are_one_line(cli, two_files, tmp_path):
    folder, _, _ = two_files
    bad_json = tmp_path / "bad.fit.json"
    bad_json.write_text("{not json")
    foreign = _stance_file(tmp_path, {"tail": [[1, 2]]})
    for stance, needle in [
        (tmp_path / "none.fit.json", "no such file"),
        (bad_json, "not a readable JSON file"),
        (foreign, "planted entry 'tail'"),
    ]:
        out = tmp_path / "x.png"
        code, _, err = cli("plot", folder / "take1.bvh", "--joints", "LeftKnee", "--stance", stance, "-o", out)
        assert code == 2 and needle in err and err.count("\n") == 1, err
        assert not out.exists()


def test_cli_creates_the_folder_and_overwrites_only_with_force(cli, two_files, tmp_path):
    folder, _, _ = two_files
    out = tmp_path / "plots" / "new" / "knee.png"
    code, _, err = cli("plot", folder / "take1.bvh", "--joints", "LeftKnee", "-o", out)
    assert code == 0, err
    first = out.read_bytes()
    code, _, err = cli("plot", folder / "take2.bvh", "--joints", "LeftKnee", "-o", out)
    assert code == 2 and "exists already; pass --force" in err and err.count("\n") == 1
    assert out.read_bytes() == first
    code, _, err = cli("plot", folder / "take2.bvh", "--joints", "LeftKnee", "-o", out, "--force")
    assert code == 0, err
    assert out.read_bytes() != first
