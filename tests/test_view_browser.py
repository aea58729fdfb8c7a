"""The viewer page in a real headless Chromium (selenium): it draws the skeleton where the file says, the joint panel
shows a clicked joint's channels, and two files of different units overlay in two colours with their own toggles.

Expected pixels come from the test's own projection: joint positions from `bvh`'s forward kinematics of the loaded
files, projected with the page's camera matrices (projection and view, read through ``window.monocapViewer``).
Skipped, saying why, when chromium or chromedriver is not installed (CI installs Debian's).
"""

from __future__ import annotations

import io
import re
import shutil
import tempfile
import time

import numpy as np
import pytest
from test_view_motions import all_points_m, moving_motion, zup_cm_copy

import bvh
from monocap import viewer

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
CHROMEDRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="needs chromium and chromedriver (Debian: apt-get install chromium chromium-driver)",
)
FLAGS = [
    *("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking"),
    *("--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1000,800"),
    *("--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--force-device-scale-factor=1"),
]
SHIFT_M = 0.7  # file B stands this far along +X from file A once both are in metres


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """File A (metres, Y up) and file B (the same motion as a Z-up centimetre file, shifted), loaded back."""
    folder = tmp_path_factory.mktemp("view")
    a = moving_motion()
    bvh.dump(a, folder / "a.bvh")
    bvh.dump(zup_cm_copy(a, SHIFT_M), folder / "b_zup_cm.bvh")
    return bvh.load(folder / "a.bvh"), bvh.load(folder / "b_zup_cm.bvh")


@pytest.fixture(scope="module")
def url(files):
    packed = [viewer.pack_motion("a.bvh", files[0]), viewer.pack_motion("b_zup_cm.bvh", files[1])]
    address, stop = viewer.serve_in_background(packed, port=0)
    yield address
    stop()


@pytest.fixture(scope="module")
def driver():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in FLAGS:
        options.add_argument(flag)
    with tempfile.TemporaryDirectory(prefix="monocap-chromium-") as profile:
        options.add_argument(f"--user-data-dir={profile}")
        browser = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
        try:
            yield browser
        finally:
            browser.quit()


@pytest.fixture
def page(driver, url):
    return open_page(driver, url)


def open_page(driver, url: str):
    """Load the viewer at ``url`` and wait until it has its data; returns the driver, playback paused."""
    driver.get(url)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        ready, error = driver.execute_script(
            "const v = window.monocapViewer; return v ? [v.ready, v.error] : [false, null];"
        )
        if error:
            pytest.fail(f"the page failed: {error}")
        if ready:
            driver.execute_script("monocapViewer.pause()")
            return driver
        time.sleep(0.05)
    pytest.fail("the page did not become ready in 30 s")


def screenshot(driver) -> np.ndarray:
    """The visible page as RGB ``[height, width, 3]`` uint8, one pixel per CSS pixel (checked)."""
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"))
    assert image.shape[1] == driver.execute_script("return window.innerWidth")
    return image


def panel_rects(driver) -> list[list[float]]:
    """``[left, top, right, bottom]`` of each panel drawn over the canvas (page pixels)."""
    return driver.execute_script(
        "return [...document.querySelectorAll('aside:not([hidden]), footer')].map(e => e.getBoundingClientRect())"
        ".map(r => [r.left, r.top, r.right, r.bottom]);"
    )


