"""The lens options of `monocap fit` and `monocap video` (issue 26.7): ``--fov`` is across the image's long side
(as the fallback "60 degrees across the long side" is), ``--fov-h`` / ``--fov-v`` across the width / height,
``--focal-35mm`` the 35 mm-equivalent focal length (diagonal definition); each becomes a focal length in pixels
before the solver is called."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import synthetic
from monocap.errors import MonocapError
from monocap.options import FILM_DIAGONAL_MM, Lens, check_camera_choice

PORTRAIT = (480, 640)  # width, height


def test_the_film_diagonal():
    assert abs(FILM_DIAGONAL_MM - 43.2666) < 1e-4


@pytest.mark.parametrize(
    ("lens", "size", "focal"),
    [
        # the portrait clip: --fov 60 is now the fallback's 1663 px, not the 942 px of a horizontal 60
        (Lens(fov_deg=60.0), (1088, 1920), 960.0 / math.tan(math.radians(30.0))),
        (Lens(fov_deg=60.0), (1920, 1088), 960.0 / math.tan(math.radians(30.0))),
        (Lens(fov_h_deg=60.0), (1088, 1920), 544.0 / math.tan(math.radians(30.0))),
        (Lens(fov_v_deg=60.0), (1920, 1088), 544.0 / math.tan(math.radians(30.0))),
        (Lens(fov_h_deg=90.0), (1000, 10), 500.0),
        # 35 mm equivalent: a 43.27 mm lens sees the frame's diagonal as a 36x24 mm frame sees 43.27 mm: f = diagonal
        (Lens(focal_35mm=FILM_DIAGONAL_MM), (1920, 1080), math.hypot(1920, 1080)),
        (Lens(focal_35mm=26.0), (4000, 3000), 26.0 * 5000.0 / FILM_DIAGONAL_MM),
        (Lens(focal_px=1234.5), (640, 480), 1234.5),
        (Lens(), (640, 480), None),
    ],
)
def test_focal_in_pixels(lens, size, focal):
    got = lens.focal_for(*size)
    assert got == (None if focal is None else pytest.approx(focal, rel=1e-12))


def test_a_35mm_equivalent_gives_the_same_diagonal_field_of_view_as_on_film():
    f35 = 28.0
    width, height = 4032, 3024
    f = Lens(focal_35mm=f35).focal_for(width, height)
    on_film = 2 * math.atan(FILM_DIAGONAL_MM / 2 / f35)
    in_image = 2 * math.atan(math.hypot(width, height) / 2 / f)
    assert in_image == pytest.approx(on_film, rel=1e-12)


@pytest.mark.parametrize(
    ("camera", "lens", "needle"),
    [
        (None, Lens(fov_deg=50, fov_h_deg=40), "--fov and --fov-h are mutually exclusive"),
        (Path("c.json"), Lens(focal_35mm=26), "--camera and --focal-35mm are mutually exclusive"),
        (None, Lens(fov_v_deg=0.5), "--fov-v 0.5: expected the field of view across the image's height"),
        (None, Lens(fov_deg=180), "across the image's long side"),
        (None, Lens(focal_35mm=0.0), "--focal-35mm 0"),
    ],
)
def test_bad_lens_options(camera, lens, needle):
    with pytest.raises(MonocapError) as err:
        check_camera_choice(camera, lens)
    assert needle in str(err.value) and "\n" not in str(err.value)


@pytest.fixture(scope="module")
def portrait_keypoints(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("portrait")
    motion = synthetic.builtin_motion("walk", duration=0.5, fps=30.0)
    cap = synthetic.make_capture(
        motion, placement=synthetic.CameraPlacement(width=PORTRAIT[0], height=PORTRAIT[1]), name="walk"
    )
    synthetic.write_capture(cap, out, video=False)
    return out / "keypoints.csv"


@pytest.mark.parametrize(
    ("args", "focal"),
    [
        (("--fov", "60"), 320.0 / math.tan(math.radians(30.0))),  # across the long side: the height, 640 px
        (("--focal-35mm", "26"), 26.0 * 800.0 / FILM_DIAGONAL_MM),  # the diagonal of 480x640 is 800 px
    ],
)
def test_fit_uses_the_lens_as_pixels(cli, portrait_keypoints, tmp_path, args, focal):
    out = tmp_path / "r.bvh"
    code, stdout, err = cli("fit", portrait_keypoints, "-o", out, *args)
    assert code == 0, err
    side = json.loads(out.with_name("r.fit.json").read_text())
    assert side["focal_estimated"] is False
    assert side["focal_px"] == pytest.approx(focal, rel=1e-9)
    assert side["camera"]["fx"] == pytest.approx(focal, rel=1e-9)
    assert f"focal {focal:.1f} px (given)" in stdout
