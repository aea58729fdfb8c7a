"""The fit preview video: size, frame count, and the drawn skeleton where the fitted points are known."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import read_frames as read_back

from capture import COCO17, Track2D
from monocap.errors import MonocapError
from monocap.preview import write_preview

H, W, FRAMES = 240, 320, 10
PARENTS = (-1, 0, 1)
# Fitted joints in the image (pixels): a vertical bone from (100, 60) to (100, 140), then a horizontal one to x=180.
XY = np.broadcast_to(np.array([[100.0, 60.0], [100.0, 140.0], [180.0, 140.0]]), (FRAMES, 3, 2)).copy()
# World (metres, Y up): head of the chain 1 m up, a joint at 0.5 m, the last 0.4 m forward.
WORLD = np.broadcast_to(np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.5, 0.4]]), (FRAMES, 3, 3)).copy()


def track() -> Track2D:
    xy = np.full((FRAMES, COCO17.num_keypoints, 2), np.nan)
    xy[:, COCO17.index("left_shoulder")] = (250.0, 60.0)
    xy[:, COCO17.index("left_elbow")] = (250.0, 200.0)
    return Track2D(COCO17, xy, np.where(np.isfinite(xy[..., 0]), 1.0, np.nan), 30.0, W, H)


def frames(n: int = FRAMES, h: int = H, w: int = W):
    for _ in range(n):
        yield np.zeros((h, w, 3), np.uint8)


def colour_near(frame: np.ndarray, x: float, y: float, r: int = 1) -> np.ndarray:
    """The brightest BGR pixel within r pixels of (x, y), by channel."""
    xi, yi = round(x), round(y)
    return frame[yi - r : yi + r + 1, xi - r : xi + r + 1].reshape(-1, 3).max(axis=0).astype(int)


def is_red(c) -> bool:
    return c[2] > 150 and c[1] < 90 and c[0] < 90


@pytest.fixture(scope="module")
def preview(tmp_path_factory):
    out = tmp_path_factory.mktemp("preview") / "preview.mp4"
    ticks = []
    n = write_preview(
        frames(), out, fps=30, track=track(), fitted_xy=XY, parents=PARENTS, fitted_world=WORLD, progress=ticks.append
    )
    return out, n, ticks, read_back(out)


def test_size_and_frame_count(preview):
    out, n, ticks, video = preview
    assert n == FRAMES and sum(ticks) == FRAMES and len(video) == FRAMES
    assert video[0].shape == (H, W + H, 3)
    assert [p.name for p in out.parent.iterdir()] == ["preview.mp4"]


def test_the_fitted_skeleton_is_drawn_at_the_fitted_points(preview):
    *_, video = preview
    frame = video[FRAMES // 2]
    for x, y in [(100, 60), (100, 100), (100, 139), (140, 140), (179, 140)]:
        assert is_red(colour_near(frame, x, y)), (x, y, colour_near(frame, x, y))
    for x, y in [(20, 20), (160, 60), (60, 200), (140, 100)]:
        assert colour_near(frame, x, y, r=0).max() < 60, (x, y)


def test_the_detected_keypoints_are_drawn(preview):
    *_, video = preview
    frame = video[0]
    for x, y in [(250, 60), (250, 130), (250, 200)]:  # the two keypoints and the edge between them
        c = colour_near(frame, x, y)
        assert c[1] > 150 and c[2] < 90, (x, y, c)


def test_the_side_view_is_an_orthographic_z_y_projection(preview):
    *_, video = preview
    panel = video[0][:, W:]
    # Mapping stated in monocap.preview: 10% margins, scale from the tallest extent (1 m from the floor to the top
    # joint, deeper than the 0.4 m of z), floor at 90% of the height, columns centred on the frame's mean z.
    scale = 0.8 * H / 1.0
    floor = 0.9 * H
    centre_z = WORLD[0, :, 2].mean()

    def px(z, y):
        return H / 2 + scale * (z - centre_z), floor - scale * y

    for (z0, y0), (z1, y1) in [((0.0, 1.0), (0.0, 0.5)), ((0.0, 0.5), (0.4, 0.5))]:
        for f in (0.1, 0.5, 0.9):
            x, y = px(z0 + f * (z1 - z0), y0 + f * (y1 - y0))
            assert is_red(colour_near(panel, x, y)), (x, y)
    floor_pixel = colour_near(panel, 10, floor)
    assert floor_pixel.min() > 100 and np.ptp(floor_pixel) < 50  # grey floor line
    assert colour_near(panel, 10, floor - 20, r=0).max() < 70  # panel background


def test_planted_joints_are_ringed_in_both_panels(tmp_path):
    """The last joint held planted (a foot contact) in frames 5-9: a yellow ring (radius 6 px) around it in the
    image and in the side view there, and none before."""
    planted = np.zeros((FRAMES, 3), dtype=bool)
    planted[5:, 2] = True
    out = tmp_path / "p.mp4"
    write_preview(
        frames(), out, fps=30, track=track(), fitted_xy=XY, parents=PARENTS, fitted_world=WORLD, planted=planted
    )
    video = read_back(out)
    scale, floor = 0.8 * H, 0.9 * H
    side_x, side_y = W + H / 2 + scale * (0.4 - WORLD[0, :, 2].mean()), floor - scale * 0.5

    def yellow(c) -> bool:
        return c[1] > 150 and c[2] > 150 and c[0] < 110

    for x, y in [(180, 134), (180 + 6, 140), (side_x, side_y + 6)]:  # on the rings, off the bones
        assert yellow(colour_near(video[7], x, y)), (x, y, colour_near(video[7], x, y))
        assert not yellow(colour_near(video[2], x, y)), (x, y)
    with pytest.raises(MonocapError, match="planted"):
        write_preview(
            frames(),
            tmp_path / "q.mp4",
            fps=30,
            track=track(),
            fitted_xy=XY,
            parents=PARENTS,
            fitted_world=WORLD,
            planted=planted[:, :2],
        )


def test_odd_sizes_become_even(tmp_path):
    out = tmp_path / "odd.mp4"
    n = write_preview(
        frames(3, 121, 161), out, fps=25, track=track(), fitted_xy=XY[:3] / 2, parents=PARENTS, fitted_world=WORLD[:3]
    )
    video = read_back(out)
    assert n == 3 and len(video) == 3
    assert video[0].shape[:2] == (122, 161 + 123) and video[0].shape[1] % 2 == 0


def test_interrupt_leaves_no_output(tmp_path):
    def interrupted():
        yield from frames(3)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_preview(
            interrupted(), tmp_path / "p.mp4", fps=30, track=track(), fitted_xy=XY, parents=PARENTS, fitted_world=WORLD
        )
    assert list(tmp_path.iterdir()) == []


def test_bad_shapes_and_empty_video_are_errors(tmp_path):
    with pytest.raises(MonocapError, match="fitted_xy"):
        write_preview(
            frames(2),
            tmp_path / "p.mp4",
            fps=30,
            track=track(),
            fitted_xy=XY[:, :2],
            parents=PARENTS,
            fitted_world=WORLD,
        )
    with pytest.raises(MonocapError, match="no frames"):
        write_preview(
            frames(0), tmp_path / "p.mp4", fps=30, track=track(), fitted_xy=XY, parents=PARENTS, fitted_world=WORLD
        )
    assert list(tmp_path.iterdir()) == []