def colour_masks(driver, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canvas pixels (panels left out) of file A's orange and file B's blue, any shade: ``[height, width]`` bool."""
    r, b = image[..., 0].astype(int), image[..., 2].astype(int)
    clear = np.ones(r.shape, dtype=bool)
    for left, top, right, bottom in panel_rects(driver):
        clear[max(int(top) - 1, 0) : int(bottom) + 2, max(int(left) - 1, 0) : int(right) + 2] = False
    return (r > b + 50) & (r > 90) & clear, (b > r + 50) & (b > 90) & clear


def project(driver, points: np.ndarray) -> np.ndarray:
    """Page pixel coordinates ``[n, 2]`` of scene points ``[n, 3]``, from the page's camera matrices."""
    cam = driver.execute_script("return monocapViewer.cameraMatrices()")
    proj = np.array(cam["projection"]).reshape(4, 4).T  # three.js stores column-major
    view = np.array(cam["view"]).reshape(4, 4).T
    clip = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ (proj @ view).T
    ndc = clip[:, :3] / clip[:, 3:]
    x = cam["left"] + (ndc[:, 0] + 1) / 2 * cam["width"]
    y = cam["top"] + (1 - ndc[:, 1]) / 2 * cam["height"]
    return np.stack([x, y], axis=1)


def unobstructed(driver, xy: np.ndarray, margin: int = 4) -> np.ndarray:
    """Which pixels ``[n, 2]`` lie on the canvas, clear of the page's panels ``[n]`` bool."""
    rects = panel_rects(driver)
    w, h = driver.execute_script("return [window.innerWidth, window.innerHeight]")
    ok = (xy[:, 0] > margin) & (xy[:, 0] < w - margin) & (xy[:, 1] > margin) & (xy[:, 1] < h - margin)
    for left, top, right, bottom in rects:
        inside = (xy[:, 0] > left - margin) & (xy[:, 0] < right + margin)
        ok &= ~(inside & (xy[:, 1] > top - margin) & (xy[:, 1] < bottom + margin))
    return ok


def hits(mask: np.ndarray, xy: np.ndarray, radius: int = 2) -> np.ndarray:
    """For each pixel position ``[n, 2]``, whether ``mask`` is set within ``radius`` pixels ``[n]`` bool."""
    out = []
    for x, y in np.rint(xy).astype(int):
        out.append(bool(mask[y - radius : y + radius + 1, x - radius : x + radius + 1].any()))
    return np.array(out)


def test_pixels_change_between_two_frames(page):
    page.execute_script("monocapViewer.setVisible(1, false); monocapViewer.setFrame(0)")
    first = screenshot(page)
    page.execute_script("monocapViewer.setFrame(20)")
    second = screenshot(page)
    footer_top = int(page.execute_script("return document.querySelector('footer').getBoundingClientRect().top"))
    changed = np.abs(first[:footer_top].astype(int) - second[:footer_top].astype(int)).max(axis=2) > 40
    assert changed.sum() > 300
    orange_before, _ = colour_masks(page, first)
    orange_after, _ = colour_masks(page, second)
    assert orange_before.sum() > 500 and orange_after.sum() > 500


def test_drawn_joints_land_on_the_independent_projection(page, files):
    frame = 37
    page.execute_script(f"monocapViewer.setVisible(1, false); monocapViewer.setFrame({frame})")
    image = screenshot(page)
    orange, _ = colour_masks(page, image)
    points = all_points_m(files[0])  # file A is metres, Y up: scene coordinates as they are
    xy = project(page, points[frame])
    visible = unobstructed(page, xy)
    assert visible.sum() >= 20
    assert hits(orange, xy[visible]).all(), np.round(xy[visible][~hits(orange, xy[visible])])
    # the check can fail: half a cycle later the limbs are elsewhere and many joints miss today's figure
    wrong = project(page, points[frame + 30])
    ok = unobstructed(page, wrong)
    assert (~hits(orange, wrong[ok], radius=0)).sum() >= 3
    assert not orange[:, :3].any()  # the far left edge is floor or background, not body


def _panel_channels(text: str) -> list[tuple[str, float]]:
    return [(name, float(v)) for name, v in re.findall(r"([XYZ](?:rotation|position)) (-?\d+\.\d+)", text)]


def _flexion(points: np.ndarray, parents: list[int], j: int) -> float:
    child = parents.index(j)
    u, v = points[j] - points[parents[j]], points[child] - points[j]
    return float(np.degrees(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))))


def test_clicked_joint_shows_its_channels_and_flexion_live(page, files):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    motion = files[0]
    sk = motion.skeleton
    j = sk.index("LeftForeArm")
    parents = list(sk.parents) + [s.parent for s in sk.end_sites]
    frame = 37
    page.execute_script(f"monocapViewer.setVisible(1, false); monocapViewer.setFrame({frame})")
    points = all_points_m(motion)
    xy = project(page, points[frame])
    others = np.delete(np.linalg.norm(xy - xy[j], axis=1), j)
    assert others.min() > 25 and unobstructed(page, xy[j : j + 1])[0]  # the click is unambiguous
    canvas = page.find_element(By.CSS_SELECTOR, "#view canvas")
    centre = page.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2];", canvas
    )
    dx, dy = (round(float(xy[j, k] - centre[k])) for k in range(2))
    ActionChains(page).move_to_element_with_offset(canvas, dx, dy).click().perform()
    panel = page.find_element(By.ID, "joint-panel")
    seen = []
    for shown_frame in (frame, 52):
        page.execute_script(f"monocapViewer.setFrame({shown_frame})")
        text = panel.text
        assert "LeftForeArm" in text and f"frame {shown_frame}" in text
        shown = _panel_channels(text)
        assert [name for name, _ in shown] == list(sk.channels[j])  # the file's own order: Z, X, Y
        np.testing.assert_allclose([v for _, v in shown], motion.joint_values(j)[shown_frame], atol=0.006)
        flex = float(re.search(r"flexion (-?\d+\.\d+) deg", text).group(1))
        assert flex == pytest.approx(_flexion(points[shown_frame], parents, j), abs=0.06)
        seen.append(shown)
    assert seen[0] != seen[1]  # updated live, not frozen at the click


def test_two_files_of_different_units_overlay_in_two_colours_and_toggle(page, files):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    frame = 10
    page.execute_script(f"monocapViewer.setFrame({frame})")
    orange, blue = colour_masks(page, screenshot(page))
    assert orange.sum() > 500 and blue.sum() > 500
    # file B is a Z-up centimetre file: upright and in metres it stands SHIFT_M beside file A
    b_points = all_points_m(files[0])[frame] + np.array([SHIFT_M, 0.0, 0.0])
    xy = project(page, b_points)
    visible = unobstructed(page, xy)
    assert visible.sum() >= 20 and hits(blue, xy[visible]).all()
    notes = page.find_element(By.ID, "files").text
    assert "b_zup_cm.bvh" in notes and "cm -> m" in notes and "+Z -> +Y" in notes
    page.find_element(By.CSS_SELECTOR, 'input[data-file="1"]').click()
    page.execute_script(f"monocapViewer.setFrame({frame})")
    orange_alone, blue_alone = colour_masks(page, screenshot(page))
    assert blue_alone.sum() < 20 and orange_alone.sum() >= orange.sum() - 50
    page.find_element(By.CSS_SELECTOR, 'input[data-file="1"]').click()
    page.execute_script(f"monocapViewer.setFrame({frame})")
    assert colour_masks(page, screenshot(page))[1].sum() == pytest.approx(blue.sum(), rel=0.02)
    Select(page.find_element(By.ID, "layout")).select_by_value("side")  # file B moves 1 m further along +X
    page.execute_script(f"monocapViewer.setFrame({frame})")
    _, blue_side = colour_masks(page, screenshot(page))
    xy = project(page, b_points + np.array([1.0, 0.0, 0.0]))
    visible = unobstructed(page, xy)
    assert visible.sum() >= 20 and hits(blue_side, xy[visible]).all()


def test_a_100000_frame_file_loads_and_draws_quickly(driver):
    motion = moving_motion(100_000)
    url, stop = viewer.serve_in_background([viewer.pack_motion("long.bvh", motion)], port=0)
    try:
        started = time.monotonic()
        open_page(driver, url)
        assert time.monotonic() - started < 20
        per_frame_ms = driver.execute_script(
            "const fig = monocapViewer.figures[0], t = performance.now();"
            "for (let f = 0; f < 100000; f += 97) fig.update(f, 0.04);"
            "return (performance.now() - t) / Math.ceil(100000 / 97);"
        )
        assert per_frame_ms < 2.0  # placing the instances, per frame (a 60 Hz frame has 16.7 ms)
        last = 99_999
        driver.execute_script(f"monocapViewer.setFrame({last})")
        orange, _ = colour_masks(driver, screenshot(driver))
        points = all_points_m(motion.slice(last, last + 1))[0]
        xy = project(driver, points)
        visible = unobstructed(driver, xy)
        assert visible.sum() >= 10 and hits(orange, xy[visible]).all()
    finally:
        stop()
